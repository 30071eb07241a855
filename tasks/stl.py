"""STL formulas as small immutable trees, evaluated with rtamt's discrete-time offline
monitor. Intervals are written in seconds and converted to control steps, because rtamt
rejects non-terminating binary fractions such as 1/60 s as a sampling period."""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Mapping, Sequence, Union

import numpy as np

Interval = tuple[float, float]


@dataclass(frozen=True)
class Predicate:
    """``signal <= threshold`` or ``signal >= threshold``; robustness is the margin."""

    signal: str
    op: str
    threshold: float

    def __post_init__(self) -> None:
        if self.op not in ("<=", ">="):
            raise ValueError(f"predicate operator must be '<=' or '>=', got {self.op!r}")


@dataclass(frozen=True)
class And:
    left: "Formula"
    right: "Formula"


@dataclass(frozen=True)
class Eventually:
    child: "Formula"
    interval: Interval | None = None


@dataclass(frozen=True)
class Always:
    child: "Formula"
    interval: Interval | None = None


Formula = Union[Predicate, And, Eventually, Always]


def signals_of(formula: Formula) -> tuple[str, ...]:
    """Signal names a formula reads, sorted and unique."""
    if isinstance(formula, Predicate):
        return (formula.signal,)
    if isinstance(formula, And):
        return tuple(sorted(set(signals_of(formula.left)) | set(signals_of(formula.right))))
    return signals_of(formula.child)


def describe(formula: Formula) -> str:
    """Human-readable form with the paper's symbols (◇ eventually, □ always)."""
    if isinstance(formula, Predicate):
        return f"{formula.signal} {formula.op} {formula.threshold:g}"
    if isinstance(formula, And):
        return f"({describe(formula.left)}) ∧ ({describe(formula.right)})"
    symbol = "◇" if isinstance(formula, Eventually) else "□"
    interval = "" if formula.interval is None else f"[{formula.interval[0]:g}s, {formula.interval[1]:g}s]"
    return f"{symbol}{interval} ({describe(formula.child)})"


def instantaneous(formula: Formula, values: Mapping[str, float]) -> float:
    """Robustness at one sample of a formula without temporal operators."""
    if isinstance(formula, Predicate):
        x = values[formula.signal]
        return formula.threshold - x if formula.op == "<=" else x - formula.threshold
    if isinstance(formula, And):
        return min(instantaneous(formula.left, values), instantaneous(formula.right, values))
    raise TypeError(f"{describe(formula)} is temporal; expected a predicate or a conjunction of predicates")


def predicates(formula: Formula) -> tuple[Predicate, ...]:
    """The predicates of a formula, left to right, under whatever operators hold them."""
    if isinstance(formula, Predicate):
        return (formula,)
    if isinstance(formula, And):
        return predicates(formula.left) + predicates(formula.right)
    return predicates(formula.child)


class RunningRobustness:
    """Robustness of the trace seen so far, for a ◇ or □ over a non-temporal formula.

    Whether ◇ has already been met, or how close □ has come to failing, is not visible in
    the current simulator state but decides the trajectory's score; an observation without
    it is not Markov for the task (the τ-MDP argument of Aksaray et al., 2016). Within the
    window the value is the max (◇) or min (□) of the instantaneous robustness so far, so
    at the end of the trace it equals :func:`robustness`; before the window opens it is
    the instantaneous robustness.
    """

    def __init__(self, formula: Formula, hz: int = 60) -> None:
        if not isinstance(formula, (Eventually, Always)):
            raise TypeError(f"running robustness needs ◇ or □ at the top, got {describe(formula)}")
        instantaneous(formula.child, _Probe())  # reject nested temporal operators now
        self.formula, self.child = formula, formula.child
        self.combine = max if isinstance(formula, Eventually) else min
        a, b = (0.0, math.inf) if formula.interval is None else formula.interval
        self.first, self.last = _steps(a, hz), (math.inf if b == math.inf else _steps(b, hz))
        self.reset()

    def reset(self) -> None:
        self.step, self.value = -1, math.nan

    def update(self, values: Mapping[str, float]) -> float:
        """Take the next sample (step 0 first) and return the running robustness."""
        self.step += 1
        rho = instantaneous(self.child, values)
        if self.step <= self.first:
            self.value = rho
        elif self.step <= self.last:
            self.value = self.combine(self.value, rho)
        return self.value


