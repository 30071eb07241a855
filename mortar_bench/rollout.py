"""Run a policy for seeded episodes and summarise the STL outcome."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
from tqdm import tqdm

from mortar_bench.env import MortarEnv
from mortar_bench.policies.base import Policy, reset_policy

#: (observations, actions, last info) -> robustness per spec, for envs other than MortarEnv
Score = Callable[[list, list, dict], dict[str, float]]


@dataclass(frozen=True)
class Episode:
    seed: int
    robustness: dict[str, float]  # -inf for every spec after a simulation error
    sim_error: str | None
    steps: int
    obs: np.ndarray | None = None  # (steps, obs_dim) float32, when recorded
    act: np.ndarray | None = None  # (steps, act_dim) float32, the actions as executed
    start: int = 0  # the episode step its record begins at (a counterfactual branch's branch step)


def run_episode(env, policy: Policy, seed: int, score: Score | None = None, record: bool = False) -> Episode:
    """One episode of any gymnasium env with Box spaces.

    ``score`` turns (observations, actions, last info) into robustness per spec; by default
    it reads ``info["robustness"]`` as :class:`~mortar_bench.env.MortarEnv` provides it.
    ``record`` keeps every observation and executed action (the data MORTAR learns from).
    A policy with a ``reset(seed)`` method is reset with the episode's seed first.
    """
    reset_policy(policy, seed)
    obs, info = env.reset(seed=seed)
    observations, actions, steps = [], [], 0
    while True:
        action = np.asarray(policy(obs), dtype=np.float64)
        if record or score is not None:
            observations.append(np.asarray(obs, np.float32))
            actions.append(action.astype(np.float32))
        obs, _, terminated, truncated, info = env.step(action)
        steps += 1
        if terminated or truncated:
            break
    robustness = info["robustness"] if score is None else score(observations, actions, info)
    arrays = (np.array(observations), np.array(actions)) if record else (None, None)
    return Episode(seed, dict(robustness), info.get("sim_error"), steps, *arrays)


def run_episodes(env: MortarEnv, policy: Policy, episodes: int, seed: int = 0, progress: bool = False) -> list[Episode]:
    """Episode ``i`` resets with seed ``seed + i`` so any single episode can be replayed."""
    bar = tqdm(range(episodes), desc=f"{env.task.name}@{env.backend_name}", unit="ep", disable=not progress, leave=False)
    return [run_episode(env, policy, seed + i) for i in bar]


def summarise(episodes: list[Episode]) -> dict[str, dict[str, float | int | None]]:
    """Per spec: success rate (robustness > 0) and robustness statistics over episodes
    that did not end in a simulation error (those count as failures)."""
    out: dict[str, dict[str, float | int | None]] = {}
    for spec in episodes[0].robustness:
        values = np.array([e.robustness[spec] for e in episodes])
        finite = values[np.isfinite(values)]
        stat = (lambda f: float(f(finite))) if finite.size else (lambda f: None)
        out[spec] = {
            "success_rate": float(np.mean(values > 0)),
            "robustness_mean": stat(np.mean),
            "robustness_std": stat(np.std),
            "robustness_min": stat(np.min),
            "robustness_max": stat(np.max),
            "episodes": len(episodes),
            "sim_errors": int(np.sum(~np.isfinite(values))),
        }
    return out


def timed_rollout(env: MortarEnv, policy: Policy, episodes: int, seed: int, progress: bool) -> tuple[list[Episode], float]:
    start = time.perf_counter()
    results = run_episodes(env, policy, episodes, seed, progress)
    elapsed = time.perf_counter() - start
    steps = sum(e.steps for e in results)
    return results, (steps / elapsed if elapsed > 0 else math.inf)
