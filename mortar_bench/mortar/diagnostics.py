"""What a fitted predictor adds, and whether repair can use it.

The observation ends with each spec's running robustness. For a ◇ spec a positive running
robustness already decides the trajectory's label (safe), and for a □ spec a negative one
inside the window decides it (unsafe), so much of a predictor's accuracy can come from that
one input, which no action changes. These diagnostics put trivial baselines beside the
model on the same test pairs (the majority class, the sign of the running robustness, and a
model of the state alone, which says what the action adds), repeat every metric on the
*undecided* pairs, flag degenerate cells, and measure how far one BIM step moves M."""
from __future__ import annotations

from typing import Any

import numpy as np

from mortar_bench.tasks.spec import TaskSpec
from mortar_bench.tasks.stl import Always, Eventually

#: a test split whose minority class is rarer than this is degenerate: metrics say little
DEGENERATE_MINORITY = 0.05


def running_robustness(task: TaskSpec, spec: str, obs: np.ndarray) -> np.ndarray:
    """The spec's running robustness as the observation shows it (clipped to ±5, float32)."""
    index = list(task.specs).index(spec)
    return np.asarray(obs, np.float64)[:, task.feature_slice("running_robustness")][:, index]


def decided(task: TaskSpec, spec: str, obs: np.ndarray) -> np.ndarray:
    """Pairs whose label the running robustness already fixes: ◇ met (> 0), or □ broken
    (< 0) once its window has opened (before it, the value is only the instantaneous one)."""
    formula = task.specs[spec]
    running = running_robustness(task, spec, obs)
    if isinstance(formula, Eventually):
        return running > 0
    if isinstance(formula, Always):
        start = formula.interval[0] if formula.interval else 0.0
        # the time feature is the fraction of the episode elapsed
        seconds = np.asarray(obs, np.float64)[:, task.feature_slice("time")][:, 0] * task.horizon / task.control_hz
        return (running < 0) & (seconds >= start - 0.5 / task.control_hz)
    raise TypeError(f"spec {spec!r} of {task.name} is neither ◇ nor □ at the top")


def baseline_scores(task: TaskSpec, spec: str, obs: np.ndarray, train_unsafe_fraction: float) -> dict[str, np.ndarray]:
    """Scores (higher = safer, threshold 0) of the trivial predictors."""
    majority = -1.0 if train_unsafe_fraction > 0.5 else 1.0
    return {"majority": np.full(len(obs), majority), "sign_of_running": running_robustness(task, spec, obs)}


def degenerate(unsafe: np.ndarray) -> bool:
    share = float(np.mean(unsafe)) if unsafe.size else 0.0
    return min(share, 1.0 - share) < DEGENERATE_MINORITY


def bim_step_sensitivity(fast, obs: np.ndarray, act: np.ndarray, epsilon: float, psi_thres: float = 0.0,
                         limit: int = 20000, seed: int = 0) -> dict[str, Any]:
    """On pairs M predicts unsafe: the mean |M(s, a + ε·sign ∇ₐM) − M(s, a)| of one BIM step
    toward safety, against the spread (std) of M over all pairs. A step far smaller than
    the spread cannot move an unsafe prediction across the threshold."""
    rng = np.random.default_rng(seed)
    if len(obs) > limit:
        rows = rng.choice(len(obs), limit, replace=False)
        obs, act = obs[rows], act[rows]
    obs, act = np.asarray(obs, np.float64), np.asarray(act, np.float64)
    base = fast.obs_term(obs)
    psi, cache = fast.forward(base, act)
    unsafe = psi < psi_thres
    if not unsafe.any():
        return {"unsafe_predicted_pairs": 0, "step_change_mean": float("nan"), "step_gain_mean": float("nan"),
                "psi_std": float(np.std(psi)),
                "step_to_spread": float("nan"), "step_crosses_threshold": float("nan")}
    gradient = fast.action_gradient(cache)
    stepped = act + epsilon * np.sign(gradient)
    after = fast.forward(base, stepped)[0]
    change = np.abs(after - psi)[unsafe]
    return {"unsafe_predicted_pairs": int(unsafe.sum()), "step_change_mean": float(change.mean()),
            "step_gain_mean": float(np.mean((after - psi)[unsafe])),
            "psi_std": float(np.std(psi)), "step_to_spread": float(change.mean() / max(np.std(psi), 1e-12)),
            "step_crosses_threshold": float(np.mean(after[unsafe] >= psi_thres))}