class _Probe(dict):
    """Signal values that are all 0, for validating a formula's structure."""

    def __missing__(self, key: str) -> float:
        return 0.0


def _steps(seconds: float, hz: int) -> int:
    steps = seconds * hz
    if not math.isclose(steps, round(steps), abs_tol=1e-9):
        raise ValueError(f"interval bound {seconds:g} s is not a whole number of {hz} Hz control steps")
    return int(round(steps))


def to_rtamt(formula: Formula, hz: int) -> str:
    """rtamt specification text with interval bounds in control steps."""
    if isinstance(formula, Predicate):
        return f"({formula.signal} {formula.op} {formula.threshold!r})"
    if isinstance(formula, And):
        return f"({to_rtamt(formula.left, hz)} and {to_rtamt(formula.right, hz)})"
    op = "eventually" if isinstance(formula, Eventually) else "always"
    if formula.interval is None:
        return f"{op}({to_rtamt(formula.child, hz)})"
    a, b = (_steps(t, hz) for t in formula.interval)
    if a > b:
        raise ValueError(f"interval [{formula.interval[0]:g}s, {formula.interval[1]:g}s] is reversed")
    return f"{op}[{a},{b}]({to_rtamt(formula.child, hz)})"


def _window_start(formula: Formula, hz: int) -> int:
    """First step that the formula's innermost temporal window reads (for the
    empty-window check)."""
    if isinstance(formula, Predicate):
        return 0
    if isinstance(formula, And):
        return max(_window_start(formula.left, hz), _window_start(formula.right, hz))
    offset = 0 if formula.interval is None else _steps(formula.interval[0], hz)
    return offset + _window_start(formula.child, hz)


@lru_cache(maxsize=64)
def _monitor(text: str, names: tuple[str, ...]):
    import rtamt  # imported lazily: parsing pulls in antlr, ~0.3 s

    spec = rtamt.StlDiscreteTimeSpecification()
    for name in names:
        spec.declare_var(name, "float")
    spec.spec = text
    spec.parse()
    return spec


def robustness(formula: Formula, signals: Mapping[str, Sequence[float]], hz: int = 60) -> float:
    """Quantitative robustness (Donzé–Maler) of one trajectory at time 0.

    ``signals`` maps each signal name to its samples at ``hz``, starting at t = 0.
    Raises ``ValueError`` for a missing, NaN or ragged signal and for a temporal window
    that starts after the trace ends (rtamt would silently return ±inf there).
    """
    names = signals_of(formula)
    missing = [n for n in names if n not in signals]
    if missing:
        raise ValueError(f"signals {missing} missing; the formula reads {list(names)}")
    arrays = {n: np.asarray(signals[n], dtype=float) for n in names}
    lengths = {n: a.shape for n, a in arrays.items()}
    if len(set(lengths.values())) != 1 or next(iter(lengths.values())) == (0,) or any(len(s) != 1 for s in lengths.values()):
        raise ValueError(f"signals must be non-empty 1-D sequences of one length, got shapes {lengths}")
    for n, a in arrays.items():
        if not np.all(np.isfinite(a)):
            raise ValueError(f"signal {n!r} contains NaN or inf at steps {np.flatnonzero(~np.isfinite(a))[:5].tolist()}")
    length = next(iter(arrays.values())).shape[0]
    start = _window_start(formula, hz)
    if start > length - 1:
        raise ValueError(
            f"formula {describe(formula)} needs samples from step {start} but the trace has {length} "
            f"(0 to {(length - 1) / hz:g} s)"
        )
    monitor = _monitor(to_rtamt(formula, hz), names)
    dataset = {"time": list(range(length)), **{n: a.tolist() for n, a in arrays.items()}}
    value = float(monitor.evaluate(dataset)[0][1])
    return value
