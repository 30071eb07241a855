"""Noisy data collection (paper §3.2.1): run a black-box policy with Gaussian action noise,
label every (s_t, a_t) of a trajectory with that trajectory's STL robustness."""
from __future__ import annotations

import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from mortar_bench import __version__
from mortar_bench.mortar.dataset import Dataset
from mortar_bench.parallel import map_chunks
from mortar_bench.policies.base import Policy, reset_policy
from mortar_bench.rollout import Episode, Score, run_episode

#: seeds of the noise search's pilot runs start here, apart from any dataset's seeds
PILOT_SEED_OFFSET = 1_000_000
CHUNK = 10  # trajectories per worker task


#: Correlation time of the action noise. White noise at 60 Hz averages out before the
#: arm moves far, so even σ = 3 left point_reach at 100 % success; noise that persists
#: for a quarter second pushes trajectories off course the way a faulty policy would.
NOISE_CORRELATION = 0.25


class NoisyPolicy:
    """``policy`` plus Gaussian noise, clipped to [low, high]: N(0, σ²) at every step and
    AR(1) across steps with correlation time ``correlation`` seconds (0: white noise).
    A stand-in for a faulty controller, both to collect data and to test repair.

    With ``burst`` (steps, of an episode of ``horizon`` steps) the noise is applied only in
    one window of that many steps, starting at a uniformly drawn step, and the policy acts
    alone before and after it: a label then carries the effect of the burst's actions
    followed by the policy itself, which is what a repair needs to know."""

    def __init__(self, policy: Policy, sigma: float, rng: np.random.Generator, low: np.ndarray, high: np.ndarray,
                 correlation: float = NOISE_CORRELATION, dt: float = 1 / 60, burst: int | None = None,
                 horizon: int = 300, window: tuple[int, int] | None = None) -> None:
        self.policy, self.sigma, self.rng = policy, sigma, rng
        self.low, self.high = np.asarray(low, np.float64), np.asarray(high, np.float64)
        self.rho = float(np.exp(-dt / correlation)) if correlation > 0 else 0.0
        self.noise = rng.normal(0.0, sigma, self.low.shape)
        if window is not None:  # a given window (a counterfactual branch's), starting now
            self.window, self.step = window, window[0]
        else:
            self.window = (0, horizon) if burst is None else _burst_window(rng, burst, horizon)
            self.step = 0

    def reset(self, seed: int) -> None:
        """Resets the wrapped policy; the noise has its own generator, seeded by the caller."""
        reset_policy(self.policy, seed)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        action = np.asarray(self.policy(obs), dtype=np.float64)
        if self.window[0] <= self.step < self.window[1]:
            action = np.clip(action + self.noise, self.low, self.high)
        self.step += 1
        self.noise = self.rho * self.noise + np.sqrt(1.0 - self.rho**2) * self.rng.normal(0.0, self.sigma, self.low.shape)
        return action


def _burst_window(rng: np.random.Generator, steps: int, horizon: int) -> tuple[int, int]:
    if not 0 < steps <= horizon:
        raise ValueError(f"a noise burst must last 1 to {horizon} steps, got {steps}")
    start = int(rng.integers(0, horizon - steps + 1))
    return start, start + steps


def noisy_episode(env, policy: Policy, sigma: float, seed: int, rng: np.random.Generator,
                  score: Score | None = None, dt: float = 1 / 60, burst: int | None = None, horizon: int = 300) -> Episode:
    """:func:`run_episode` of ``policy`` under :class:`NoisyPolicy` noise."""
    noisy = NoisyPolicy(policy, sigma, rng, env.action_space.low, env.action_space.high, dt=dt, burst=burst,
                        horizon=horizon)
    return run_episode(env, noisy, seed, score, record=True)


@dataclass(frozen=True)
class _Trajectories:
    """Picklable job: noisy episodes of one policy for a chunk of seeds."""

    backend: str
    task: str
    policy: str
    sigma: float
    noise_seed: int
    burst: float | None = None  # seconds of noise per trajectory; None: the whole episode

    def __call__(self, seeds: tuple[int, ...]) -> list[Episode]:
        from mortar_bench.env import MortarEnv
        from mortar_bench.policies import make_policy

        env = MortarEnv(self.task, backend=self.backend)
        policy = make_policy(self.policy, env.task, backend=self.backend)  # loaded once per chunk
        try:
            burst = None if self.burst is None else int(round(self.burst * env.task.control_hz))
            return [noisy_episode(env, policy, self.sigma, seed, np.random.default_rng([self.noise_seed, seed]),
                                  dt=env.task.dt, burst=burst, horizon=env.task.horizon) for seed in seeds]
        finally:
            env.close()


def run_trajectories(backend: str, task: str, policy: str, sigma: float, seeds: Sequence[int],
                     jobs: int = 1, progress: bool = False, desc: str = "collect",
                     burst: float | None = None) -> list[Episode]:
    """Trajectories for ``seeds`` on a process pool, in seed order."""
    job = _Trajectories(backend, task, policy, sigma, seeds[0] if seeds else 0, burst)
    return map_chunks(job, list(seeds), jobs, CHUNK, progress, desc, "traj")


