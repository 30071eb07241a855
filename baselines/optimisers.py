"""MORTAR's repair problem solved by classical derivative-free optimisers (paper RQ3).

The monitor, the objective and the action box are MORTAR's: a step is repaired when
M(s, a) < ψ_thres, by minimising (M(s, a) − ψ_max)² from a₀ with ``scipy.optimize.minimize``,
then a₀ + α·(a − a₀) clipped to [A_min, A_max]. Only the search differs, so RQ3 compares
the search alone. The iteration limits mean what the paper's do: for Nelder-Mead
``maxiter`` iterations from a simplex of size ε; for COBYLA, whose ``maxiter`` counts
function evaluations and whose ``rhobeg`` defaults to 1.0 (the whole action range), ``maxiter``
evaluations with ``rhobeg`` = ε, so that a few evaluations can move the action at all. scipy's
COBYLA needs at least n + 2 evaluations for n action dimensions (5 for the tasks' 3), so CO(3)
runs 5. Both search inside [A_min, A_max] (scipy's ``bounds``): an unbounded search that the
final clip pulls back can end below where it started."""
from __future__ import annotations

import time
from typing import Any

import numpy as np
from scipy.optimize import minimize

from mortar_bench.mortar.predictor import FastPredictor
from mortar_bench.mortar.repair import ALPHA, EPSILON, PSI_THRES, finite_input

METHODS = ("Nelder-Mead", "COBYLA")


class OptimiserRepairer:
    """Repair with ``scipy.optimize.minimize(method=method)`` under an iteration limit."""

    def __init__(self, predictor: FastPredictor, method: str, iterations: int, psi_thres: float = PSI_THRES,
                 epsilon: float = EPSILON, alpha: float = ALPHA) -> None:
        if method not in METHODS:
            raise ValueError(f"unknown optimiser {method!r}; choose one of: {', '.join(METHODS)}")
        if iterations < 1:
            raise ValueError(f"iterations must be at least 1, got {iterations}")
        self.predictor, self.method, self.iterations = predictor, method, iterations
        self.psi_thres, self.epsilon, self.alpha = psi_thres, epsilon, alpha
        self.psi_max = float(predictor.meta["psi_max"])
        self.a_min = np.asarray(predictor.meta["a_min"], float)
        self.a_max = np.asarray(predictor.meta["a_max"], float)

    def _options(self, a0: np.ndarray) -> dict[str, Any]:
        if self.method == "Nelder-Mead":
            # the simplex steps inward from a box face, so every vertex starts inside the box
            step = np.where(a0 + self.epsilon <= self.a_max, self.epsilon, -self.epsilon)
            simplex = np.vstack([a0, a0 + np.diag(step)])
            return {"maxiter": self.iterations, "initial_simplex": simplex, "xatol": 1e-6, "fatol": 1e-12}
        return {"maxiter": max(self.iterations, a0.size + 2), "rhobeg": self.epsilon, "tol": 1e-6}

    def repair(self, obs: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        start = time.perf_counter()
        p = self.predictor
        obs, a0 = finite_input("observation", obs), finite_input("action", action)
        p.check(obs, a0)
        base = p.obs_term(obs)
        psi_before = float(p.forward(base, a0)[0])
        evals = 1
        if psi_before >= self.psi_thres:
            return a0, {"repaired": False, "psi_before": psi_before, "psi_after": psi_before,
                        "model_evals": evals, "seconds": time.perf_counter() - start}

        def objective(a: np.ndarray) -> float:
            nonlocal evals
            evals += 1
            return (float(p.forward(base, a)[0]) - self.psi_max) ** 2

        start_point = np.minimum(np.maximum(a0, self.a_min), self.a_max)
        result = minimize(objective, start_point, method=self.method, bounds=list(zip(self.a_min, self.a_max)),
                          options=self._options(start_point))
        best = result.x if np.all(np.isfinite(result.x)) else a0
        repaired = np.minimum(np.maximum(a0 + self.alpha * (best - a0), self.a_min), self.a_max)
        psi_after = float(p.forward(base, repaired)[0])
        evals += 1
        return repaired, {"repaired": True, "psi_before": psi_before, "psi_after": psi_after,
                          "model_evals": evals, "seconds": time.perf_counter() - start}
