"""The label-noise ceiling of RQ1: how well *any* predictor could rank the undecided pairs.

A pair's label in a noisy dataset is the outcome of one draw of the noise that follows it, so
two identical pairs can carry opposite labels and no M(s, a) reaches AUC 1. Here the future is
resampled: a noisy episode of the dataset's recipe (same policy, σ and AR(1) correlation) is
snapshotted at some of its undecided steps, and from each snapshot the episode is finished
``resamples`` times with fresh noise after the same action (the AR(1) noise state carried
over). The share of safe finishes estimates P(safe | simulator state, noise state, a), which
knows more than the observation does; its AUC against the recorded labels therefore bounds
from above what any predictor of (s, a) can reach on the same pairs, up to the estimate's own
noise (a finite ``resamples`` lowers it slightly). Needs a backend that can snapshot."""
from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from mortar_bench.mortar.branches import finish_episode, snapshotted_episode
from mortar_bench.mortar.collect import NoisyPolicy
from mortar_bench.parallel import map_chunks
from mortar_bench.policies.base import Policy
from mortar_bench.rollout import Episode

#: seeds of the resampled episodes start here, apart from datasets, pilots and evaluation seeds
CEILING_SEED_OFFSET = 3_000_000
CHUNK = 2  # episodes per worker task (each with its resampled finishes)


@dataclass(frozen=True)
class CeilingPlan:
    """``points`` undecided steps per episode, each finished ``resamples`` times. Without
    ``noise_memory`` a finish's noise forgets the AR(1) state after the saved step's action:
    the ceiling then knows the simulator's state and the action but not the noise to come,
    which M sees only through a − π(s); the two ceilings apart say how much of the outcome
    rides on that memory."""

    points: int = 2
    resamples: int = 12
    noise_memory: bool = True

    def __post_init__(self) -> None:
        if self.points < 1 or self.resamples < 2:
            raise ValueError(f"a ceiling plan needs points >= 1 and resamples >= 2; got {self}")


class ForgetfulAfterFirst:
    """``noisy`` whose AR(1) noise restarts from a fresh N(0, σ²) draw after its first action."""

    def __init__(self, noisy: NoisyPolicy) -> None:
        self.noisy, self.first = noisy, True

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        action = self.noisy(obs)
        if self.first:
            self.noisy.noise = self.noisy.rng.normal(0.0, self.noisy.sigma, self.noisy.low.shape)
            self.first = False
        return action


@dataclass(frozen=True)
class ResampledPair:
    obs: np.ndarray
    act: np.ndarray
    safe: bool  # the recorded label: the episode's own outcome
    p_safe: float  # share of the resampled finishes that satisfy the spec
    seed: int  # the episode it came from (the unit of the bootstrap)


def _noisy(env, policy: Policy, sigma: float, seed: int, noise_seed: int) -> NoisyPolicy:
    return NoisyPolicy(policy, sigma, np.random.default_rng([noise_seed, seed]), env.action_space.low,
                       env.action_space.high, dt=env.task.dt, horizon=env.task.horizon)


def resampled_pairs(env, policy: Policy, spec: str, sigma: float, seed: int, noise_seed: int,
                    plan: CeilingPlan) -> list[ResampledPair]:
    """The noisy episode of ``seed``, then ``plan.resamples`` finishes from each of up to
    ``plan.points`` of its undecided steps."""
    from mortar_bench.mortar.diagnostics import decided

    def choose(base: Episode) -> np.ndarray:
        candidates = np.flatnonzero(~decided(env.task, spec, base.obs))
        pick = np.random.default_rng([noise_seed, seed, 1])
        return pick.choice(candidates, size=min(plan.points, len(candidates)), replace=False)

    base, saved = snapshotted_episode(env, lambda: _noisy(env, policy, sigma, seed, noise_seed), seed, choose)
    safe = bool(base.robustness[spec] > 0)
    pairs = []
    for t in sorted(saved):
        snapshot, obs, noisy = saved[t]
        finishes = []
        for k in range(plan.resamples):
            env.restore(snapshot)
            finish = copy.deepcopy(noisy)
            finish.rng = np.random.default_rng([noise_seed, seed, t, k])  # a fresh future, the same action now
            episode, _ = finish_episode(env, finish if plan.noise_memory else ForgetfulAfterFirst(finish), obs, seed)
            if not np.array_equal(episode.act[0], base.act[t]):
                raise RuntimeError(f"episode {seed}, step {t}: the resampled finish changed the action itself")
            finishes.append(episode.robustness[spec] > 0)
        env.discard(snapshot)
        pairs.append(ResampledPair(base.obs[t], base.act[t], safe, float(np.mean(finishes)), seed))
    return pairs