def success_rate(trajectories: list[Episode], spec: str = "standard") -> float:
    return float(np.mean([t.robustness[spec] > 0 for t in trajectories]))


class NoiseSearchError(RuntimeError):
    """No noise level puts the noisy policy's success inside the target band; ``curve``
    holds the probes made (σ, success)."""

    def __init__(self, message: str, curve: list[dict[str, float]] | None = None) -> None:
        super().__init__(message)
        self.curve = list(curve or [])


def find_noise(backend: str, task: str, policy: str, band: tuple[float, float] = (0.4, 0.8), pilot: int = 100,
               jobs: int = 1, progress: bool = False, spec: str = "standard",
               burst: float | None = None) -> tuple[float, list[dict[str, float]]]:
    """σ whose noisy standard-spec success lies in ``band`` (paper Table 3: 0.4–0.8).

    Doubles σ from 0.05 until success falls to the band's top, then bisects; every probe
    runs ``pilot`` trajectories on seeds disjoint from any dataset's. Returns σ and the
    probes made (σ, success), which go into the dataset's metadata.
    """
    lo_band, hi_band = band
    seeds = list(range(PILOT_SEED_OFFSET, PILOT_SEED_OFFSET + pilot))
    curve: list[dict[str, float]] = []

    def probe(sigma: float) -> float:
        rate = success_rate(run_trajectories(backend, task, policy, sigma, seeds, jobs, progress, f"noise σ={sigma:.3g}",
                                             burst), spec)
        curve.append({"sigma": sigma, "success_rate": rate})
        return rate

    low, low_rate = 0.0, probe(0.0)
    if low_rate < lo_band:
        raise NoiseSearchError(f"the policy itself succeeds only {low_rate:.2f} of the time (< {lo_band}); no noise helps",
                               curve)
    if low_rate <= hi_band:
        return 0.0, curve
    high = 0.05
    while True:
        rate = probe(high)
        if lo_band <= rate <= hi_band:
            return high, curve
        if rate < lo_band:
            break
        low, high = high, high * 2
        if high > 8.0:
            raise NoiseSearchError(f"success stays above {hi_band} up to σ = 8: {curve}", curve)
    for _ in range(6):
        mid = 0.5 * (low + high)
        rate = probe(mid)
        if lo_band <= rate <= hi_band:
            return mid, curve
        low, high = (mid, high) if rate > hi_band else (low, mid)
    raise NoiseSearchError(f"no σ gave success in [{lo_band}, {hi_band}] (probes: {curve}); set --noise by hand",
                           curve)


def code_version() -> str:
    """Package version plus the git commit when running from a checkout."""
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=Path(__file__).parent,
                                capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    return f"{__version__}+{commit}" if commit else __version__


def build_dataset(trajectories: list[Episode], meta: dict[str, Any], grouped: bool = False) -> Dataset:
    """Stack trajectories into a dataset, dropping those a simulation error cut short
    (their robustness is -inf, which no regression can learn); the count goes in meta.
    ``grouped``: trajectories of one seed share states (counterfactual branches), and meta's
    ``groups`` keeps them on one side of every split."""
    kept = [t for t in trajectories if all(np.isfinite(v) for v in t.robustness.values())]
    if grouped:
        meta = {**meta, "groups": [int(t.seed) for t in kept]}
    obs = np.concatenate([t.obs for t in kept])
    act = np.concatenate([t.act for t in kept])
    traj = np.concatenate([np.full(len(t.obs), k, np.int32) for k, t in enumerate(kept)])
    specs = list(kept[0].robustness)
    scores = {s: np.array([t.robustness[s] for t in kept]) for s in specs}
    return Dataset(obs, act, traj, scores, {**meta, "dropped_sim_errors": len(trajectories) - len(kept)})


def collect(backend: str, task: str, policy: str, trajectories: int, sigma: float | str, seed: int = 0,
            jobs: int = 1, progress: bool = False, policy_id: str | None = None, burst: float | None = None) -> Dataset:
    """The ``mortar-bench collect`` job: optional noise search, then the dataset; with
    ``burst`` seconds, noise in one window per trajectory (:class:`NoisyPolicy`)."""
    search: list[dict[str, float]] = []
    if sigma == "auto":
        sigma, search = find_noise(backend, task, policy, jobs=jobs, progress=progress, burst=burst)
    seeds = list(range(seed, seed + trajectories))
    trajs = run_trajectories(backend, task, policy, float(sigma), seeds, jobs, progress, burst=burst)
    if policy_id is None:
        from mortar_bench.policies.zoo import policy_id as zoo_policy_id

        policy_id = zoo_policy_id(backend, task, policy)
    meta = {
        "backend": backend, "task": task, "policy": policy, "policy_id": policy_id,
        "sigma": float(sigma), "noise_correlation_s": NOISE_CORRELATION, "noise_burst_s": burst, "noise_search": search, "seeds": [seed, seed + trajectories - 1],
        "specs": list(trajs[0].robustness), "code_version": code_version(),
        "obs_dim": int(trajs[0].obs.shape[1]), "act_dim": int(trajs[0].act.shape[1]),
    }
    return build_dataset(trajs, meta)
