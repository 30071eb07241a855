"""The report's coverage table: which seeds of each row carry each method, on hand-made cells."""
import json

from mortar_bench.cli import main
from mortar_bench.report.cells import pooled
from mortar_bench.report.coverage import coverage_section
from tests.report.test_harness_report import cell


def test_each_row_says_which_seeds_carry_each_method_and_the_last_row_counts_files():
    cells = [cell("pybullet", "ball_catch", "strict", 0, {"none": 10, "mortar": 12, "nm3": 11}),
             cell("pybullet", "ball_catch", "strict", 1, {"none": 10, "mortar": 12}),
             cell("pybullet", "ball_catch", "strict", 2, {"none": 10, "mortar": 12, "nm3": 9}),
             cell("mujoco", "peg_in_hole", "standard", 0, {"none": 10})]
    section = coverage_section(pooled(cells), ["none", "mortar", "nm3"])
    lines = section.splitlines()
    assert lines[0] == "| backend | task | policy | spec | fault | seeds | Ori | MORTAR | NM(3) |"
    assert lines[2] == "| mujoco | peg_in_hole | PPO | standard | none | 0 | ✓ | – | – |"
    assert lines[3] == "| pybullet | ball_catch | PPO | strict | none | 0, 1, 2 | ✓ | ✓ | 0, 2 |"
    assert lines[4] == "| cell files | | | | | 4 | 4 | 3 | 2 |"


def test_the_report_carries_the_coverage_section(tmp_path):
    folder = tmp_path / "cells"
    folder.mkdir()
    for seed, rates in enumerate(({"none": 10, "mortar": 12}, {"none": 10})):
        c = cell("mujoco", "peg_in_hole", "standard", seed, rates)
        (folder / f"{c['cell_id']}.json").write_text(json.dumps(c))
    assert main(["report", str(folder), "--out", str(tmp_path / "out")]) == 0
    report = (tmp_path / "out" / "REPORT.md").read_text()
    coverage = report.split("## Coverage: the methods each row's cells carry")[1].split("## Plots")[0]
    assert "| mujoco | peg_in_hole | PPO | standard | none | 0, 1 | ✓ | 0 |" in coverage


def test_a_method_on_some_of_a_rows_seeds_reads_those_seeds_alone():
    """The grid adds methods cell by cell: a row holding MORTAR on one seed of two is reported
    on that seed, and left out of the aggregates, which want every method on every seed."""
    from mortar_bench.report.harness import aggregates, where_and_why

    cells = [cell("mujoco", "peg_in_hole", "standard", 0, {"none": 10, "mortar": 12}),
             cell("mujoco", "peg_in_hole", "standard", 1, {"none": 10})]
    assert "| mujoco | peg_in_hole | PPO | standard | none | 0.50 | 0.60 |" in where_and_why(pooled(cells))
    assert aggregates(pooled(cells), ["none", "mortar"]) == "No row has every method.\n"
