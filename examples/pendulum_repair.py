"""MORTAR on a plain gymnasium environment: Pendulum-v1, nothing from mortar-bench's tasks.

Spec: upright for the second half of the 10 s episode, □[5 s, 9.95 s] (cos θ ≥ 0.95). The policy is a hand-written
energy-pumping swing-up; noise makes it fail sometimes; MORTAR learns M(s, a) from noisy
trajectories and repairs the noisy policy's actions at run time.

    python examples/pendulum_repair.py [trajectories]
"""
import sys

import gymnasium as gym
import numpy as np

from mortar_bench.mortar import MortarRepairer, RepairedPolicy, RepairWrapper, fit
from mortar_bench.mortar.collect import NoisyPolicy, build_dataset, noisy_episode
from mortar_bench.rollout import run_episode
from mortar_bench.tasks.stl import Always, Predicate, robustness

SPEC = Always(Predicate("cos", ">=", 0.95), (5.0, 9.95))
SIGMA = 0.3


def swing_up(obs: np.ndarray) -> np.ndarray:
    cos, sin, velocity = obs
    theta = np.arctan2(sin, cos)
    if cos > 0.9:  # near the top: PD control
        return np.clip([-(8.0 * theta + 1.5 * velocity) / 2.0], -1, 1)
    # Pendulum-v1: dω/dt = 15 sin θ + 3 u, so E = ω²/2 + 15 (cos θ − 1) changes at 3 u ω
    # and is 0 upright at rest; push along ω while E < 0 (pump), against it when E > 0.
    energy = 0.5 * velocity**2 + 15.0 * (cos - 1.0)
    return np.clip([-np.sign(velocity + 1e-9) * energy], -1, 1)


class Scaled(gym.ActionWrapper):
    """Pendulum's torque is in [-2, 2]; policies and repair work in [-1, 1]."""

    def __init__(self, env):
        super().__init__(env)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def action(self, action):
        return 2.0 * np.asarray(action, np.float32)


def score(observations, actions, info):
    return {"standard": robustness(SPEC, {"cos": [o[0] for o in observations]}, hz=20)}


def success(env, repairer, episodes, seed):
    """Success of the noisy (faulty) policy, with and without MORTAR on its actions."""
    rates = {}
    for name in ("without repair", "with repair"):
        rng = np.random.default_rng(seed)  # the same noise both times
        wins = 0
        for i in range(episodes):
            faulty = NoisyPolicy(swing_up, SIGMA, rng, env.action_space.low, env.action_space.high, dt=0.05)
            policy = RepairedPolicy(faulty, repairer) if name == "with repair" else faulty
            wins += run_episode(env, policy, seed + i, score).robustness["standard"] > 0
        rates[name] = wins / episodes
    return rates


def main(trajectories: int = 150) -> dict[str, float]:
    env = Scaled(gym.make("Pendulum-v1"))
    rng = np.random.default_rng(0)
    data = build_dataset([noisy_episode(env, swing_up, SIGMA, i, rng, score, dt=0.05) for i in range(trajectories)],
                         {"task": "pendulum", "backend": "gymnasium", "obs_dim": 3, "act_dim": 1})
    predictor = fit(data, "standard", max_epochs=100)
    repairer = MortarRepairer(predictor.fast())
    # Either wrap the policy (RepairedPolicy, used in `success`) or wrap the environment:
    repaired_env = RepairWrapper(env, repairer)
    obs, _ = repaired_env.reset(seed=0)
    repairs = 0
    for _ in range(200):
        obs, _, terminated, truncated, info = repaired_env.step(swing_up(obs))
        repairs += info["repair"]["repaired"]
    result = {
        "noisy success": data.summary()["standard"]["success_rate"],
        "test accuracy": predictor.meta["test_metrics"]["accuracy"],
        "repairs in a clean episode": repairs,
        **success(env, repairer, 100, 10_000),
    }
    print(", ".join(f"{k}: {v:.2f}" for k, v in result.items()))
    return result


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 150)
