"""The scaling summary: wall times from times.txt, speed-ups, the ceiling, and each run's step
times (the machine's speed during that run)."""
from mortar_bench.report import scaling


def _cell(step_us: float, status: str = "done") -> dict:
    return {"status": status, "seconds": 60.0, "machine": {"cpu": "test"},
            "methods": {"none": {"step_time": {"median_us": step_us}}}}


def test_speed_ups_ceiling_and_step_times(tmp_path, monkeypatch):
    steps = {"local1": [1000.0, 450.0], "local2": [460.0, 470.0, 0.0]}
    monkeypatch.setattr(scaling, "read_cells", lambda folder: [
        _cell(us, "failed" if us == 0 else "done") for us in steps[folder.parent.name]])
    (tmp_path / "times.txt").write_text("local 1 1300 100\nlocal 2 1700 1100\nceiling 0 30 64\n")
    out = tmp_path / "scaling.json"
    assert scaling.main([str(tmp_path), str(out)]) == 0
    data = scaling.read_json(out, "", "")
    assert data["speedup_2_vs_1"] == {"local": 1200 / 600}
    assert data["ceiling"]["speedup_ceiling"] == 2 * 30 / 34
    assert [r["env_step_median_us"] for r in data["runs"]] == [[450, 1000], [460, 470]]  # failed cells have none
    table = scaling.scaling_table(out)
    assert "| local | 2 | 2/3 | 10.0 min | 2.00× | 460, 470 |" in table
    assert "1.76× at most" in table
