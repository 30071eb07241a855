"""Runtime repair (paper §3.3, Algorithms 1–2) behind one interface that every repairer
implements: ``repair(obs, action) -> (action, info)``."""
from __future__ import annotations

import time
import zlib
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from mortar_bench.mortar import kernel
from mortar_bench.mortar.predictor import FastPredictor, RankScaling
from mortar_bench.policies.base import Policy, reset_policy

#: Paper values; α is unpublished, see the README for how the default was measured.
PSI_THRES = 0.0
EPSILON = 0.1
ITERATIONS = 3
ALPHA = 1.0


class Repairer(Protocol):
    def repair(self, obs: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        """The action to execute and an info dict with at least ``repaired``, ``psi_before``,
        ``psi_after``, ``model_evals`` and ``seconds``."""


def finite_input(name: str, x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if not np.isfinite(x).all():
        raise ValueError(f"{name} contains NaN or inf; refusing to repair (it would reach the simulator)")
    return x


class MortarRepairer:
    """Monitor with M(s, a) and repair unsafe actions by targeted BIM toward ψ_max.

    If ψ = M(s, a) ≥ ψ_thres the action passes unchanged. Otherwise up to ``iterations``
    steps a ← a − ε·sign(∇_a (M(s, a) − ψ_max)²), stopping early once M lies in
    [ψ_thres, ψ_max]; the patch a_adv = a − a₀ is scaled by α and the result clipped to
    [A_min, A_max] (statistics of the predictor's training data)."""

    def __init__(self, predictor: FastPredictor, psi_thres: float = PSI_THRES, epsilon: float = EPSILON,
                 iterations: int = ITERATIONS, alpha: float = ALPHA, compiled: bool = True) -> None:
        meta = predictor.meta
        self.predictor = predictor
        self.psi_thres, self.epsilon, self.iterations, self.alpha = psi_thres, epsilon, iterations, alpha
        self.psi_max = float(meta["psi_max"])
        if self.psi_max <= psi_thres:
            raise ValueError(f"ψ_max = {self.psi_max:.4g} must exceed ψ_thres = {psi_thres:.4g}")
        self.a_min, self.a_max = np.asarray(meta["a_min"], float), np.asarray(meta["a_max"], float)
        # the compiled kernel where numba is installed and the network has the suite's shape;
        # the numpy path below stays the reference (and the fallback)
        self.compiled = compiled and kernel.AVAILABLE and len(predictor.hidden) == 1
        if self.compiled:
            (w2, b2), = predictor.hidden
            c = np.ascontiguousarray
            self._weights = (c(predictor.w1_obs), c(predictor.b1), c(predictor.w1_act), c(w2), c(w2.T), c(b2),
                             c(predictor.w_out), float(predictor.b_out))

    def repair(self, obs: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        if self.compiled:
            return self._repair_compiled(obs, action)
        return self._repair_numpy(obs, action)

    def _repair_compiled(self, obs: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        start = time.perf_counter()
        obs, a0 = np.asarray(obs, dtype=np.float64), np.asarray(action, dtype=np.float64)
        self.predictor.check(obs, a0)
        if obs.ndim != 1 or a0.ndim != 1:
            raise ValueError(f"repair takes one pair (1-D obs and action), got {obs.shape} and {a0.shape}; "
                             "use repair_batch for many")
        out = np.empty(a0.shape)
        status, repaired, before, after, evals = kernel.repair_pair(
            self.predictor.scale_obs(obs), a0, *self._weights, self.psi_thres, self.psi_max, self.epsilon, self.iterations, self.alpha,
            self.a_min, self.a_max, out)
        if status:  # the kernel checks finiteness itself: the same refusal as finite_input's
            finite_input("observation" if status == 1 else "action", obs if status == 1 else a0)
        return out, {"repaired": bool(repaired), "psi_before": before, "psi_after": after, "model_evals": evals,
                     "seconds": time.perf_counter() - start}

    def _repair_numpy(self, obs: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        start = time.perf_counter()
        p = self.predictor
        obs, a0 = finite_input("observation", obs), finite_input("action", action)
        p.check(obs, a0)
        base = p.obs_term(obs)
        psi, cache = p.forward(base, a0)
        psi_before, evals = float(psi), 1
        if psi_before >= self.psi_thres:
            return a0, {"repaired": False, "psi_before": psi_before, "psi_after": psi_before,
                        "model_evals": evals, "seconds": time.perf_counter() - start}
        a, epsilon, psi_thres, psi_max = a0, self.epsilon, self.psi_thres, self.psi_max
        for _ in range(self.iterations):
            # sign(d/da (ψ - ψ_max)²) = sign(ψ - ψ_max) · sign(dψ/da)
            step = -epsilon if psi > psi_max else epsilon
            a = a + step * self._ascent_signs(p, cache)
            psi, cache = p.forward(base, a)
            evals += 1
            if psi_thres <= psi <= psi_max:
                break
        repaired = np.minimum(np.maximum(a0 + self.alpha * (a - a0), self.a_min), self.a_max)
        if not np.array_equal(repaired, a):
            psi = p.forward(base, repaired)[0]
            evals += 1
        return repaired, {"repaired": True, "psi_before": psi_before, "psi_after": float(psi),
                          "model_evals": evals, "seconds": time.perf_counter() - start}

    def _ascent_signs(self, predictor: FastPredictor, cache) -> np.ndarray:
        """sign(∂M/∂a): the direction each BIM iteration steps in."""
        return np.sign(predictor.action_gradient(cache))

    def repair_batch(self, obs: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The same algorithm for N pairs at once; rows stop independently."""
        p = self.predictor
        obs, a0 = finite_input("observation", obs), finite_input("action", action)
        p.check(obs, a0)
        base = p.obs_term(obs)
        psi, cache = p.forward(base, a0)
        psi_before = psi.copy()
        active = psi < self.psi_thres
        needs = active.copy()
        a = a0.copy()
        evals = np.ones(len(a0), int)
        for _ in range(self.iterations):
            if not active.any():
                break
            step = self.epsilon * np.sign((psi - self.psi_max)[:, None] * p.action_gradient(cache))
            a[active] -= step[active]
            new_psi, cache = p.forward(base, a)
            evals[active] += 1
            psi = np.where(active, new_psi, psi)
            active &= ~((self.psi_thres <= psi) & (psi <= self.psi_max))
        out = np.where(needs[:, None], np.minimum(np.maximum(a0 + self.alpha * (a - a0), self.a_min), self.a_max), a0)
        changed = needs & np.any(out != a, axis=1)
        psi_after = np.where(changed, p.forward(base, out)[0], psi)
        evals[changed] += 1
        return out, {"repaired": needs, "psi_before": psi_before, "psi_after": psi_after, "model_evals": evals}



class ShamRepairer(MortarRepairer):
    """MORTAR with the gradient's direction replaced by coin flips: the same monitor flags the
    same steps and each BIM iteration moves every action component by the same ε, but the sign
    of each move is random (seeded). The control that says what repair owes to ∇ₐM itself:
    where it does as well as ``mortar``, the model's action gradient carries no information and
    MORTAR's effect is that of perturbing the flagged steps."""

    def __init__(self, predictor: FastPredictor, seed: int = 0, **settings: Any) -> None:
        super().__init__(predictor, compiled=False, **settings)
        self.seed = seed

    def _repair_numpy(self, obs: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        # the coins are drawn from the pair itself, so a repair is a function of (s, a) like
        # every other repairer's
        pair = np.concatenate([np.asarray(obs, np.float64).ravel(), np.asarray(action, np.float64).ravel()])
        self._coins = np.random.default_rng([self.seed, zlib.crc32(pair.tobytes())])
        return super()._repair_numpy(obs, action)

    def _ascent_signs(self, predictor: FastPredictor, cache) -> np.ndarray:
        return self._coins.choice((-1.0, 1.0), size=len(self.a_min))


class CarriedMortarRepairer(MortarRepairer):
    """MORTAR whose patch outlives its step, decaying by ρ = exp(−dt/τ) per control period.

    M(s, a) is fitted on trajectories whose noise is AR(1) with correlation time τ, so its
    label for (s, a) is the outcome of the deviation a − π(s) *persisting* as that noise does:
    in expectation ρʲ of it j steps later. The paper's repair changes one action and then hands
    back π's next action unpatched, which is not what M promised; at 60 Hz one action moves the
    TCP by at most 8 mm, so a one-step patch can barely change an outcome (docs/mortar.md). This
    repairer executes what M scored: each later action is π's plus the decayed patch, monitored
    like any other (a flagged one is repaired from there and its patch replaces the carried one).
    ``reset`` starts an episode without a patch."""

    def __init__(self, predictor: FastPredictor, decay: float, **settings: Any) -> None:
        super().__init__(predictor, **settings)
        if not 0.0 <= decay < 1.0:
            raise ValueError(f"a patch's decay per step must lie in [0, 1), got {decay}")
        self.decay = decay
        self._patch: np.ndarray | None = None

    def reset(self, seed: int | None = None) -> None:
        self._patch = None

    def repair(self, obs: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        start = time.perf_counter()
        policy_action = finite_input("action", action)
        carried = policy_action if self._patch is None else np.minimum(np.maximum(
            policy_action + self._patch, self.a_min), self.a_max)
        out, info = super().repair(obs, carried)
        patch = (out - policy_action) * self.decay
        # a patch below float noise is none: the policy's own actions pass bit for bit again
        self._patch = patch if np.abs(patch).max() > 1e-9 else None
        return out, {**info, "carried": carried is not policy_action, "seconds": time.perf_counter() - start}


def carry_decay(task_name: str) -> float:
    """ρ for a predictor's task: the collection noise's per-step autocorrelation."""
    from mortar_bench.mortar.collect import NOISE_CORRELATION
    from mortar_bench.tasks import get_task

    return float(np.exp(-get_task(task_name).dt / NOISE_CORRELATION))


class TorchMortarRepairer:
    """The straightforward implementation with torch autograd: the reference the fast
    path is checked against and the baseline of the speed benchmark. Like every repairer it
    takes raw observations; a rank-scaled predictor's module reads them scaled."""

    def __init__(self, model, meta: dict[str, Any], psi_thres: float = PSI_THRES, epsilon: float = EPSILON,
                 iterations: int = ITERATIONS, alpha: float = ALPHA) -> None:
        import torch

        self.torch, self.model = torch, model
        self.psi_thres, self.epsilon, self.iterations, self.alpha = psi_thres, epsilon, iterations, alpha
        self.psi_max = float(meta["psi_max"])
        dtype = next(model.parameters()).dtype
        self.a_min = torch.tensor(meta["a_min"], dtype=dtype)
        self.a_max = torch.tensor(meta["a_max"], dtype=dtype)
        self.dtype = dtype
        knots = meta.get("obs_rank_knots")
        self.scale_obs = (lambda obs: obs) if knots is None else RankScaling(knots)

    def _psi(self, obs, act):
        return self.model(self.torch.cat([obs, act])[None])[0]

    def repair(self, obs: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        torch = self.torch
        start = time.perf_counter()
        obs_t = torch.as_tensor(self.scale_obs(finite_input("observation", obs)), dtype=self.dtype)
        a0 = torch.as_tensor(finite_input("action", action), dtype=self.dtype)
        with torch.no_grad():
            psi_before = float(self._psi(obs_t, a0))
        evals = 1
        if psi_before >= self.psi_thres:
            return a0.numpy().astype(np.float64), {"repaired": False, "psi_before": psi_before,
                                                   "psi_after": psi_before, "model_evals": evals,
                                                   "seconds": time.perf_counter() - start}
        a = a0.clone()
        for _ in range(self.iterations):
            a.requires_grad_(True)
            loss = (self._psi(obs_t, a) - self.psi_max) ** 2
            (grad,) = torch.autograd.grad(loss, a)
            with torch.no_grad():
                a = a - self.epsilon * torch.sign(grad)
                psi = float(self._psi(obs_t, a))
            evals += 2
            if self.psi_thres <= psi <= self.psi_max:
                break
        with torch.no_grad():
            repaired = torch.clamp(a0 + self.alpha * (a - a0), self.a_min, self.a_max)
            psi_after = float(self._psi(obs_t, repaired))
        return repaired.numpy().astype(np.float64), {"repaired": True, "psi_before": psi_before,
                                                     "psi_after": psi_after, "model_evals": evals + 1,
                                                     "seconds": time.perf_counter() - start}


class RepairedPolicy:
    """``policy`` with every action passed through ``repairer``. ``last_info`` keeps the
    repairer's info of the latest call; ``calls``, ``repairs`` and ``seconds`` add up."""

    def __init__(self, policy: Policy, repairer: Repairer) -> None:
        self.policy, self.repairer = policy, repairer
        self.last_info: dict[str, Any] = {}
        self.calls = self.repairs = 0
        self.seconds = 0.0

    def reset(self, seed: int) -> None:
        reset_policy(self.policy, seed)
        reset_policy(self.repairer, seed)  # a repairer with episode state (a carried patch) starts afresh

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        action, self.last_info = self.repairer.repair(obs, self.policy(obs))
        self.calls += 1
        self.repairs += bool(self.last_info["repaired"])
        self.seconds += self.last_info["seconds"]
        return action


class RepairWrapper(gym.Wrapper):
    """Repairs each action given the observation it answers, for any gymnasium env with
    Box spaces; the repairer's info is in ``info["repair"]``, with ``shift``, the largest
    change the repair made to one action dimension: against the noise M was fitted on, it
    says whether a repaired action is still among the actions M has seen."""

    def __init__(self, env: gym.Env, repairer: Repairer) -> None:
        super().__init__(env)
        for name, space in (("observation", env.observation_space), ("action", env.action_space)):
            if not isinstance(space, gym.spaces.Box):
                raise TypeError(f"RepairWrapper needs Box spaces; the {name} space is {space}")
        predictor = getattr(repairer, "predictor", None)
        if predictor is not None:
            predictor.check(np.zeros(env.observation_space.shape), np.zeros(env.action_space.shape))
        self.repairer = repairer
        self._obs: np.ndarray | None = None

    def reset(self, **kwargs):
        self._obs, info = self.env.reset(**kwargs)
        reset_policy(self.repairer, kwargs.get("seed"))  # a repairer with episode state starts afresh
        return self._obs, info

    def step(self, action):
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        repaired, repair_info = self.repairer.repair(self._obs, action)
        shift = 0.0  # measured on repaired steps only: this runs inside every timed env step
        if repair_info["repaired"]:
            shift = float(np.max(np.abs(np.asarray(repaired, np.float64) - np.asarray(action, np.float64))))
        self._obs, reward, terminated, truncated, info = self.env.step(repaired.astype(self.env.action_space.dtype))
        return self._obs, reward, terminated, truncated, {**info, "repair": {**repair_info, "shift": shift}}
