"""The RQ1 grid: one collect + fit per task x policy, resumable, zoo policies where they exist."""
import json

import pytest

from mortar_bench.mortar import fit
from mortar_bench.policies import zoo
from mortar_bench.harness.rq1 import run_rq1
from tests.mortar.synthetic import synthetic_dataset


@pytest.fixture
def collect_calls(monkeypatch):
    """Replaces collection (minutes per cell) with a synthetic dataset; records each call."""
    from mortar_bench.mortar import collect as collect_module

    calls = []

    def fake_collect(backend, task, policy, trajectories, sigma, **kwargs):
        calls.append((task, policy, sigma))
        ds = synthetic_dataset(trajectories=40, length=5)
        ds.meta.update(noise_search=[], dropped_sim_errors=0, sigma=0.3, policy_id=zoo.policy_id(backend, task, policy))
        return ds

    monkeypatch.setattr(collect_module, "collect", fake_collect)
    return calls


def test_grid_writes_each_cell_skips_absent_zoo_policies_and_resumes(tmp_path, monkeypatch, capsys, collect_calls):
    monkeypatch.setattr(zoo, "MANIFEST", tmp_path / "empty_manifest.json")  # a zoo without policies
    folder = tmp_path / "rq1"
    args = ("mujoco", ["point_reach"], ["scripted", "zoo:trpo"], 40, 1, folder, tmp_path / "ds", tmp_path / "pred")
    assert run_rq1(*args) == ["mujoco_point_reach"]
    assert collect_calls == [("point_reach", "scripted", "auto")]
    assert "skipping mujoco_point_reach_zoo-trpo" in capsys.readouterr().err
    fitted = json.loads((folder / "mujoco_point_reach_fit.json").read_text())
    expected = fit(synthetic_dataset(trajectories=40, length=5), "standard").meta["test_metrics"]
    assert set(fitted["specs"]) == {"standard"}
    assert fitted["specs"]["standard"]["accuracy"] == expected["accuracy"]  # the cell's own data, fitted
    assert fitted["specs"]["standard"]["roc_auc"] == expected["roc_auc"] > 0.8
    assert json.loads((folder / "mujoco_point_reach_collect.json").read_text())["trajectories"] == 40

    assert run_rq1(*args) == [] and len(collect_calls) == 1  # resumed: nothing redone
    assert run_rq1(*args, force=True) == ["mujoco_point_reach"] and len(collect_calls) == 2


def test_a_retrained_zoo_policy_makes_its_cell_stale(tmp_path, monkeypatch, collect_calls):
    monkeypatch.setattr(zoo, "MANIFEST", tmp_path / "manifest.json")
    row = {"backend": "mujoco", "task": "point_reach", "algo": "ppo", "sha256": "a" * 64, "file": "x.zip",
           "normalizer": "x_normalizer.npz", "normalizer_sha256": "c" * 64}
    zoo.MANIFEST.write_text(json.dumps([row]))
    args = ("mujoco", ["point_reach"], ["zoo:ppo"], 40, 1, tmp_path / "rq1", tmp_path / "ds", tmp_path / "pred")
    assert run_rq1(*args) == ["mujoco_point_reach_zoo-ppo"]
    assert run_rq1(*args) == []
    zoo.MANIFEST.write_text(json.dumps([{**row, "sha256": "b" * 64}]))  # re-trained
    assert run_rq1(*args) == ["mujoco_point_reach_zoo-ppo"] and len(collect_calls) == 2


def test_a_fit_made_before_the_baseline_diagnostics_is_redone(tmp_path, monkeypatch, collect_calls):
    monkeypatch.setattr(zoo, "MANIFEST", tmp_path / "empty_manifest.json")
    folder = tmp_path / "rq1"
    args = ("mujoco", ["point_reach"], ["scripted"], 40, 1, folder, tmp_path / "ds", tmp_path / "pred")
    assert run_rq1(*args) == ["mujoco_point_reach"]
    path = folder / "mujoco_point_reach_fit.json"
    fitted = json.loads(path.read_text())
    assert "rq1" in fitted["specs"]["standard"]  # null: the synthetic task has no running robustness
    del fitted["specs"]["standard"]["rq1"]
    path.write_text(json.dumps(fitted))  # what a fit of an older version wrote
    assert run_rq1(*args) == ["mujoco_point_reach"] and len(collect_calls) == 2
    assert "rq1" in json.loads(path.read_text())["specs"]["standard"]
    assert run_rq1(*args) == []


def test_a_cell_with_one_class_is_recorded_as_skipped_and_the_grid_goes_on(tmp_path, monkeypatch, capsys):
    from mortar_bench.mortar import collect as collect_module
    from mortar_bench.report.rq1 import render_rq1

    def one_class_for_point_reach(backend, task, policy, trajectories, sigma, **kwargs):
        ds = synthetic_dataset(trajectories=40, length=5)
        if task == "point_reach":
            ds.scores["standard"] = abs(ds.scores["standard"]) + 0.1  # every trajectory safe
        ds.meta.update(noise_search=[], dropped_sim_errors=0, sigma=0.3, policy_id="scripted")
        return ds

    monkeypatch.setattr(collect_module, "collect", one_class_for_point_reach)
    folder = tmp_path / "rq1"
    written = run_rq1("mujoco", ["point_reach", "cube_stack"], ["scripted"], 40, 1, folder, tmp_path / "ds",
                      tmp_path / "pred")
    assert written == ["mujoco_point_reach", "mujoco_cube_stack"]
    skipped = json.loads((folder / "mujoco_point_reach_fit.json").read_text())["specs"]["standard"]
    assert "raise the noise" in skipped["skipped"]
    assert "mujoco_point_reach standard: skipped" in capsys.readouterr().err
    assert "accuracy" in json.loads((folder / "mujoco_cube_stack_fit.json").read_text())["specs"]["standard"]
    assert "| point_reach | scripted | standard | 40 | 0.3 | 1.00 | skipped: every training trajectory" in render_rq1(folder)
