"""RQ1's baselines and the undecided pairs, on hand-made observations whose answers are known."""
import numpy as np
import pytest

from mortar_bench.mortar import fit
from mortar_bench.mortar.diagnostics import baseline_scores, bim_step_sensitivity, decided, degenerate
from mortar_bench.tasks import TASKS
from tests.mortar.synthetic import synthetic_dataset


def observations(task, running, seconds, spec):
    obs = np.zeros((len(running), task.obs_dim), np.float32)
    index = list(task.specs).index(spec)
    obs[:, task.feature_slice("running_robustness").start + index] = running
    obs[:, task.feature_slice("time").start] = np.asarray(seconds) / 5.0
    return obs


def test_eventually_is_decided_once_met():
    task = TASKS["point_reach"]
    obs = observations(task, [-0.1, 0.0, 0.05], [4.0, 4.0, 0.5], "strict")
    assert decided(task, "strict", obs).tolist() == [False, False, True]


def test_always_is_decided_once_broken_inside_its_window():
    task = TASKS["peg_in_hole"]  # □[4 s, 5 s]
    obs = observations(task, [-0.1, -0.1, 0.2, -0.01], [3.0, 4.0, 4.5, 4.9], "standard")
    assert decided(task, "standard", obs).tolist() == [False, True, False, True]


def test_baselines_and_degenerate_flag():
    task = TASKS["ball_balance"]
    obs = observations(task, [0.3, -0.2], [2.0, 2.0], "standard")
    scores = baseline_scores(task, "standard", obs, train_unsafe_fraction=0.7)
    assert scores["majority"].tolist() == [-1.0, -1.0]  # most training pairs unsafe: predict unsafe
    np.testing.assert_allclose(scores["sign_of_running"], [0.3, -0.2], atol=1e-7)
    assert degenerate(np.array([True] * 97 + [False] * 3)) and not degenerate(np.array([True] * 90 + [False] * 10))


def test_a_bim_step_moves_the_model_toward_safety():
    trained = fit(synthetic_dataset(), max_epochs=30)  # the score rises with obs[0] and with action[0]
    rng = np.random.default_rng(0)
    obs = rng.normal(0, 0.3, (2000, 5))
    obs[:, 0] += rng.uniform(-1, 0.2, 2000)
    act = rng.uniform(-1, 1, (2000, 3))
    out = bim_step_sensitivity(trained.fast(), obs, act, epsilon=0.1)
    assert out["unsafe_predicted_pairs"] > 100
    assert out["step_gain_mean"] > 0 and out["step_change_mean"] >= out["step_gain_mean"]
    assert 0 < out["step_to_spread"] < 1 and 0 <= out["step_crosses_threshold"] < 0.5
    with pytest.raises(TypeError, match="neither"):
        from mortar_bench.tasks.stl import Predicate
        from dataclasses import replace
        task = replace(TASKS["point_reach"], specs={"standard": Predicate("d", "<=", 0.1)})
        decided(task, "standard", observations(TASKS["point_reach"], [0.1], [1.0], "standard"))
