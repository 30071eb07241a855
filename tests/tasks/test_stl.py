"""Robustness values worked out by hand for each operator and for every task spec."""
import math

import numpy as np
import pytest

from mortar_bench.tasks import TASKS
from mortar_bench.tasks.stl import Always, And, Eventually, Predicate, RunningRobustness, describe, robustness, to_rtamt

HZ = 60


def trace(values):
    return {"d": list(values)}


def test_eventually_is_best_margin_over_the_trace():
    f = Eventually(Predicate("d", "<=", 0.24))
    assert robustness(f, trace([1.0, 0.5, 0.3, 0.2, 0.5]), HZ) == pytest.approx(0.04)


def test_eventually_never_reached_is_negative_margin_of_closest_approach():
    f = Eventually(Predicate("d", "<=", 0.06))
    assert robustness(f, trace([0.5, 0.1, 0.3]), HZ) == pytest.approx(-0.04)


def test_exactly_on_the_tolerance_is_zero():
    f = Eventually(Predicate("d", "<=", 0.24))
    assert robustness(f, trace([0.5, 0.24, 0.3]), HZ) == pytest.approx(0.0, abs=1e-12)


def test_always_with_interval_ignores_samples_before_it():
    # d violates the bound only during the first second (steps 0..59)
    values = [0.3] * 60 + [0.1] * 241
    f = Always(Predicate("d", "<=", 0.25), (1.0, 5.0))
    assert robustness(f, trace(values), HZ) == pytest.approx(0.15)
    values[60] = 0.3  # first sample inside the window
    assert robustness(f, trace(values), HZ) == pytest.approx(-0.05)
    values[60] = 0.1
    values[300] = 0.26  # last sample (t = 5 s) is inside the closed window
    assert robustness(f, trace(values), HZ) == pytest.approx(-0.01)


def test_always_peg_window_is_last_second():
    values = [1.0] * 240 + [0.02] * 61
    f = TASKS["peg_in_hole"].specs["standard"]
    assert robustness(f, trace(values), HZ) == pytest.approx(0.10)
    values[239] = 0.0  # just before 4 s: outside the window, changes nothing
    assert robustness(f, trace(values), HZ) == pytest.approx(0.10)


def test_conjunction_is_pointwise_minimum_then_eventually_maximum():
    f = Eventually(And(Predicate("d", "<=", 0.024), Predicate("z", ">=", 0.0)))
    signals = {"d": [0.1, 0.01, 0.0, 0.02], "z": [0.05, -0.01, 0.005, 0.03]}
    # per step min(0.024 - d, z): -0.076, -0.01, 0.005, 0.004 -> max 0.005
    assert robustness(f, signals, HZ) == pytest.approx(0.005)


@pytest.mark.parametrize("task", list(TASKS))
def test_every_task_spec_scores_a_satisfying_and_a_violating_trace(task):
    for name, f in TASKS[task].specs.items():
        signals = {"d": [0.0] * 301, "z": [0.05] * 301}
        assert robustness(f, signals, HZ) > 0, (task, name)
        signals = {"d": [1.0] * 301, "z": [0.05] * 301}
        assert robustness(f, signals, HZ) < 0, (task, name)


def test_nan_in_a_signal_is_a_clear_error():
    with pytest.raises(ValueError, match="'d' contains NaN"):
        robustness(Eventually(Predicate("d", "<=", 0.1)), trace([0.2, math.nan, 0.0]), HZ)


def test_window_after_the_trace_end_is_an_error_not_vacuous_truth():
    f = Always(Predicate("d", "<=", 0.1), (6.0, 7.0))
    with pytest.raises(ValueError, match="needs samples from step 360"):
        robustness(f, trace([0.0] * 301), HZ)


def test_window_partly_past_the_end_uses_the_samples_there():
    f = Always(Predicate("d", "<=", 0.1), (4.0, 6.0))
    assert robustness(f, trace([0.0] * 241 + [0.05] * 60), HZ) == pytest.approx(0.05)


def test_missing_and_ragged_signals_are_errors():
    f = Eventually(And(Predicate("d", "<=", 0.024), Predicate("z", ">=", 0.0)))
    with pytest.raises(ValueError, match="missing"):
        robustness(f, {"d": [0.0]}, HZ)
    with pytest.raises(ValueError, match="one length"):
        robustness(f, {"d": [0.0, 0.1], "z": [0.0]}, HZ)


def test_interval_bounds_must_be_whole_control_steps():
    with pytest.raises(ValueError, match="whole number"):
        to_rtamt(Always(Predicate("d", "<=", 0.1), (0.005, 1.0)), HZ)


def test_repeated_evaluation_is_stateless():
    f = TASKS["ball_balance"].specs["strict"]
    rng = np.random.default_rng(0)
    a, b = rng.uniform(0, 0.2, 301), rng.uniform(0, 0.2, 301)
    first = robustness(f, trace(a), HZ)
    robustness(f, trace(b), HZ)
    assert robustness(f, trace(a), HZ) == first == pytest.approx(0.1 - a[60:].max())


def test_describe_uses_the_papers_symbols():
    assert describe(TASKS["peg_in_hole"].specs["standard"]) == "□[4s, 5s] (d <= 0.12)"
    assert describe(TASKS["point_reach"].specs["strict"]) == "◇ (d <= 0.06)"


@pytest.mark.parametrize(
    "formula",
    [Eventually(Predicate("d", "<=", 0.2)), Always(Predicate("d", "<=", 0.5), (1.0, 4.0)),
     Eventually(And(Predicate("d", "<=", 0.3), Predicate("z", ">=", 0.0)), (0.5, 2.0)), Always(Predicate("d", "<=", 0.5))],
    ids=["eventually", "always-window", "eventually-and-window", "always"],
)
def test_running_robustness_ends_at_the_trajectory_robustness(formula):
    rng = np.random.default_rng(3)
    d, z = rng.uniform(0, 1, 301), rng.uniform(-0.1, 0.1, 301)
    monitor = RunningRobustness(formula, 60)
    running = [monitor.update({"d": a, "z": b}) for a, b in zip(d, z)]
    for end in (120, 200, 300):  # every prefix that covers the window's start
        assert running[end] == pytest.approx(robustness(formula, {"d": d[: end + 1], "z": z[: end + 1]}), abs=1e-12)
    monitor.reset()
    assert monitor.update({"d": d[0], "z": z[0]}) == running[0]


def test_running_robustness_rejects_nested_temporal_operators():
    with pytest.raises(TypeError, match="temporal"):
        RunningRobustness(Eventually(Always(Predicate("d", "<=", 0.1))))
    with pytest.raises(TypeError, match="◇ or □"):
        RunningRobustness(Predicate("d", "<=", 0.1))
