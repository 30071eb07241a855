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
