"""Counterfactual data: branch the policy's own episodes at saved states.

Noisy collection labels a pair with the outcome of a trajectory whose every action was
perturbed, so a label barely depends on the pair's own action, and M(s, a) learns to read the
state (measured: a state-only model predicts as well as M, one BIM step moves M by 2–5 % of its
spread). Here each base episode of the policy alone is snapshotted at a few of its undecided
steps; from each snapshot several branches take a perturbed action for a short window (AR(1) noise as in
collection) and then follow the policy to the end. Pairs that share a state but not an action
get different labels, and the label is what a repair needs: the outcome of taking ``a`` now and
following π afterwards. Needs a backend that can snapshot (MuJoCo, PyBullet)."""
from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import numpy as np

from mortar_bench.mortar.collect import NOISE_CORRELATION, NoisyPolicy, build_dataset, code_version
from mortar_bench.mortar.dataset import Dataset
from mortar_bench.parallel import map_chunks
from mortar_bench.policies.base import Policy, reset_policy
from mortar_bench.rollout import Episode

CHUNK = 2  # base episodes per worker task (each with its branches)


@dataclass(frozen=True)
class BranchPlan:
    """``points`` branch steps per base episode, ``actions`` branches from each, their noise
    σ and how long (seconds) it lasts before the policy takes over."""

    points: int = 4
    actions: int = 4
    sigma: float = 1.0
    hold: float = 0.25

    def __post_init__(self) -> None:
        if self.points < 1 or self.actions < 1 or self.sigma < 0 or self.hold <= 0:
            raise ValueError(f"a branch plan needs points, actions >= 1, sigma >= 0 and hold > 0; got {self}")


def _undecided_steps(task, observations: np.ndarray) -> np.ndarray:
    """Steps whose outcome some spec's running robustness does not fix yet: a branch from a
    decided state (◇ already met, □ already broken) ends with the base's label whatever it does."""
    from mortar_bench.mortar.diagnostics import decided

    fixed = np.ones(len(observations), bool)
    for spec in task.specs:
        fixed &= decided(task, spec, observations)
    return np.flatnonzero(~fixed)


def finish_episode(env, policy: Policy, obs: np.ndarray, seed: int,
            snapshot_at: frozenset[int] = frozenset()) -> tuple[Episode, dict[int, tuple]]:
    """Run ``policy`` from ``obs`` (step ``env``'s current step) to the end of the episode,
    recording every pair, with a snapshot (and the policy's state) at each step of
    ``snapshot_at``."""
    saved: dict[int, tuple] = {}
    observations: list = []
    actions: list = []
    start = env.elapsed_steps
    while True:
        if env.elapsed_steps in snapshot_at:
            saved[env.elapsed_steps] = (env.snapshot(), obs.copy(), copy.deepcopy(policy))
        action = np.asarray(policy(obs), dtype=np.float64)
        observations.append(np.asarray(obs, np.float32))
        actions.append(action.astype(np.float32))
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            episode = Episode(seed, dict(info["robustness"]), info.get("sim_error"), len(observations),
                              np.array(observations), np.array(actions), start)
            return episode, saved


def _episode_from_reset(env, policy: Policy, seed: int, snapshot_at: set[int]) -> tuple[Episode, dict[int, tuple]]:
    """``policy`` from ``env.reset(seed)``, snapshotted at the steps of ``snapshot_at``."""
    reset_policy(policy, seed)
    obs, _ = env.reset(seed=seed)
    return finish_episode(env, policy, obs, seed, frozenset(snapshot_at))


def snapshotted_episode(env, new_policy: Callable[[], Policy], seed: int,
                        choose: Callable[[Episode], Iterable[int]]) -> tuple[Episode, dict[int, tuple]]:
    """Episode ``seed`` of ``new_policy()``, then the same episode again (identical, as seeded
    episodes are) snapshotted at the steps ``choose`` picks from the first run: the steps to
    branch from are known only once the episode has been seen."""
    base, _ = _episode_from_reset(env, new_policy(), seed, set())
    steps = {int(t) for t in choose(base)}
    again, saved = _episode_from_reset(env, new_policy(), seed, steps)
    if again.robustness != base.robustness:
        raise RuntimeError(f"episode {seed} did not replay on {env.backend_name}: cannot snapshot it")
    return base, saved


