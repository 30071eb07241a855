"""Every policy the zoo ships: its files match the manifest, it loads, and a rerun of the
first evaluation episodes reproduces the recorded robustness within the cross-machine
tolerance of :mod:`mortar_bench.policies.replay` (bit for bit only on the recording machine)."""
import dataclasses

import numpy as np
import pytest

import mortar_bench
from mortar_bench.policies import make_policy, zoo
from mortar_bench.policies.replay import PHYSICS_TOLERANCE, ROBOSUITE_TOLERANCE, compare_replay, tolerance_for
from mortar_bench.rollout import run_episodes
from mortar_bench.tasks import TASKS
from mortar_bench.tasks.spec import TaskSpec

ROWS = zoo.manifest()
REPLAYED = 10


def replay(row, policy, task=None, episodes=REPLAYED):
    env = mortar_bench.make(task or row["task"], backend=row["backend"])
    try:
        return run_episodes(env, policy, episodes, seed=row["eval_seeds"][0])
    finally:
        env.close()


@pytest.mark.parametrize("row", ROWS, ids=[zoo.zoo_name(r["backend"], r["task"], r["algo"]) for r in ROWS])
def test_zoo_policy_is_verified_and_reproduces_its_evaluation(row):
    assert (zoo.ZOO / row["file"]).stat().st_size < 5_000_000
    for spec, check in zoo.replay_zoo_row(row, REPLAYED).items():
        assert check.agrees, f"{spec}: {check.describe()}"


class _NudgedStart(TaskSpec):
    """The task with every reset's TCP start moved by 1e-12 m: a stand-in for another CPU's rounding."""

    def sample_initial(self, rng):
        initial = super().sample_initial(rng)
        return dataclasses.replace(initial, tcp_pos=initial.tcp_pos + 1e-12)


MUJOCO_ROW = next((r for r in ROWS if (r["backend"], r["task"], r["algo"]) == ("mujoco", "peg_in_hole", "ppo")), None)


@pytest.mark.skipif(MUJOCO_ROW is None, reason="the zoo has no MuJoCo peg_in_hole PPO policy")
def test_the_tolerance_absorbs_rounding_and_catches_another_policy():
    row = MUJOCO_ROW
    recorded = row["eval_robustness"]["standard"][:REPLAYED]
    task = TASKS[row["task"]]
    nudged = _NudgedStart(**{f.name: getattr(task, f.name) for f in dataclasses.fields(task)})
    ppo = zoo.load_zoo_policy("mujoco", row["task"], "ppo")
    rounded = [e.robustness["standard"] for e in replay(row, ppo, task=nudged)]
    assert rounded != recorded  # the nudge did reach the physics
    assert compare_replay(recorded, rounded).agrees
    other = [e.robustness["standard"] for e in replay(row, zoo.load_zoo_policy("mujoco", row["task"], "trpo"))]
    assert not compare_replay(recorded, other).agrees
    scripted = [e.robustness["standard"] for e in replay(row, make_policy("scripted", task))]
    assert not compare_replay(recorded, scripted).agrees


ROBOSUITE_PAIRS = [(ppo, trpo) for ppo in ROWS for trpo in ROWS
                   if ppo["backend"] == trpo["backend"] == "robosuite" and ppo["task"] == trpo["task"]
                   and (ppo["algo"], trpo["algo"]) == ("ppo", "trpo")]


@pytest.mark.parametrize("ppo,trpo", ROBOSUITE_PAIRS, ids=[p["task"] for p, _ in ROBOSUITE_PAIRS])
def test_the_robosuite_tolerance_still_tells_the_ppo_policy_from_the_trpo_one(ppo, trpo):
    """The looser robosuite tolerance must not pass another policy's evaluation off as a replay:
    the two recorded series run from the same seeds, so they are what a swapped file would give."""
    assert ppo["eval_seeds"] == trpo["eval_seeds"]
    for spec, recorded in ppo["eval_robustness"].items():
        other = trpo["eval_robustness"][spec][:REPLAYED]
        assert not compare_replay(recorded[:REPLAYED], other, ROBOSUITE_TOLERANCE).agrees, spec


def test_each_backend_gets_its_measured_tolerance():
    assert tolerance_for("robosuite") is ROBOSUITE_TOLERANCE
    assert tolerance_for("mujoco") is tolerance_for("pybullet") is PHYSICS_TOLERANCE
    assert tolerance_for("someone_elses_backend") is PHYSICS_TOLERANCE
    drift = np.linspace(-0.5, 0.5, 10) + 5e-4  # robosuite-sized rounding: too much for MuJoCo's tolerance
    assert compare_replay(np.linspace(-0.5, 0.5, 10), drift, ROBOSUITE_TOLERANCE).agrees
    assert not compare_replay(np.linspace(-0.5, 0.5, 10), drift, PHYSICS_TOLERANCE).agrees


def test_the_comparison_counts_divergence_and_flips():
    base = np.linspace(-0.5, 0.5, 101)[1::10]  # 10 values, none at 0
    assert compare_replay(base, base + 1e-9).agrees
    two_diverge = base.copy()
    two_diverge[[0, 1]] += 0.01  # still negative: no flip
    check = compare_replay(base, two_diverge)
    assert check.diverged == 2 and check.flipped == 0 and check.agrees
    three = two_diverge.copy()
    three[2] += 0.01
    assert not compare_replay(base, three).agrees
    two_flips = base.copy()
    two_flips[[4, 5]] *= -1
    assert compare_replay(base, two_flips).flipped == 2 and not compare_replay(base, two_flips).agrees
    assert compare_replay([-np.inf, 0.1], [-np.inf, 0.1]).diverged == 0
    with pytest.raises(ValueError, match="equally long"):
        compare_replay([0.1], [0.1, 0.2])