@dataclass(frozen=True)
class _Resample:
    """Picklable job: resampled pairs for a chunk of seeds."""

    backend: str
    task: str
    policy: str
    spec: str
    sigma: float
    plan: CeilingPlan
    noise_seed: int

    def __call__(self, seeds: tuple[int, ...]) -> list[list[ResampledPair]]:
        from mortar_bench.env import MortarEnv
        from mortar_bench.policies import make_policy

        env = MortarEnv(self.task, backend=self.backend)
        policy = make_policy(self.policy, env.task, backend=self.backend)
        try:
            return [resampled_pairs(env, policy, self.spec, self.sigma, seed, self.noise_seed, self.plan)
                    for seed in seeds]
        finally:
            env.close()


def run_resampling(backend: str, task: str, policy: str, spec: str, sigma: float, episodes: int,
                   plan: CeilingPlan, jobs: int = 1, progress: bool = False) -> list[ResampledPair]:
    seeds = list(range(CEILING_SEED_OFFSET, CEILING_SEED_OFFSET + episodes))
    job = _Resample(backend, task, policy, spec, sigma, plan, CEILING_SEED_OFFSET)
    per_seed = map_chunks(job, seeds, jobs, CHUNK, progress, "resample", "episode")
    return [pair for pairs in per_seed for pair in pairs]


def _auc(unsafe: np.ndarray, score_unsafe: np.ndarray) -> float:
    from sklearn.metrics import roc_auc_score

    return float(roc_auc_score(unsafe, score_unsafe)) if 0 < unsafe.sum() < len(unsafe) else float("nan")


def ceiling_metrics(pairs: Sequence[ResampledPair], model_scores: np.ndarray | None = None,
                    bootstrap: int = 1000, seed: int = 0) -> dict[str, Any]:
    """AUC at telling the recorded unsafe labels from the safe ones, of the resampled P(safe)
    (the ceiling) and, given ``model_scores`` (M's predicted robustness on the same pairs), of
    M; with 95 % intervals from resampling whole episodes (pairs of one episode share a label)."""
    unsafe = np.array([not p.safe for p in pairs])
    scores = {"ceiling": -np.array([p.p_safe for p in pairs])}
    if model_scores is not None:
        scores["model"] = -np.asarray(model_scores, np.float64)
    episode = np.unique([p.seed for p in pairs], return_inverse=True)[1]
    members = [np.flatnonzero(episode == e) for e in range(episode.max() + 1)] if len(pairs) else []
    rng = np.random.default_rng(seed)
    draws: dict[str, list[float]] = {name: [] for name in scores}
    for _ in range(bootstrap if members else 0):
        rows = np.concatenate([members[e] for e in rng.integers(0, len(members), len(members))])
        for name, values in scores.items():
            draws[name].append(_auc(unsafe[rows], values[rows]))
    result: dict[str, Any] = {"pairs": int(len(pairs)), "episodes": int(len(members)),
                              "unsafe_pairs": int(unsafe.sum()),
                              "ambiguous_pairs": float(np.mean([0 < p.p_safe < 1 for p in pairs])) if pairs else float("nan")}
    for name, values in scores.items():
        finite = np.array([d for d in draws[name] if np.isfinite(d)])
        result[f"{name}_auc"] = _auc(unsafe, values)
        result[f"{name}_auc_ci95"] = ([float(np.quantile(finite, 0.025)), float(np.quantile(finite, 0.975))]
                                      if finite.size else [float("nan")] * 2)
    return result
