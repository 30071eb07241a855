"""Interval estimates and paired tests from scipy and rliable, not by hand."""
from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy.stats import binomtest

CONFIDENCE = 0.95
LEVEL = round(1 - CONFIDENCE, 12)  # every test's significance level: the report's * and its gains


def wilson(successes: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval of a success rate (scipy's ``proportion_ci``)."""
    if n == 0:
        return float("nan"), float("nan")
    ci = binomtest(int(successes), int(n)).proportion_ci(confidence, method="wilson")
    return float(ci.low), float(ci.high)


def mcnemar(baseline: Sequence[bool], treated: Sequence[bool]) -> dict[str, float | int]:
    """Exact McNemar test of paired outcomes on the same seeds: a two-sided binomial test
    of the discordant episodes (``gained``: baseline failed, treated succeeded; ``lost``:
    the reverse) against p = 1/2. No discordant episodes: p = 1."""
    base, treat = np.asarray(baseline, bool), np.asarray(treated, bool)
    if base.shape != treat.shape:
        raise ValueError(f"paired outcomes need equal lengths, got {base.shape} and {treat.shape}")
    gained, lost = int(np.sum(~base & treat)), int(np.sum(base & ~treat))
    p = binomtest(gained, gained + lost, 0.5).pvalue if gained + lost else 1.0
    return {"gained": gained, "lost": lost, "p_value": float(p)}


def outcome(test: dict[str, float | int], level: float = LEVEL) -> int:
    """+1 for a significant gain, −1 for a significant loss, 0 otherwise, from a
    :func:`mcnemar` result: one rule, so the report's tables cannot disagree on a cell."""
    if test["p_value"] >= level:
        return 0
    return int(np.sign(test["gained"] - test["lost"]))


def seed_homogeneity(successes: Sequence[int], episodes: Sequence[int], resamples: int = 9999,
                     seed: int = 0) -> float:
    """p of "every pipeline seed has the same success rate": the χ² test of the seeds × outcome
    table, its p drawn by Monte Carlo over tables with the same margins (scipy), so that rates
    near 0 or 1, whose expected counts are small, keep the test's level. A small p says the
    seeds differ more than their episodes explain, so a row's pooled interval understates the
    uncertainty of a rerun. 1 where every episode of every seed has the same outcome."""
    from scipy.stats import MonteCarloMethod, chi2_contingency

    won, n = np.asarray(successes, int), np.asarray(episodes, int)
    if won.shape != n.shape or won.size < 2:
        raise ValueError(f"need the successes and episodes of two or more seeds, got {won.tolist()} of {n.tolist()}")
    table = np.stack([won, n - won], axis=1)
    if (table.sum(axis=0) == 0).any():
        return 1.0
    method = MonteCarloMethod(n_resamples=resamples, rng=np.random.default_rng(seed))
    return float(chi2_contingency(table, correction=False, method=method).pvalue)


def aggregate(scores: dict[str, np.ndarray], reps: int = 2000, seed: int = 0) -> dict[str, dict[str, float]]:
    """rliable's IQM with stratified-bootstrap 95 % intervals, per method, of a
    (runs × cells) score matrix each. rliable resamples with numpy's global generator,
    so it is seeded here and restored after."""
    from rliable import library as rly
    from rliable import metrics

    state = np.random.get_state()
    np.random.seed(seed)
    try:
        point, interval = rly.get_interval_estimates(scores, lambda x: np.array([metrics.aggregate_iqm(x)]), reps=reps)
    finally:
        np.random.set_state(state)
    return {m: {"iqm": float(point[m][0]), "low": float(interval[m][0, 0]), "high": float(interval[m][1, 0])}
            for m in scores}


def probability_of_improvement(x: np.ndarray, y: np.ndarray, reps: int = 2000, seed: int = 0) -> dict[str, float]:
    """rliable's P(X > Y) over cells with a 95 % bootstrap interval; x and y are
    (runs × cells) matrices on the same cells."""
    from rliable import library as rly
    from rliable import metrics

    state = np.random.get_state()
    np.random.seed(seed)
    try:
        point, interval = rly.get_interval_estimates({"pair": (x, y)}, metrics.probability_of_improvement, reps=reps)
    finally:
        np.random.set_state(state)
    low, high = np.asarray(interval["pair"], float).ravel()
    return {"probability": float(np.asarray(point["pair"]).ravel()[0]), "low": float(low), "high": float(high)}
