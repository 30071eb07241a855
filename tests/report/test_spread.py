"""The report's spread over pipeline seeds: which (row, method) disagree across seeds beyond
what their episodes explain, on hand-made cells whose counts are known."""
import json

from mortar_bench.cli import main
from mortar_bench.report.cells import pooled
from mortar_bench.report.spread import seed_spread, spread_section
from tests.report.test_harness_report import cell


def test_a_method_whose_seeds_swing_is_flagged_and_one_that_holds_is_not():
    cells = [cell("pybullet", "ball_catch", "standard", 0, {"none": 10, "safeexp": 1}),
             cell("pybullet", "ball_catch", "standard", 1, {"none": 11, "safeexp": 19}),
             cell("pybullet", "ball_catch", "standard", 2, {"none": 9, "safeexp": 2, "mortar": 12})]
    tested = {t["method"]: t for t in seed_spread(pooled(cells), ["none", "safeexp", "mortar"])}
    assert set(tested) == {"none", "safeexp"}  # MORTAR on one seed alone has nothing to compare
    assert tested["none"]["p_value"] > 0.5 and tested["safeexp"]["p_value"] < 1e-3
    assert tested["safeexp"]["rates"] == [0.05, 0.95, 0.10] and tested["safeexp"]["seeds"] == [0, 1, 2]
    section = spread_section(pooled(cells), ["none", "safeexp", "mortar"])
    assert "| Ori | 1 | 0 | 0% |" in section and "| SafeExp | 1 | 1 | 100% |" in section
    assert "| pybullet | ball_catch | PPO | standard | none | SafeExp | 0.05 (s0), 0.95 (s1), 0.10 (s2) |" in section
    assert "| Ori | 0.50" not in section  # Ori is not among the flagged rows


def test_the_report_carries_the_spread_section(tmp_path):
    folder = tmp_path / "cells"
    folder.mkdir()
    for seed, k in enumerate((2, 18)):
        c = cell("mujoco", "peg_in_hole", "standard", seed, {"none": 10, "mortar": k})
        (folder / f"{c['cell_id']}.json").write_text(json.dumps(c))
    assert main(["report", str(folder), "--out", str(tmp_path / "out")]) == 0
    report = (tmp_path / "out" / "REPORT.md").read_text()
    spread = report.split("## Spread over pipeline seeds")[1].split("## Plots")[0]
    assert "| MORTAR | 1 | 1 | 100% |" in spread and "0.10 (s0), 0.90 (s1)" in spread


def test_a_single_seed_grid_says_there_is_nothing_to_test():
    cells = [cell("mujoco", "peg_in_hole", "standard", 0, {"none": 10})]
    assert spread_section(pooled(cells), ["none"]) == "No row has two or more pipeline seeds.\n"
