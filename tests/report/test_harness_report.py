"""`mortar-bench report` from cell files alone: the tables, pooling over seeds, the CSV and
the plots, on hand-made cell files whose numbers are known."""
import csv
import json
from pathlib import Path

import numpy as np
import pytest

from mortar_bench.cli import main


def method(successes, n=20, repair_us=50.0):
    rob = [0.1] * successes + [-0.1] * (n - successes)
    q = list(np.linspace(repair_us / 2, repair_us * 2, 101))
    times = {"mean_us": repair_us, "median_us": repair_us, "p99_us": 2 * repair_us, "quantiles_us": q}
    return {"episodes": n, "successes": successes, "success_rate": successes / n, "success_ci95": [0, 1],
            "robustness": rob, "repair_rate": 0.1, "policy_time": {**times, "median_us": 100.0},
            "repair_time": times, "step_time": {**times, "median_us": 400.0}}


def cell(backend, task, spec, seed, rates, fault="none"):
    methods = {m: method(k) for m, k in rates.items()}
    return {"format": "mortar-bench cell", "format_version": 1,
            "cell_id": f"{backend}_{task}_zoo-ppo_{spec}_{fault}_s{seed}_quick",
            "config": {"backend": backend, "task": task, "policy": "zoo:ppo", "spec": spec, "seed": seed,
                       "fault": fault, "methods": list(rates), "profile": "quick"},
            "fault": {"name": fault, "side": "plant", "params": {}}, "status": "done", "reason": None,
            "code_version": "0.1.0+abc", "machine": {"cpu": "CPU X", "cores": 2, "date": "2026-12-15"},
            "pipeline": {"sigma": 0.2, "dataset_success_rate": 0.6,
                         "predictor": {"test_metrics": {"accuracy": 0.9, "f1": 0.8, "roc_auc": 0.95,
                                                        "unsafe_predicted_safe": 0.1},
                                       "rq1": {"all": {k: {"accuracy": acc, "roc_auc": 0.5 + acc / 2} for k, acc in
                                                       (("majority", 0.6), ("sign_of_running", 0.8), ("state_only", 0.85),
                                                        ("model", 0.9))},
                                               "undecided": {}, "undecided_fraction": 0.4, "degenerate": False,
                                               "bim_step": {"unsafe_predicted_pairs": 10, "step_to_spread": 0.02,
                                                            "step_crosses_threshold": 0.1}}},
                         "safety_layer": {"test_r2_constraint_change": 0.5}},
            "methods": methods}


@pytest.fixture
def folder(tmp_path):
    cells = tmp_path / "cells"
    cells.mkdir()
    specs = [cell("mujoco", "peg_in_hole", "standard", 0, {"none": 14, "safeexp": 12, "mortar": 18, "sham": 15}),
             cell("mujoco", "peg_in_hole", "standard", 1, {"none": 16, "safeexp": 12, "mortar": 18, "mortar-carry": 4}),
             {**cell("pybullet", "peg_in_hole", "standard", 0, {"none": 10, "safeexp": 10, "mortar": 11, "sham": 9, "nm3": 10}),
              "code_digest": "abcdefabcdef0000",
              "remade": [{"because": "the safety layer comes out otherwise than stored", "code_digest": "0123",
                          "success_rate": {"none": 0.5, "safeexp": 0.4}}],
              "extensions": [{"methods": ["sham"], "code_digest": "feedfacecafe0000", "seconds": 1.0},
                             {"methods": [], "code_digest": "beadbeadbead0000", "seconds": 1.0}]},
             cell("mujoco", "peg_in_hole", "standard", 0, {"none": 5, "safeexp": 6, "mortar": 9}, fault="delay")]
    for c in specs:
        (cells / f"{c['cell_id']}.json").write_text(json.dumps(c))
    failed = {**cell("mujoco", "ball_catch", "standard", 0, {}), "status": "failed", "reason": "noise search: boom",
              "methods": {}}
    (cells / "failed.json").write_text(json.dumps(failed))
    return tmp_path


