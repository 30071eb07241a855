"""The paper-scale projection: the grid's size, and costs that add up as stated."""
import pytest

from mortar_bench.harness.profiles import PROFILES
from mortar_bench.report.projection import METHODS, grid_cells, project, step_factors


def test_grid_size():
    # 8 task × spec pairs under 4 faults, 6 under push (point_reach has no free object),
    # × 2 algorithms × 3 backends × 3 seeds
    assert grid_cells() == (4 * 8 + 6) * 2 * 3 * 3 == 684


def test_costs_add_up():
    costs = {"repair_s": {m: 0.0 for m in METHODS}, "fit_s_per_pair": 0.0}
    out = project(costs, {"mujoco": 1e-3, "pybullet": 2e-3, "robosuite": 1e-2})
    paper, horizon = PROFILES["paper"], 300
    # evaluation only depends on the step when repair is free: cells/3 × episodes × 7 methods × 300 steps
    per_backend_cells = grid_cells() / 3
    assert out["backends"]["mujoco"]["eval_core_hours"] == pytest.approx(
        per_backend_cells * paper.episodes * len(METHODS) * horizon * 1e-3 / 3600)
    assert out["backends"]["pybullet"]["eval_core_hours"] == pytest.approx(2 * out["backends"]["mujoco"]["eval_core_hours"])
    assert out["backends"]["robosuite"]["eval_core_hours"] == pytest.approx(10 * out["backends"]["mujoco"]["eval_core_hours"])
    data = 10 * 3 * paper.trajectories * horizon * 1e-3 + 10 * 6 * paper.pilot * horizon * 1e-3
    assert out["backends"]["mujoco"]["data_core_hours"] == pytest.approx(data / 3600)
    assert out["core_hours"] == pytest.approx(sum(b["core_hours"] for b in out["backends"].values()))


def test_step_factors_are_each_backends_step_over_mujocos(tmp_path):
    """From a step_speed.json; the repair-relative rows (which also carry step_us) stay out."""
    import json

    rows = [{"extra_info": {"backend": b, "step_us": us}} for b, us in
            (("mujoco", 100.0), ("mujoco", 300.0), ("pybullet", 400.0), ("robosuite", 2000.0))]
    rows.append({"extra_info": {"backend": "mujoco", "step_us": 9e9, "repaired_us": 5.0}})
    path = tmp_path / "step_speed.json"
    path.write_text(json.dumps({"benchmarks": rows}))
    assert step_factors(path) == {"mujoco": 1.0, "pybullet": 2.0, "robosuite": 10.0}