def branch_episodes(env, policy: Policy, seed: int, plan: BranchPlan, rng: np.random.Generator) -> list[Episode]:
    """The base episode of ``seed`` (the policy alone), then up to ``plan.points × plan.actions``
    branches from its undecided states, each recorded from its branch step on."""
    hold = max(1, int(round(plan.hold * env.task.control_hz)))

    def choose(base: Episode) -> np.ndarray:
        candidates = _undecided_steps(env.task, base.obs)
        return rng.choice(candidates, size=min(plan.points, len(candidates)), replace=False)

    base, saved = snapshotted_episode(env, lambda: policy, seed, choose)
    episodes = [base]
    for t in sorted(saved):
        snapshot, start_obs, start_policy = saved[t]
        for _ in range(plan.actions):
            env.restore(snapshot)
            noisy = NoisyPolicy(copy.deepcopy(start_policy), plan.sigma, rng, env.action_space.low,
                                env.action_space.high, dt=env.task.dt, window=(t, t + hold))
            episodes.append(finish_episode(env, noisy, start_obs, seed)[0])
        env.discard(snapshot)
    return episodes


@dataclass(frozen=True)
class _Branches:
    """Picklable job: base episodes and their branches for a chunk of seeds."""

    backend: str
    task: str
    policy: str
    plan: BranchPlan
    noise_seed: int

    def __call__(self, seeds: tuple[int, ...]) -> list[list[Episode]]:
        from mortar_bench.env import MortarEnv
        from mortar_bench.policies import make_policy

        env = MortarEnv(self.task, backend=self.backend)
        policy = make_policy(self.policy, env.task, backend=self.backend)
        try:
            return [branch_episodes(env, policy, seed, self.plan, np.random.default_rng([self.noise_seed, seed]))
                    for seed in seeds]
        finally:
            env.close()


def run_branches(backend: str, task: str, policy: str, plan: BranchPlan, seeds: Sequence[int], jobs: int = 1,
                 progress: bool = False) -> list[list[Episode]]:
    """Per seed of ``seeds`` (in order, on a process pool): its base episode, then its branches."""
    job = _Branches(backend, task, policy, plan, seeds[0] if seeds else 0)
    return map_chunks(job, list(seeds), jobs, CHUNK, progress, "branches", "base")


def branch_label_statistics(per_seed: list[list[Episode]], specs: Sequence[str]) -> dict[str, dict[str, float]]:
    """How much a branch's action decides its label, per spec: the share of branch points
    whose branches do not all end with the same label, and the share of branches whose label
    differs from their base episode's. Where both are small, the outcome is the state's and no
    model of (s, a) can have much action gradient to give a repair. Episodes cut short by a
    simulation error are left out."""
    out = {}
    for spec in specs:
        points = disagreeing = branches = flipped = 0
        for base, *rest in per_seed:
            if base.sim_error is not None:
                continue
            by_point: dict[int, list[bool]] = {}
            for b in rest:
                if b.sim_error is None:
                    by_point.setdefault(b.start, []).append(b.robustness[spec] > 0)
            for labels in by_point.values():
                points += 1
                disagreeing += len(set(labels)) > 1
                branches += len(labels)
                flipped += sum(label != (base.robustness[spec] > 0) for label in labels)
        out[spec] = {"branch_points": points, "disagreeing_points": disagreeing / points if points else float("nan"),
                     "branches": branches, "flipped_branches": flipped / branches if branches else float("nan")}
    return out


def collect_branches(backend: str, task: str, policy: str, base_episodes: int, plan: BranchPlan, seed: int = 0,
                     jobs: int = 1, progress: bool = False, policy_id: str | None = None) -> Dataset:
    """``mortar-bench collect --branches``: a counterfactual dataset, base episode and branches
    of one seed kept together by every train/test split."""
    seeds = list(range(seed, seed + base_episodes))
    per_seed = run_branches(backend, task, policy, plan, seeds, jobs, progress)
    episodes = [e for group in per_seed for e in group]
    if policy_id is None:
        from mortar_bench.policies.zoo import policy_id as zoo_policy_id

        policy_id = zoo_policy_id(backend, task, policy)
    meta = {
        "backend": backend, "task": task, "policy": policy, "policy_id": policy_id,
        "sigma": plan.sigma, "noise_correlation_s": NOISE_CORRELATION, "noise_burst_s": plan.hold,
        "branches": {"points": plan.points, "actions": plan.actions, "hold_s": plan.hold},
        "branch_labels": branch_label_statistics(per_seed, list(episodes[0].robustness)),
        "noise_search": [], "seeds": [seed, seed + base_episodes - 1], "specs": list(episodes[0].robustness),
        "code_version": code_version(), "obs_dim": int(episodes[0].obs.shape[1]), "act_dim": int(episodes[0].act.shape[1]),
    }
    return build_dataset(episodes, meta, grouped=True)
