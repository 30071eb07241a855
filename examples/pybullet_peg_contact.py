"""Does PyBullet's contact model decide the zoo's peg-insertion success? A diagnostic.

Runs a zoo policy for PyBullet peg_in_hole with the scene's free and fixed objects given other
contact parameters (PyBullet's ``changeDynamics``: soft contact stiffness and damping, friction)
or more solver iterations, on seeds 20,000 onwards (apart from the zoo's evaluation seeds 0-99
and from every harness seed), and prints the standard-spec success. The adapter itself is not
changed: the variants are applied by wrapping its scene builder for this process only.

    python examples/pybullet_peg_contact.py ppo                      # the adapter as shipped
    python examples/pybullet_peg_contact.py ppo '{"contactStiffness": 1000, "contactDamping": 10}'
    python examples/pybullet_peg_contact.py ppo '{"solver": 150}'
    python examples/pybullet_peg_contact.py ppo '{"lateralFriction": 0.3, "kinds": ["fixed"]}'

Keys: any of ``contactStiffness``, ``contactDamping``, ``lateralFriction``, ``restitution``
(applied to objects of the ``kinds`` listed, default free and fixed), and ``solver``
(PyBullet's ``numSolverIterations``).
"""
import json
import sys

import pybullet as pb

from mortar_bench.backends.pybullet import backend, scene
from mortar_bench.env import MortarEnv
from mortar_bench.policies.zoo import load_zoo_policy
from mortar_bench.rollout import run_episodes, summarise

DYNAMICS = ("contactStiffness", "contactDamping", "lateralFriction", "restitution")
FIRST_SEED, EPISODES = 20_000, 100


def with_contact(variant: dict) -> None:
    """Wrap the adapter's scene builders so that every new world gets ``variant``."""
    build_object, build_world = scene.build_object, scene.build_world
    dynamics = {k: v for k, v in variant.items() if k in DYNAMICS}
    kinds = variant.get("kinds", ["free", "fixed"])

    def object_with_contact(obj, index, client):
        made = build_object(obj, index, client)
        if dynamics and obj.kind in kinds:
            pb.changeDynamics(made.body, -1, physicsClientId=client, **dynamics)
        return made

    def world_with_solver(task, client):
        world = build_world(task, client)
        if "solver" in variant:
            pb.setPhysicsEngineParameter(numSolverIterations=variant["solver"], physicsClientId=client)
        return world

    scene.build_object = object_with_contact
    backend.build_world = world_with_solver


def main(algo: str, variant: dict) -> float:
    with_contact(variant)
    env = MortarEnv("peg_in_hole", backend="pybullet")
    try:
        episodes = run_episodes(env, load_zoo_policy("pybullet", "peg_in_hole", algo), EPISODES, seed=FIRST_SEED)
    finally:
        env.close()
    return summarise(episodes)["standard"]["success_rate"]


if __name__ == "__main__":
    algo = sys.argv[1] if len(sys.argv) > 1 else "ppo"
    variant = json.loads(sys.argv[2]) if len(sys.argv) > 2 else {}
    print(f"pybullet peg_in_hole {algo} {variant or 'as shipped'}: standard success "
          f"{main(algo, variant):.2f} over seeds {FIRST_SEED}-{FIRST_SEED + EPISODES - 1}")