def test_report_pools_seeds_and_writes_every_section(folder, capsys):
    assert main(["report", str(folder / "cells"), "--out", str(folder / "out")]) == 0
    report = (folder / "out" / "REPORT.md").read_text()
    # MuJoCo, two seeds pooled: Ori 30/40, MORTAR 36/40
    row = next(line for line in report.splitlines() if line.startswith("| mujoco | peg_in_hole | PPO | standard | none "))
    cells = row.strip("| ").split(" | ")
    assert cells[6] == "0, 1" and cells[7] == "40" and cells[8].startswith("0.75 [") and cells[10] == "**0.90 [0.77, 0.96]**"
    # the paper's row beside ours: Ori / SafeExp / MORTAR = 0.82 / 0.74 / 0.86
    assert cells[-1] == "0.82 / 0.74 / 0.86"
    # the RQ1 row puts the baselines beside the model: majority / sign / M(s) / M(s,a)
    assert "| 0.60 / 0.80 / 0.85 / 0.90 | 0.80 / 0.90 / 0.93 / 0.95 | 0.40 | – |" in report
    # MuJoCo: +6 −0 over two seeds, p = 2 / 2^6; PyBullet: +1 −0, not significant, Ori below 0.95, small BIM step
    why = {line.split(" | ")[0].strip("| "): line for line in report.split("### Where MORTAR helps")[1].split("The reading")[0].splitlines()
           if line.startswith("| mujoco") or line.startswith("| pybullet")}
    assert "+6 −0 (0.031)" in why["mujoco"] and why["mujoco"].endswith("| gain |")
    assert why["pybullet"].endswith("| no significant change; BIM step < 5 % of M's spread |")
    assert ("MORTAR against Ori: a significant gain on 1 of 2 rows, a significant loss on 0, no significant change "
            "on 1 (0 of them with Ori at 0.95 or more).") in report.split("### Where MORTAR helps")[1]
    for heading in ("## RQ1", "## RQ2", "### Per-step time", "### Aggregates", "## Across simulators",
                    "## MORTAR variants and the sham control", "## Fault: delay", "## Failed cells", "## Plots"):
        assert heading in report
    # a method that only seed 0 carries is compared with the others on seed 0's episodes alone
    variants = report.split("## MORTAR variants and the sham control")[1].split("\n## ")[0]
    rows = [line.strip("| ").split(" | ") for line in variants.splitlines() if line.startswith("| mujoco")]
    # seeds 0 and 1 carry different variants: one row each, on its own seed's episodes
    assert len(rows) == 2 and rows[0][4:8] == ["none", "quick", "0", "20"] and rows[1][4:8] == ["none", "quick", "1", "20"]
    header = next(line for line in variants.splitlines() if line.startswith("| backend")).strip("| ").split(" | ")
    ori, mortar, carry, sham = (header.index(name) for name in ("Ori", "MORTAR", "MORTAR-carry", "sham"))
    assert rows[0][ori].startswith("0.70 [") and rows[0][mortar].startswith("**0.90 [") and rows[0][sham].startswith("0.75 [")
    assert rows[0][carry] == "–" and rows[1][sham] == "–" and rows[1][carry].startswith("0.20 [")
    # a fault's table shows the methods its own cells carry (NM(3) ran only without a fault)
    delay = report.split("## Fault: delay")[1].split("\n## ")[0]
    assert "| MORTAR |" in delay and "NM(3)" not in delay and "NM(3)" in report.split("## RQ3")[1]
    # under the fault, MORTAR read row by row too: +4 −0 on 20 episodes is not significant
    assert "### Where MORTAR helps, and why, under delay" in delay and "### Aggregates under delay" in delay
    assert "a significant gain on 0 of 1 rows, a significant loss on 0, no significant change on 1" in delay
    # a method added to a finished cell later is listed under the code that made it
    assert "`abcdefabcdef` (1 cell: pybullet peg_in_hole)" in report
    assert "`feedfacecafe` (1 cell: pybullet peg_in_hole (sham))" in report
    assert "`beadbeadbead` (1 cell: pybullet peg_in_hole (no method run))" in report
    assert "noise search: boom" in report and "CPU X, 2 cores" in report
    assert "their pipeline not replaying: 1 × the safety layer comes out otherwise than stored (each file's" in report
    with open(folder / "out" / "cells.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 4 * 3 + 4 + 1
    assert {r["method"] for r in rows} == {"none", "safeexp", "mortar", "sham", "mortar-carry", "nm3", ""}
    # the variants (the sham, MORTAR-carry) and PyBullet seed 0's NM(3) get their plots too
    for name in ("success.png", "repair_time.png", "variants.png", "rq3.png"):
        assert (folder / "out" / "plots" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"](plots/{name})" in report


def test_report_writes_beside_its_cell_folder_unless_told_otherwise(folder, capsys):
    assert main(["report", str(folder / "cells")]) == 0
    assert (folder / "REPORT.md").is_file() and (folder / "cells.csv").is_file()
    assert not (folder / "cells" / "REPORT.md").exists()


def test_run_and_sweep_keep_a_users_cells_out_of_the_committed_grid():
    from mortar_bench.cli import build_parser

    parser = build_parser()
    run = parser.parse_args(["run", "--task", "cube_stack"])
    sweep = parser.parse_args(["sweep"])
    report = parser.parse_args(["report"])
    assert run.out == sweep.out == "runs/cells"
    assert report.folder == "results/cells"
    gitignore = (Path(__file__).parents[2] / ".gitignore").read_text().split()
    assert "runs/" in gitignore


def test_each_command_s_help_gives_its_own_default_number_of_seeds():
    from mortar_bench.cli import build_parser

    parser = build_parser()
    assert parser.parse_args(["run", "--task", "cube_stack"]).seeds == 1
    assert parser.parse_args(["sweep"]).seeds == 3
    for command, seeds in (("run", 1), ("sweep", 3)):
        sub = next(a for a in parser._subparsers._group_actions[0].choices.values() if a.prog.endswith(f" {command}"))
        assert f"pipeline seeds per cell (default: {seeds})" in " ".join(sub.format_help().split())


def test_report_of_an_empty_folder_says_what_to_run(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "no cell files" in err and "mortar-bench run" in err


def test_mortar_cf_cells_get_the_rq1_of_their_counterfactual_predictor(tmp_path):
    def report(*cells):
        folder = tmp_path / f"cells{len(cells)}"
        folder.mkdir()
        for c in cells:
            (folder / f"{c['cell_id']}.json").write_text(json.dumps(c))
        assert main(["report", str(folder), "--out", str(tmp_path / f"out{len(cells)}")]) == 0
        return (tmp_path / f"out{len(cells)}" / "REPORT.md").read_text()

    plain = cell("mujoco", "point_reach", "strict", 0, {"none": 10, "mortar": 12})
    cf = cell("mujoco", "point_reach", "strict", 1, {"none": 10, "mortar": 12, "mortar-cf": 16})
    predictor = cf["pipeline"]["predictor"]
    cf["pipeline"]["branch_predictor"] = {
        **predictor, "rq1": {**predictor["rq1"], "undecided": {k: {"roc_auc": auc} for k, auc in (
            ("majority", 0.5), ("sign_of_running", 0.34), ("state_only", 0.96), ("model", 0.97))}}, "base_episodes": 150,
        "dataset_pairs": 537852, "branch_labels": {"disagreeing_points": 0.26, "flipped_branches": 0.13}}
    section = report(plain, cf).split("### RQ1 of mortar-cf's counterfactual predictors")[1].split("\n#")[0]
    rows = [line for line in section.splitlines() if line.startswith("| mujoco")]
    assert rows == ["| mujoco | point_reach | PPO | strict | 1 | 150 | 537,852 | 0.26 | 0.13 | 0.60 / 0.80 / 0.85 / 0.90 "
                    "| 0.80 / 0.90 / 0.93 / 0.95 | 0.40 | 0.50 / 0.34 / 0.96 / 0.97 | 0.020 (0.10) |"]
    assert "reaches 0.90 on 1 of 1." in section
    assert "### RQ1 of mortar-cf" not in report(plain)


def test_mortar_sign_cells_set_its_predictor_beside_the_papers_m(tmp_path):
    """The sign fit's row reads its own rq1 and the paper's M of the same cell; the summary
    counts the sign fit (undecided AUC 0.93 meets the goal where the paper's 0.74 does not)."""
    folder = tmp_path / "cells"
    folder.mkdir()
    signed = cell("mujoco", "cube_stack", "strict", 0, {"none": 10, "mortar": 12, "mortar-sign": 16})
    predictor = signed["pipeline"]["predictor"]
    undecided = lambda model: {k: {"roc_auc": auc} for k, auc in (  # noqa: E731
        ("majority", 0.5), ("sign_of_running", 0.30), ("state_only", 0.75), ("model", model))}
    predictor["rq1"]["undecided"] = undecided(0.74)
    better = {k: {"accuracy": acc, "roc_auc": auc} for k, acc, auc in (
        ("majority", 0.6, 0.5), ("sign_of_running", 0.8, 0.89), ("state_only", 0.9, 0.97), ("model", 0.93, 0.98))}
    signed["pipeline"]["sign_predictor"] = {**predictor, "recipe": {"target": "sign", "obs_scaling": "rank"},
                                            "rq1": {**predictor["rq1"], "all": better, "undecided": undecided(0.93),
                                                    "bim_step": {"unsafe_predicted_pairs": 5, "step_to_spread": 0.11,
                                                                 "step_crosses_threshold": 0.3}}}
    (folder / f"{signed['cell_id']}.json").write_text(json.dumps(signed))
    assert main(["report", str(folder), "--out", str(tmp_path / "out")]) == 0
    text = (tmp_path / "out" / "REPORT.md").read_text()
    section = text.split("### RQ1 of mortar-sign's predictors beside the paper's M")[1].split("\n#")[0]
    rows = [line for line in section.splitlines() if line.startswith("| mujoco")]
    assert rows == ["| mujoco | cube_stack | PPO | strict | none | 0 | 0.40 | 0.30 / 0.74 / 0.93 | 0.95 / 0.98 "
                    "| 0.90 / 0.93 | 0.020 / 0.110 |"]
    assert "reaches 0.90 on 1 of 1." in section and "MORTAR-sign" in text


def test_the_weak_cells_table_tests_each_variant_on_its_own_cell(tmp_path):
    """Per cell, not pooled: a gain of +6 −0 on 20 episodes is significant (p = 1/32), +2 −0 is
    not, and a cell whose Ori is at 0.95 or more is not listed."""
    folder = tmp_path / "cells"
    folder.mkdir()
    for c in (cell("mujoco", "point_reach", "strict", 0, {"none": 14, "mortar": 16, "mortar-cf": 20, "mortar-select": 20}),
              cell("mujoco", "point_reach", "strict", 1, {"none": 14, "mortar": 8, "mortar-cf": 16}),
              cell("mujoco", "point_reach", "strict", 2, {"none": 10, "mortar": 18, "mortar-cf": 10}),
              cell("mujoco", "point_reach", "standard", 0, {"none": 19, "mortar": 20, "mortar-cf": 20, "mortar+": 20})):
        (folder / f"{c['cell_id']}.json").write_text(json.dumps(c))
    assert main(["report", str(folder), "--out", str(tmp_path / "out")]) == 0
    section = (tmp_path / "out" / "REPORT.md").read_text().split("### The variants cell by cell")[1].split("\n#")[0]
    rows = [line for line in section.splitlines() if line.startswith("| mujoco")]
    # MORTAR+ ran on the listed cells' columns only where Ori is at 0.95: a column of dashes, no summary line
    assert rows == ["| mujoco | point_reach | PPO | strict | none | 0 | 0.70 | 0.80 | – | 1.00 (+) | 1.00 (+) |",
                    "| mujoco | point_reach | PPO | strict | none | 1 | 0.70 | 0.40 (−) | – | 0.80 | – |",
                    "| mujoco | point_reach | PPO | strict | none | 2 | 0.50 | 0.90 (+) | – | 0.50 | – |"]
    assert "MORTAR+: on" not in section
    # a variant is read beside Ori and the paper's MORTAR on the cells it ran on
    assert ("- MORTAR-CF: on 3 of these cells, a significant gain on 1, a significant loss on 0; mean success 0.767 "
            "against Ori's 0.633 and MORTAR's 0.700 on the same cells.") in section
    assert ("- MORTAR: on 3 of these cells, a significant gain on 1, a significant loss on 1; mean success 0.700 "
            "against Ori's 0.633 on the same cells.") in section
    # the bound counts a cell once whichever column gains on it (MORTAR-CF on s0, MORTAR on s2), never s1
    assert "can reach): a significant gain on 2 of 3 cells." in section
    assert ("- MORTAR-select: on 1 of these cells, a significant gain on 1, a significant loss on 0; mean success 1.000 "
            "against Ori's 0.700 and MORTAR's 0.800 on the same cells.") in section
    assert "carry every column" not in section and "carries every column" not in section  # none carries MORTAR+


def test_the_variants_plot_sets_each_variant_beside_ori_on_the_seeds_that_carry_it():
    """Seeds 0 and 1 carry mortar-cf, seed 0 alone mortar-cf+: one group of bars on seed 0 with
    all four, one on both seeds without mortar-cf+ (Ori 30/40 there, 14/20 on seed 0); a row
    without variants gets no panel."""
    import matplotlib.pyplot as plt

    from mortar_bench.report.cells import pooled
    from mortar_bench.report.harness import VARIANTS, rows_showing, success_figure

    cells = [cell("mujoco", "peg_in_hole", "standard", 0, {"none": 14, "mortar": 18, "mortar-cf": 16, "mortar-cf+": 20}),
             cell("mujoco", "peg_in_hole", "standard", 1, {"none": 16, "mortar": 18, "mortar-cf": 12}),
             cell("pybullet", "peg_in_hole", "standard", 0, {"none": 10, "mortar": 11})]
    methods = ["none", "mortar", "mortar-cf", "mortar-cf+"]
    fig = success_figure(rows_showing(pooled(cells), methods, VARIANTS), methods)
    try:
        assert [ax.get_title() for ax in fig.axes] == ["mujoco, fault: none"]
        bars = [c for c in fig.axes[0].containers if hasattr(c, "patches")]
        groups = [{c.get_label(): round(c[0].get_height(), 3) for c in bars
                   if abs(c[0].get_x() + c[0].get_width() / 2 - row) < 0.5} for row in (0, 1)]
        assert groups == [{"Ori": 0.7, "MORTAR": 0.9, "MORTAR-CF": 0.8, "MORTAR-CF+": 1.0},
                          {"Ori": 0.75, "MORTAR": 0.9, "MORTAR-CF": 0.7}]
        # each row's bars side by side, centred on it, whatever the other row carries
        centres = sorted(c[0].get_x() + c[0].get_width() / 2 for c in bars if c[0].get_x() > 0.5)
        assert np.allclose(centres, [1 - 0.2, 1.0, 1 + 0.2])
        assert [t.get_text() for t in fig.axes[0].get_xticklabels()] == ["peg_in_hole\nPPO standard\nseeds 0",
                                                                         "peg_in_hole\nPPO standard\nseeds 0, 1"]
        assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == ["Ori", "MORTAR", "MORTAR-CF",
                                                                                "MORTAR-CF+"]
    finally:
        plt.close(fig)


def test_a_panel_of_many_rows_wraps_onto_lines_of_the_same_scale():
    """Ten rows of one backend and fault: eight on the first line, two on a continued one whose
    bars are as wide as the first line's, so that the figure keeps to a page's width."""
    import matplotlib.pyplot as plt

    from mortar_bench.report.cells import pooled
    from mortar_bench.report.harness import GROUPS_PER_LINE, success_figure

    tasks = ("ball_balance", "ball_catch", "cube_stack", "peg_in_hole", "point_reach")
    cells = [cell("mujoco", task, spec, 0, {"none": 14, "mortar": 16}) for task in tasks for spec in ("standard", "strict")]
    fig = success_figure(pooled(cells), ["none", "mortar"])
    try:
        assert GROUPS_PER_LINE == 8
        assert [ax.get_title() for ax in fig.axes] == ["mujoco, fault: none", "mujoco, fault: none (continued)"]
        assert [len(ax.get_xticks()) for ax in fig.axes] == [8, 2]
        assert [t.get_text().split("\n")[0] for t in fig.axes[1].get_xticklabels()] == ["point_reach", "point_reach"]
        assert fig.axes[0].get_xlim() == fig.axes[1].get_xlim() == (-0.5, 7.5)
        assert fig.get_size_inches()[0] == 8.0
    finally:
        plt.close(fig)


def test_a_fault_gets_one_section_whatever_its_parameters(tmp_path):
    """action-noise takes each policy's own σ: its rows differ in the fault's parameters, and
    still share one section (one row each), not one section per σ."""
    folder = tmp_path / "cells"
    folder.mkdir()
    for task, sigma in (("point_reach", 6.4), ("cube_stack", 0.4)):
        c = cell("mujoco", task, "standard", 0, {"none": 10, "mortar": 18, "sham": 11}, fault="action-noise")
        c["fault"] = {"name": "action-noise", "side": "policy", "params": {"correlation": 0.25, "sigma": sigma}}
        if task == "point_reach":
            c["failed_extensions"] = [{"methods": ["mortar-cf"], "reason": "branch predictor: degenerate"}]
        (folder / f"{c['cell_id']}.json").write_text(json.dumps(c))
    assert main(["report", str(folder), "--out", str(tmp_path / "out")]) == 0
    report = (tmp_path / "out" / "REPORT.md").read_text()
    assert report.count("## Fault: ") == 1
    section = report.split("## Fault: action-noise\n")[1]
    assert "| action-noise correlation=0.25 sigma=6.4 |" in section and "| action-noise correlation=0.25 sigma=0.4 |" in section
    assert "a significant gain on 2 of 2 rows" in section
    # the sham control ran under the fault only: its table is in the fault's section, not the fault-free one
    assert "## MORTAR variants and the sham control\n" not in report
    shams = section.split("### MORTAR variants and the sham control under action-noise")[1]
    assert shams.count("| 0.55 [") == 2  # sham 11 of 20 on both rows
    # a method that could not be added is listed, and the cell's other methods stay in every table
    assert ("- `mujoco_point_reach_zoo-ppo_standard_action-noise_s0_quick`, adding mortar-cf: branch predictor: "
            "degenerate (its other methods stand)") in report.split("## Failed cells")[1]


def test_the_weak_cells_summary_comes_per_fault_then_over_all(tmp_path):
    """Repair's room differs between faults: each fault gets its own counts, then all together."""
    folder = tmp_path / "cells"
    folder.mkdir()
    for c in (cell("mujoco", "cube_stack", "strict", 0, {"none": 14, "mortar": 14, "mortar-select": 20,
                                                         "mortar-select-sign": 14}),
              cell("mujoco", "cube_stack", "strict", 0, {"none": 10, "mortar": 11, "mortar-select": 11,
                                                         "mortar-select-sign": 18}, fault="action-noise")):
        (folder / f"{c['cell_id']}.json").write_text(json.dumps(c))
    assert main(["report", str(folder), "--out", str(tmp_path / "out")]) == 0
    section = (tmp_path / "out" / "REPORT.md").read_text().split("### The variants cell by cell")[1].split("\n#")[0]
    none, rest = section.split("Under fault none:")[1].split("Under fault action-noise:")
    noisy, overall = rest.split("Over all faults:")
    assert "- MORTAR-select: on 1 of these cells, a significant gain on 1, a significant loss on 0" in none
    assert "- MORTAR-select: on 1 of these cells, a significant gain on 0, a significant loss on 0" in noisy
    assert "- MORTAR-select: on 2 of these cells, a significant gain on 1, a significant loss on 0" in overall
    assert "- MORTAR-select-sign: on 1 of these cells, a significant gain on 1, a significant loss on 0" in noisy
    assert "- MORTAR-select-sign: on 1 of these cells, a significant gain on 0, a significant loss on 0" in none
    assert "- Mean success over the cell that carries every column: Ori 0.700, MORTAR 0.700, MORTAR-select 1.000" in none
    # the bound: MORTAR-select gains on the fault-free cell, MORTAR-select-sign on the noisy one
    assert "a significant gain on 2 of 2 cells." in overall and "a significant gain on 1 of 1 cells." in noisy


def test_the_rq3_summary_counts_each_optimiser_cell_by_cell(tmp_path):
    """+6 −0 on 20 episodes is significant, so is −6; cells without an optimiser are left out."""
    folder = tmp_path / "cells"
    folder.mkdir()
    for c in (cell("mujoco", "point_reach", "strict", 0, {"none": 10, "mortar": 16, "nm3": 16, "co100": 4}),
              cell("mujoco", "cube_stack", "strict", 0, {"none": 10, "mortar": 10, "nm3": 11, "co100": 10}),
              cell("mujoco", "cube_stack", "strict", 1, {"none": 2, "mortar": 20})):
        (folder / f"{c['cell_id']}.json").write_text(json.dumps(c))
    assert main(["report", str(folder), "--out", str(tmp_path / "out")]) == 0
    section = (tmp_path / "out" / "REPORT.md").read_text().split("## RQ3")[1].split("\n#")[0]
    assert "Per cell (2 cells carry an optimiser;" in section
    assert ("- MORTAR: on 2 of these cells, a significant gain on 1, a significant loss on 0; mean success 0.650 "
            "against Ori's 0.500 on the same cells.") in section
    assert "- NM(3): on 2 of these cells, a significant gain on 1, a significant loss on 0; mean success 0.675" in section
    assert "- CO(100): on 2 of these cells, a significant gain on 0, a significant loss on 1; mean success 0.350" in section
    assert "Mean success over the 2 cells that carry every column: Ori 0.500, MORTAR 0.650, NM(3) 0.675, CO(100) 0.350." in section
    assert "best repairer per cell" not in section


def test_the_rq3_summary_of_each_fault_counts_that_fault_s_cells_alone(tmp_path):
    """A fault-free cell and one under action-noise, each with an optimiser: RQ3's section (the
    paper's setting) counts the first, the fault's own subsection the second, neither both."""
    folder = tmp_path / "cells"
    folder.mkdir()
    for c in (cell("mujoco", "point_reach", "strict", 0, {"none": 10, "mortar": 16, "nm100": 4}),
              cell("mujoco", "point_reach", "strict", 0, {"none": 10, "mortar": 12, "nm100": 17}, fault="action-noise")):
        (folder / f"{c['cell_id']}.json").write_text(json.dumps(c))
    assert main(["report", str(folder), "--out", str(tmp_path / "out")]) == 0
    report = (tmp_path / "out" / "REPORT.md").read_text()
    fault_free = report.split("## RQ3")[1].split("\n#")[0]
    assert "Per cell (1 cell carries an optimiser;" in fault_free
    assert "- NM(100): on 1 of these cells, a significant gain on 0, a significant loss on 1; mean success 0.200" in fault_free
    noisy = report.split("### RQ3's optimisers under action-noise\n")[1].split("\n#")[0]
    assert "Per cell (1 cell carries an optimiser;" in noisy
    assert "- NM(100): on 1 of these cells, a significant gain on 1, a significant loss on 0; mean success 0.850" in noisy
    assert "### RQ3's optimisers under" not in report.split("## Fault: action-noise")[0]


def test_an_optimiser_run_under_a_fault_alone_is_still_among_the_repairs_and_their_times(tmp_path, monkeypatch):
    """RQ3's section is fault-free, but what the repairs did and what they cost covers every
    repairer: NM(100) on an action-noise cell alone gets its column and its curve."""
    from mortar_bench.report import harness

    folder = tmp_path / "cells"
    folder.mkdir()
    for c in (cell("mujoco", "point_reach", "strict", 0, {"none": 10, "mortar": 16}),
              cell("mujoco", "point_reach", "strict", 0, {"none": 10, "mortar": 12, "nm100": 17}, fault="action-noise")):
        (folder / f"{c['cell_id']}.json").write_text(json.dumps(c))
    plotted = []
    real = harness._plot_repair_time

    def spy(cells, methods, path):
        plotted.append(list(methods))
        return real(cells, methods, path)

    monkeypatch.setattr(harness, "_plot_repair_time", spy)
    assert main(["report", str(folder), "--out", str(tmp_path / "out")]) == 0
    report = (tmp_path / "out" / "REPORT.md").read_text()
    assert "## RQ3: " not in report
    repairs = report.split("### What the repairs did\n")[1].split("\n#")[0]
    assert "NM(100) repaired steps (reach ψ_thres, gain, shift/σ)" in repairs
    assert plotted == [["mortar", "nm100"]]


def test_the_per_step_times_are_means_over_all_steps_with_the_median_beside():
    """An optimiser that repairs one step in ten: its median is the monitor call alone (20 µs),
    its mean (20 + 0.1 × 3000 = 320 µs) what a step costs on average, and the overhead follows the
    mean against policy + env step means (100 + 700)."""
    from mortar_bench.report.cells import pooled, timing_table

    c = cell("mujoco", "cube_stack", "strict", 0, {"none": 10, "co100": 12})
    for m in c["methods"].values():
        m["policy_time"] = {**m["policy_time"], "median_us": 90.0, "mean_us": 100.0}
        m["step_time"] = {**m["step_time"], "median_us": 600.0, "mean_us": 700.0}
    c["methods"]["co100"]["repair_time"] = {**c["methods"]["co100"]["repair_time"], "median_us": 20.0, "mean_us": 320.0}
    table = timing_table(pooled([c]), ["none", "co100"])
    assert "| mujoco | cube_stack | PPO | 100 | 700 | 320.0 / 20.0 (40.0%) |" in table
    assert "CO(100) repair µs, mean / median (overhead)" in table


def test_the_overhead_divides_by_the_policy_and_step_of_the_methods_own_episodes():
    """MORTAR was timed on one thread in a quiet run (policy 100 + step 700 µs, repair 80); Ori
    was timed again later, when a method was added, under twice the load (200 + 1400). The
    overhead is 80 / 800 = 10 %, not 80 / 1600 = 5 %; Ori's columns still show Ori's own times.
    Timed before the thread pools were recorded, MORTAR's own policy calls may carry a spinning
    thread, and Ori's base divides it as before (5 %)."""
    from mortar_bench.report.cells import pooled, timing_table

    c = cell("mujoco", "cube_stack", "strict", 0, {"none": 10, "mortar": 12})
    for m, (policy, step) in {"none": (200.0, 1400.0), "mortar": (100.0, 700.0)}.items():
        c["methods"][m]["policy_time"] = {**c["methods"][m]["policy_time"], "mean_us": policy}
        c["methods"][m]["step_time"] = {**c["methods"][m]["step_time"], "mean_us": step}
    c["methods"]["mortar"]["repair_time"] = {**c["methods"]["mortar"]["repair_time"], "median_us": 70.0,
                                             "mean_us": 80.0}
    for m in c["methods"].values():
        m["timed_threads"] = 1
    table = timing_table(pooled([c]), ["none", "mortar"])
    assert "| mujoco | cube_stack | PPO | 200 | 1400 | 80.0 / 70.0 (10.0%) |" in table
    assert "policy + env step of its own episodes" in table
    del c["methods"]["mortar"]["timed_threads"]
    before = timing_table(pooled([c]), ["none", "mortar"])
    assert "| 200 | 1400 | 80.0 / 70.0 (5.0%) |" in before and "recorded its thread pools, by Ori's" in before


def test_a_timing_with_a_stall_the_cell_could_not_leave_out_is_left_out_of_the_means():
    """Seed 1's MORTAR was timed before the harness left stalls out and holds one step of
    half an hour (mean 56,000 µs): the row gives seed 0's 30 µs and says what it left out. A
    cell that counts its stalls keeps its long steps: they were computed, not waited for."""
    from mortar_bench.report.cells import pooled, timing_table

    cells = [cell("mujoco", "ball_balance", "standard", s, {"none": 10, "mortar": 12}) for s in (0, 1, 2)]
    for c in cells:
        c["methods"]["mortar"]["repair_time"] = {**c["methods"]["mortar"]["repair_time"], "median_us": 20.0,
                                                 "mean_us": 30.0}
    stalled = cells[1]["methods"]["mortar"]["repair_time"]
    stalled.update(mean_us=56_000.0, quantiles_us=[*stalled["quantiles_us"][:-1], 1661e6])
    long_search = cells[2]["methods"]["mortar"]["repair_time"]
    long_search.update(mean_us=90.0, quantiles_us=[*long_search["quantiles_us"][:-1], 12e6], stalled_steps=3)
    hidden = cells[0]["methods"]["mortar"]["policy_time"]  # a statistic the row does not show
    hidden["quantiles_us"] = [*hidden["quantiles_us"][:-1], 1e9]
    table = timing_table(pooled(cells), ["none", "mortar"])
    assert "| 60.0 / 20.0 (" in table  # the mean of seeds 0 and 2: 30 and 90
    assert "Left out: 1 time statistics" in table
    del cells[2]["methods"]["mortar"]["repair_time"]["stalled_steps"]  # now seed 2 is suspect as well
    table = timing_table(pooled(cells), ["none", "mortar"])
    assert "| 30.0 / 20.0 (" in table and "Left out: 2 time statistics" in table
    cells[0]["methods"]["mortar"]["repair_time"]["quantiles_us"][-1] = 11e6
    assert "| – |" in timing_table(pooled(cells), ["none", "mortar"])  # no seed's figure is left


def test_the_repair_diagnostics_give_the_action_shift_in_units_of_the_datasets_noise():
    from mortar_bench.report.harness import repair_diagnostics

    old, new = (cell("mujoco", "peg_in_hole", "standard", s, {"none": 10, "mortar": 12}) for s in (0, 1))
    for c in (old, new):
        c["methods"]["mortar"].update(repairs_reaching_threshold=0.25, mean_predicted_gain=0.0123)
    new["methods"]["mortar"]["mean_action_shift"] = 0.3  # the helper's cells have σ 0.2
    rows = repair_diagnostics([old, new], ["mortar"]).splitlines()[2:]
    assert rows[0].endswith("| 10.0% (0.25, +0.0123) |")  # made before shifts were recorded
    assert rows[1].endswith("| 10.0% (0.25, +0.0123, 1.5σ) |")


def test_the_repair_diagnostics_say_so_where_no_step_was_repaired():
    from mortar_bench.report.harness import repair_diagnostics

    idle = cell("mujoco", "ball_catch", "standard", 0, {"none": 10, "mortar": 10})
    idle["methods"]["mortar"].update(repair_rate=0.0, repairs_reaching_threshold=float("nan"),
                                     mean_predicted_gain=float("nan"), mean_action_shift=float("nan"))
    row = repair_diagnostics([idle], ["mortar"]).splitlines()[2]
    assert row.endswith("| 0.0% (no step repaired) |") and "nan" not in row


def test_cells_csv_carries_each_methods_action_shift_and_leaves_it_blank_where_the_cell_predates_it():
    from mortar_bench.harness.results import csv_rows

    old, new = (cell("mujoco", "peg_in_hole", "standard", s, {"none": 10, "mortar": 12}) for s in (0, 1))
    new["methods"]["mortar"]["mean_action_shift"] = 0.3
    shifts = {(r["seed"], r["method"]): r["mean_action_shift"] for r in csv_rows([old, new])}
    assert shifts == {(0, "none"): "", (0, "mortar"): "", (1, "none"): "", (1, "mortar"): 0.3}


def test_the_per_step_table_says_how_many_of_its_cells_were_timed_without_one_thread():
    """Seed 0 timed on one thread, seed 1 on two, seed 2 before the record: the footnote counts
    the last two; with every cell on one thread it says nothing."""
    from mortar_bench.report.cells import pooled, timing_table

    cells = [cell("mujoco", "ball_balance", "standard", s, {"none": 10, "mortar": 12}) for s in (0, 1, 2)]
    for c, threads in zip(cells, (1, 2, None)):
        for m in c["methods"].values():
            if threads is not None:
                m["timed_threads"] = threads
    table = timing_table(pooled(cells), ["none", "mortar"])
    assert "Of the 3 cells behind this table, 1 were timed before the harness recorded its processes' thread pools and 1 with more than one thread" in table
    for c in cells:
        for m in c["methods"].values():
            m["timed_threads"] = 1
    assert "thread" not in timing_table(pooled(cells), ["none", "mortar"])


def test_the_per_step_table_says_which_machines_timed_each_row():
    """Seeds 0 and 1 made on an Intel machine, seed 2 on an AMD one, and CO(100) added to seed 1
    on the AMD machine later: the row counts each machine once per cell it timed, and the
    footnote warns that microseconds do not compare across machines; one machine says nothing."""
    from mortar_bench.report.cells import pooled, short_cpu, timing_table

    assert short_cpu("Intel(R) Xeon(R) Processor") == "Intel Xeon" and short_cpu("AMD EPYC") == "AMD EPYC"
    cells = [cell("mujoco", "ball_balance", "standard", s, {"none": 10, "mortar": 12, "co100": 11}) for s in (0, 1, 2)]
    intel, amd = {"cpu": "Intel(R) Xeon(R) Processor", "cores": 2}, {"cpu": "AMD EPYC", "cores": 2}
    for c, machine in zip(cells, (intel, intel, amd)):
        c["machine"] = machine
    cells[1]["extensions"] = [{"methods": ["co100"], "machine": amd, "code_digest": "ab", "seconds": 1.0}]
    table = timing_table(pooled(cells), ["none", "mortar", "co100"])
    assert table.splitlines()[0].endswith("| timed on (cells) |")
    assert table.splitlines()[2].endswith("| AMD EPYC ×2, Intel Xeon ×2 |")
    assert "timed on 2 machine types (AMD EPYC, Intel Xeon)" in table
    assert table.splitlines()[2].count("|") == table.splitlines()[0].count("|")
    one = timing_table(pooled(cells), ["none", "mortar"])  # CO(100)'s machine is not this table's
    assert "AMD EPYC ×1, Intel Xeon ×2 |" in one
    for c in cells:
        c["machine"], c["extensions"] = amd, []
    assert "machine types" not in timing_table(pooled(cells), ["none", "mortar", "co100"])


def test_where_mortar_helps_sets_it_beside_ori_on_the_seeds_that_carry_it():
    """MORTAR on seed 0 alone, where Ori succeeds on 19 of 20 (10 of 20 on seed 1, which lacks
    MORTAR): the row reads Ori 0.95 beside MORTAR's 0.95 and "Ori at ceiling", and the targets
    count no row with Ori < 0.95; pooled over both seeds Ori would read 0.72 and count one."""
    from mortar_bench.report.cells import pooled
    from mortar_bench.report.harness import targets, where_and_why

    groups = pooled([cell("mujoco", "peg_in_hole", "standard", 0, {"none": 19, "mortar": 19}),
                     cell("mujoco", "peg_in_hole", "standard", 1, {"none": 10, "safeexp": 10})])
    row = next(line for line in where_and_why(groups).splitlines() if line.startswith("| mujoco"))
    assert row.split(" | ")[5:7] == ["0.95", "0.95"]
    assert row.endswith("| Ori at ceiling |")
    assert "Rows where Ori < 0.95: 0;" in targets(groups)
