"""MORTAR's monitor and BIM repair for one pair as one compiled call (numba).

A repaired step is five forward passes and three action gradients of a 2 × 64 network;
in numpy each is a handful of calls of ~1 µs, so the step costs call overhead, not
arithmetic. Compiled, the whole of Algorithm 2 is one call. The numpy path in
:class:`~mortar_bench.mortar.repair.MortarRepairer` stays the reference; the tests check
that both give the same actions and predictions to 1e-9.

Only networks of the suite's shape (one hidden layer between the first and the output,
``predictor.HIDDEN``) are compiled; others use numpy. :func:`mlp` is SafeExp's g(s) the same way."""
from __future__ import annotations

import os

import numpy as np

try:  # numba is part of the `mortar` extra; without it (or with MORTAR_BENCH_NO_NUMBA=1) numpy runs
    if os.environ.get("MORTAR_BENCH_NO_NUMBA"):
        raise ImportError("disabled by MORTAR_BENCH_NO_NUMBA")
    from numba import njit
except ImportError:  # pragma: no cover - exercised where numba is absent
    njit = None

AVAILABLE = njit is not None


def _forward(base, w1_act, act, w2, b2, w_out, b_out, h1, pre2):
    """ψ; fills the hidden activations h1 and the second pre-activations pre2 for the gradient."""
    n1, n_act = w1_act.shape
    for i in range(n1):
        s = base[i]
        for j in range(n_act):
            s += w1_act[i, j] * act[j]
        h1[i] = s if s > 0.0 else 0.0
    psi = b_out
    for i in range(w2.shape[0]):
        s = b2[i]
        for j in range(n1):  # branch-free, so the loop vectorises
            s += w2[i, j] * h1[j]
        pre2[i] = s
        if s > 0.0:
            psi += w_out[i] * s
    return psi


def _gradient_sign(w1_act, w2t, w_out, h1, pre2, v, out):
    """sign(dψ/da) from the last forward pass (w2t: the second layer transposed)."""
    n1, n_act = w1_act.shape
    for i in range(pre2.shape[0]):
        v[i] = w_out[i] if pre2[i] > 0.0 else 0.0
    for k in range(n_act):
        out[k] = 0.0
    for j in range(n1):
        if h1[j] > 0.0:
            g = 0.0
            for i in range(v.shape[0]):
                g += v[i] * w2t[j, i]
            for k in range(n_act):
                out[k] += g * w1_act[j, k]
    for k in range(n_act):
        out[k] = 1.0 if out[k] > 0.0 else (-1.0 if out[k] < 0.0 else 0.0)


def _repair(obs, a0, w1_obs, b1, w1_act, w2, w2t, b2, w_out, b_out, psi_thres, psi_max, epsilon, iterations, alpha,
            a_min, a_max, out):
    """Algorithm 2 for one pair: writes the action to execute into ``out`` and returns
    (status, repaired, ψ before, ψ after, model evaluations); status 1 or 2: the observation
    or the action holds NaN or inf, and nothing was computed."""
    for j in range(obs.shape[0]):
        if not np.isfinite(obs[j]):
            return 1, False, np.nan, np.nan, 0
    for k in range(a0.shape[0]):
        if not np.isfinite(a0[k]):
            return 2, False, np.nan, np.nan, 0
    n1 = w1_obs.shape[0]
    base = np.empty(n1)
    for i in range(n1):
        s = b1[i]
        for j in range(obs.shape[0]):
            s += w1_obs[i, j] * obs[j]
        base[i] = s
    h1, pre2, v = np.empty(n1), np.empty(w2.shape[0]), np.empty(w2.shape[0])
    psi = _forward(base, w1_act, a0, w2, b2, w_out, b_out, h1, pre2)
    psi_before, evals = psi, 1
    n_act = a0.shape[0]
    if psi >= psi_thres:
        for k in range(n_act):
            out[k] = a0[k]
        return 0, False, psi_before, psi, evals
    a, sign = a0.copy(), np.empty(n_act)
    for _ in range(iterations):
        step = -epsilon if psi > psi_max else epsilon
        _gradient_sign(w1_act, w2t, w_out, h1, pre2, v, sign)
        for k in range(n_act):
            a[k] = a[k] + step * sign[k]
        psi = _forward(base, w1_act, a, w2, b2, w_out, b_out, h1, pre2)
        evals += 1
        if psi_thres <= psi <= psi_max:
            break
    changed = False
    for k in range(n_act):
        v = min(max(a0[k] + alpha * (a[k] - a0[k]), a_min[k]), a_max[k])
        out[k] = v
        if v != a[k]:
            changed = True
    if changed:
        psi = _forward(base, w1_act, out, w2, b2, w_out, b_out, h1, pre2)
        evals += 1
    return 0, True, psi_before, psi, evals


def _mlp(x, w1, b1, w2, b2, w3, b3, out):
    """A 2-hidden-layer ReLU network: out = w3 relu(w2 relu(w1 x + b1) + b2) + b3."""
    h1, h2 = np.empty(w1.shape[0]), np.empty(w2.shape[0])
    for i in range(w1.shape[0]):
        s = b1[i]
        for j in range(x.shape[0]):
            s += w1[i, j] * x[j]
        h1[i] = s if s > 0.0 else 0.0
    for i in range(w2.shape[0]):
        s = b2[i]
        for j in range(h1.shape[0]):
            s += w2[i, j] * h1[j]
        h2[i] = s if s > 0.0 else 0.0
    for i in range(w3.shape[0]):
        s = b3[i]
        for j in range(h2.shape[0]):
            s += w3[i, j] * h2[j]
        out[i] = s


def _knot_rank(x, knots, j, count):
    """Feature j's rank in [0, 1] of x given ``count`` of its knots at or below x."""
    k = knots.shape[1]
    if count <= 0:
        return 0.0
    if count >= k:
        return 1.0
    low, high = knots[j, count - 1], knots[j, count]
    fraction = min(max((x - low) / (high - low), 0.0), 1.0)  # high > low: x lies between them
    return (count - 1 + fraction) / (k - 1)


def _rank_row(x, knots, clip, out):
    """One observation's per-feature ranks among ``knots``, within [clip, 1 − clip]
    (predictor.RankScaling's rule, NaN for a non-finite value), for the once-per-step scaling
    of a rank-scaled M: numpy's clip alone costs more than this whole loop on 20 features."""
    for j in range(knots.shape[0]):
        xj = x[j]
        if not np.isfinite(xj):
            out[j] = np.nan
            continue
        at_or_below, below = 0, 0
        for i in range(knots.shape[1]):
            if knots[j, i] <= xj:
                at_or_below += 1
                if knots[j, i] < xj:
                    below += 1
        rank = 0.5 * (_knot_rank(xj, knots, j, at_or_below) + _knot_rank(xj, knots, j, below))
        out[j] = min(max(rank, clip), 1.0 - clip)


if AVAILABLE:
    # reassociation lets the dot products vectorise; it moves results by ~1e-15, within the
    # 1e-9 the compiled path is held to
    _FAST = {"reassoc", "contract"}
    _forward = njit(cache=True, fastmath=_FAST)(_forward)
    _gradient_sign = njit(cache=True, fastmath=_FAST)(_gradient_sign)
    repair_pair = njit(cache=True, fastmath=_FAST)(_repair)
    mlp = njit(cache=True, fastmath=_FAST)(_mlp)
    _knot_rank = njit(cache=True)(_knot_rank)
    rank_row = njit(cache=True)(_rank_row)
else:  # pragma: no cover
    repair_pair = mlp = rank_row = None
