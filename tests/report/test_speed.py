"""The repairer timing table: ratios to MORTAR from the benchmark JSON, paper columns beside them."""
import json

import pytest

from mortar_bench.io import InputFileError
from mortar_bench.report.speed import main, repairer_speed_table


def bench_json(tmp_path, medians):
    rows = [{"name": f"test_repaired_step_of_every_repairer[{n}]", "stats": {"median": us * 1e-6},
             "extra_info": {"repairer": n, "model_evals": 5}} for n, us in medians.items()]
    rows.append({"name": "test_monitor_only_step", "stats": {"median": 1e-5}, "extra_info": {"median_us": 10}})
    path = tmp_path / "repair_speed.json"
    path.write_text(json.dumps({"benchmarks": rows, "datetime": "2026-12-15T00:00:00",
                                "commit_info": {"id": "abcdef123456"}, "machine_info": {"cpu": {"brand_raw": "CPU X"}}}))
    return path


def test_ratios_and_paper_columns(tmp_path):
    table = repairer_speed_table(bench_json(tmp_path, {"mortar": 50.0, "safeexp": 20.0, "co100": 5000.0}))
    lines = {line.split(" | ")[0].lstrip("| "): line for line in table.splitlines() if line.startswith("| ")}
    assert lines["MORTAR"] == "| MORTAR | 50.0 | 5 | 1.00 | 8.8 | 1.00 |"
    assert lines["SafeExp"] == "| SafeExp | 20.0 | 5 | 0.40 | – | – |"
    assert lines["CO(100)"] == "| CO(100) | 5000.0 | 5 | 100.00 | 18.2 | 2.07 |"
    assert "NM(3)" not in lines and "commit abcdef1234" in table and "CPU X" in table


def test_writes_markdown_and_refuses_other_files(tmp_path):
    out = tmp_path / "repairers.md"
    assert main([str(bench_json(tmp_path, {"mortar": 50.0})), str(out)]) == 0
    assert out.read_text().startswith("# Repair cost per step")
    other = tmp_path / "other.json"
    other.write_text("[]")
    with pytest.raises(InputFileError, match="make bench"):
        repairer_speed_table(other)
