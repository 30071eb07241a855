import json

from mortar_bench.cli import main
from mortar_bench.tasks import TASKS
from tests.conftest import INSTALLED_BACKENDS


def test_backends_report_writes_markdown_and_json(tmp_path, capsys):
    bench = tmp_path / "bench.json"
    bench.write_text(json.dumps({"benchmarks": [{"extra_info": {
        "backend": "mujoco", "task": "point_reach", "step_us": 250.0, "raw_physics_us": 100.0,
        "overhead_fraction": 0.6, "steps_per_second": 4000.0}},
        # make bench's repair-relative rows share the file and carry no raw physics
        {"extra_info": {"backend": "mujoco", "task": "point_reach", "step_us": 9.0, "repaired_us": 7.0}}]}))
    code = main(["backends-report", "--episodes", "1", "--jobs", "2", "--out", str(tmp_path), "--benchmarks", str(bench)])
    assert code == 0
    results = json.loads((tmp_path / "backends.json").read_text())
    assert len(results) == len(INSTALLED_BACKENDS) * len(TASKS) * 2
    md = (tmp_path / "backends.md").read_text()
    for task in TASKS:
        for backend in INSTALLED_BACKENDS:
            assert f"| {task} | {backend} | 1.00" in md  # scripted succeeds on episode 0
    assert "250 µs / 100 µs / 60% / 4000" in md
    assert not list(tmp_path.glob("*.tmp"))


def test_rq1_report_reads_scripted_and_zoo_rows(tmp_path):
    from mortar_bench.report.rq1 import render_rq1

    collect = {"trajectories": 10, "sigma": 0.5, "standard": {"success_rate": 0.6}}
    fit = {"specs": {"standard": {"accuracy": 0.8, "f1": 0.7, "roc_auc": 0.9, "mse": 0.01, "unsafe_predicted_safe": 0.2}}}
    for stem in ("mujoco_cube_stack", "pybullet_point_reach_zoo-ppo"):
        (tmp_path / f"{stem}_collect.json").write_text(json.dumps(collect))
        (tmp_path / f"{stem}_fit.json").write_text(json.dumps(fit))
    md = render_rq1(tmp_path)
    assert "| mujoco | cube_stack | scripted | standard | 10 | 0.5 | 0.60 | 0.800 |" in md
    assert "| pybullet | point_reach | zoo-ppo | standard |" in md
