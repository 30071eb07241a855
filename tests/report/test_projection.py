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


def _cell(backend, fault, profile="standard"):
    return {"config": {"backend": backend, "fault": fault, "profile": profile}}


def test_the_committed_grid_is_priced_at_its_own_size_profile_and_cores():
    from mortar_bench.report.projection import Grid, committed_grid

    cells = [_cell(b, f) for b in ("mujoco", "pybullet") for f in ("none", "action-noise") for _ in range(48)]
    grid = committed_grid(cells)
    assert grid == Grid(cells_per_backend=96, faults=2, profile="standard", cores=2)
    costs = {"repair_s": {m: 0.0 for m in METHODS}, "fit_s_per_pair": 1e-6}
    out = project(costs, {"mujoco": 1e-3, "pybullet": 2e-3}, grid)
    standard, horizon = PROFILES["standard"], 300
    assert out["cells"] == 192 and out["cores"] == 2 and set(out["backends"]) == {"mujoco", "pybullet"}
    assert out["backends"]["mujoco"]["eval_core_hours"] == pytest.approx(
        96 * standard.episodes * len(METHODS) * horizon * 1e-3 / 3600)
    # one M and one safety layer per policy and seed, shared by the two faults' cells
    assert out["backends"]["mujoco"]["fit_core_hours"] == pytest.approx(
        96 / 2 * 2 * standard.trajectories * horizon * 1e-6 / 3600)
    with pytest.raises(ValueError, match=r"the cells mix profiles \(quick, standard\)"):
        committed_grid([*cells, _cell("mujoco", "none", "quick")])
