"""The label-noise ceiling: resampled futures from saved states, and the AUCs made from them."""
import json

import numpy as np
import pytest

from mortar_bench.cli import main
from mortar_bench.mortar.ceiling import CeilingPlan, ResampledPair, ceiling_metrics, resampled_pairs
from mortar_bench.mortar.diagnostics import decided
from mortar_bench.policies import make_policy
from mortar_bench.report.ceiling import ceiling_table

pytest.importorskip("mujoco")



def test_noise_free_finishes_end_as_the_recorded_episode(env):
    """σ = 0: every finish from a restored state is the recorded episode's own end, so the share
    of safe finishes is the recorded label itself, and the pairs are undecided ones."""
    policy = make_policy("scripted", env.task)
    pairs = [p for seed in (3, 4) for p in resampled_pairs(env, policy, "strict", 0.0, seed, 11, CeilingPlan(3, 3))]
    assert len(pairs) == 6
    assert all(p.p_safe == float(p.safe) for p in pairs)
    assert not decided(env.task, "strict", np.array([p.obs for p in pairs])).any()


def test_noisy_finishes_differ_after_the_same_action(env):
    """With noise the finishes draw fresh futures (a finish that replayed the recorded noise would
    always end with the recorded label), while the action at the saved step stays the recorded one
    (resampled_pairs checks it)."""
    policy = make_policy("scripted", env.task)
    pairs = [p for seed in range(5) for p in resampled_pairs(env, policy, "standard", 6.4, seed, 11, CeilingPlan(2, 6))]
    assert any(0 < p.p_safe < 1 for p in pairs)
    again = [p for seed in range(5) for p in resampled_pairs(env, policy, "standard", 6.4, seed, 11, CeilingPlan(2, 6))]
    assert [p.p_safe for p in again] == [p.p_safe for p in pairs]  # seeded: it repeats


def test_a_forgetful_finish_keeps_the_first_action_and_redraws_the_noise_after_it():
    from mortar_bench.mortar.ceiling import ForgetfulAfterFirst
    from mortar_bench.mortar.collect import NoisyPolicy

    def noisy():  # correlation far beyond the horizon: with memory the noise never changes
        return NoisyPolicy(lambda obs: np.zeros(3), 0.5, np.random.default_rng(0), -5 * np.ones(3), 5 * np.ones(3),
                           correlation=1e12)

    remembering, forgetting = noisy(), ForgetfulAfterFirst(noisy())
    first = remembering(None)
    np.testing.assert_array_equal(forgetting(None), first)
    np.testing.assert_allclose(remembering(None), first, atol=1e-6)
    assert np.abs(forgetting(None) - first).max() > 0.05


def _pairs(safe, p_safe, per_episode=2):
    return [ResampledPair(np.zeros(2), np.zeros(1), s, p, i // per_episode) for i, (s, p) in enumerate(zip(safe, p_safe))]


def test_ceiling_auc_ranks_recorded_labels_by_the_share_of_safe_finishes():
    safe = [True, True, False, False, True, False, True, False]
    perfect = ceiling_metrics(_pairs(safe, [0.9, 0.8, 0.1, 0.2, 0.7, 0.3, 0.6, 0.4]), bootstrap=200)
    assert perfect["ceiling_auc"] == 1.0 and perfect["episodes"] == 4 and perfect["unsafe_pairs"] == 4
    reversed_ = ceiling_metrics(_pairs(safe, [0.1, 0.2, 0.9, 0.8, 0.3, 0.7, 0.4, 0.6]), bootstrap=200)
    assert reversed_["ceiling_auc"] == 0.0
    # M's predicted robustness: higher is safer; one unsafe pair ranked above one safe pair
    model = ceiling_metrics(_pairs(safe, [0.5] * 8), np.array([4, 3, 1, 2, 5, 3.5, 6, 0.0]), bootstrap=500)
    assert model["ceiling_auc"] == 0.5 and model["model_auc"] == pytest.approx(15 / 16)
    low, high = model["model_auc_ci95"]
    assert low <= model["model_auc"] <= high and low < 1.0
    assert model["ambiguous_pairs"] == 1.0


def test_the_table_counts_cells_whose_ceiling_misses_the_goal(tmp_path):
    def result(task, auc, ci):
        return {"config": {"backend": "mujoco", "task": task, "policy": "zoo:ppo", "spec": "strict"}, "sigma": 0.4,
                "plan": {"episodes": 60, "points": 2, "resamples": 12}, "pairs": 120, "unsafe_pairs": 80,
                "ambiguous_pairs": 0.4, "ceiling_auc": auc, "ceiling_auc_ci95": ci, "model_on_these_pairs": False,
                "test_split_undecided_auc": {"model": 0.8, "state_only": 0.81}}

    for name, auc, ci in (("a", 0.95, [0.9, 0.99]), ("b", 0.86, [0.8, 0.93]), ("c", 0.7, [0.6, 0.8])):
        (tmp_path / f"{name}.json").write_text(json.dumps(result("cube_stack", auc, ci)))
    table = ceiling_table(tmp_path)
    assert "| mujoco | cube_stack | PPO | strict | 0.4 | 60 × 2 × 12 | 120 (80 unsafe) | 40% | 0.700 [0.60, 0.80] |" in table
    assert "– (predictor not in this cache)" in table
    assert "Of 3 cells with both labels among their pairs, the ceiling is below the 0.90 goal on 2, and its whole interval on 1" in table
    assert "bound nothing" not in table
    forgotten = result("cube_stack", 0.5, [0.4, 0.6])
    forgotten["plan"]["noise_memory"] = False
    (tmp_path / "d.json").write_text(json.dumps(forgotten))
    table = ceiling_table(tmp_path)  # a forgotten-noise row is no bound: the counts stay, a note says why
    assert "60 × 2 × 12, noise forgotten" in table and "Of 3 cells" in table and "bound nothing" in table


def test_bad_plans_and_cells_without_a_predictor_are_usage_errors(tmp_path, capsys):
    cell = {"format": "mortar-bench cell", "cell_id": "x", "config": {}, "status": "failed", "methods": {},
            "reason": "boom"}
    path = tmp_path / "x.json"
    path.write_text(json.dumps(cell))
    assert main(["rq1-ceiling", str(path), "--out", str(tmp_path / "out")]) == 2
    assert "has no fitted predictor" in capsys.readouterr().err
    cell.update(status="done", pipeline={"predictor": {"file": "p.pt"}})
    path.write_text(json.dumps(cell))
    assert main(["rq1-ceiling", str(path), "--resamples", "1", "--out", str(tmp_path / "out")]) == 2
    assert "resamples >= 2" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
