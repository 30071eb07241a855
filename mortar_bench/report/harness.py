"""``mortar-bench report``: ``REPORT.md``, ``cells.csv`` and PNG plots from cell files alone."""
from __future__ import annotations

from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from mortar_bench.harness.results import read_cells, write_csv
from mortar_bench.harness.stats import LEVEL, aggregate, mcnemar, outcome, probability_of_improvement
from mortar_bench.io import write_atomic
from mortar_bench.report.cells import (LABELS, POLICY_LABELS, baseline_rate, carried_rows, comparison_table,
                                       fault_label, fault_name, method_summary, method_times, pooled, timing_table)
from mortar_bench.report.coverage import coverage_section
from mortar_bench.report.rq1 import DIAGNOSTIC_HEADER, DIAGNOSTIC_NOTE, DiagnosticSummary, diagnostic_columns
from mortar_bench.report.spread import spread_section

RQ2_METHODS = ("none", "safeexp", "mortar")
#: one colour per method in every plot
COLOURS = {"none": "C0", "safeexp": "C1", "mortar": "C2", "mortar+": "C3", "nm3": "C4", "nm100": "C5", "co3": "C6",
           "co100": "C7", "mortar-cf": "C8", "mortar-sign": "C9", "mortar-carry": "#aec7e8", "mortar-cf+": "#dbdb8d",
           "mortar-select": "#98df8a", "mortar-select-sign": "#9edae5", "mortar-select-nm": "#f7b6d2",
           "mortar-select-union": "#ff9896", "sham": "#c49c94"}
REPAIR_NOTE = ("Share of steps repaired; in brackets, of the repaired steps, the share whose repaired action the "
               "method's own model predicts safe (M ≥ ψ_thres for MORTAR and the optimisers; for SafeExp the "
               "linearised constraint, whose projection lands on the boundary itself and, by the 1e-8 in its "
               "denominator, just short of it, so 0 there says nothing), and the mean predicted gain of a repair. "
               "A gain far below the spread of M (the RQ1 table's BIM column) is a repair the model barely "
               "believes in.")
RQ3_METHODS = ("none", "mortar", "nm3", "nm100", "co3", "co100")
SAFEEXP_NOTE = ("SafeExp enforces each spec's predicate as a per-step state constraint. For a ◇ spec "
                "(point_reach, cube_stack, ball_catch) that reads the liveness property as a demand on every "
                "step, stricter than the spec: it is what a one-step safety layer can express.")


def _methods_present(cells: list[dict], wanted: tuple[str, ...]) -> list[str]:
    have = {m for c in cells for m in c["methods"]}
    return [m for m in wanted if m in have]


def rq1_table(cells: list[dict]) -> str:
    """Per cell: the predictor beside the trivial baselines on the same test pairs, on all
    of them and on the undecided ones, and how far one BIM step moves it."""
    header = ["backend", "task", "policy", "spec", "seed", "profile", "σ", "noisy success", *DIAGNOSTIC_HEADER,
              "F1 M(s,a)", "unsafe→safe", "SafeExp R² Δc"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    summary = DiagnosticSummary()
    for cell in sorted(cells, key=lambda c: c["cell_id"]):
        if cell["status"] != "done" or cell["fault"]["name"] != "none" or "predictor" not in cell["pipeline"]:
            continue
        c, p = cell["config"], cell["pipeline"]
        predictor = p["predictor"]
        m, diag = predictor["test_metrics"], predictor.get("rq1")
        r2 = p.get("safety_layer", {}).get("test_r2_constraint_change")
        flag = " (degenerate)" if diag and diag["degenerate"] else ""
        summary.add(diag)
        row = [c["backend"], c["task"], POLICY_LABELS.get(c["policy"], c["policy"]), c["spec"] + flag, str(c["seed"]),
               c["profile"], f"{p['sigma']:.3g}", f"{p['dataset_success_rate']:.2f}", *diagnostic_columns(diag, m),
               f"{m['f1']:.3f}", f"{m['unsafe_predicted_safe']:.3f}", "–" if r2 is None else f"{r2:.3f}"]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n\n" + DIAGNOSTIC_NOTE + "\n" + summary.text("cells") + "\n"


def branch_rq1_table(cells: list[dict]) -> str:
    """mortar-cf's predictors, fitted on counterfactual branches of the policy's own episodes:
    the same diagnostics as :func:`rq1_table`, and how often a branch's action changed the
    outcome at all (the ceiling on what any model of (s, a) can learn from a)."""
    header = ["backend", "task", "policy", "spec", "seed", "base episodes", "pairs",
              "branch points with mixed labels", "branches flipping the base's label", *DIAGNOSTIC_HEADER]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    summary = DiagnosticSummary()
    for cell in sorted(cells, key=lambda c: c["cell_id"]):
        branch = cell["pipeline"].get("branch_predictor") if cell["status"] == "done" else None
        if branch is None or cell["fault"]["name"] != "none":
            continue
        c, labels, diag = cell["config"], branch["branch_labels"], branch.get("rq1")
        summary.add(diag)
        flag = " (degenerate)" if diag and diag["degenerate"] else ""
        row = [c["backend"], c["task"], POLICY_LABELS.get(c["policy"], c["policy"]), c["spec"] + flag, str(c["seed"]),
               str(branch["base_episodes"]), f"{branch['dataset_pairs']:,}", f"{labels['disagreeing_points']:.2f}",
               f"{labels['flipped_branches']:.2f}", *diagnostic_columns(diag, branch["test_metrics"])]
        lines.append("| " + " | ".join(row) + " |")
    note = ("Each base episode of the policy alone is branched at 4 undecided steps into 4 branches of σ = 1 action "
            "noise for 0.25 s, then the policy (`pipeline.branch_predictor`); the test split holds whole base "
            "episodes with their branches, so its pairs are the policy's own states, not the noisy dataset's.")
    return "\n".join(lines) + "\n\n" + note + " " + DIAGNOSTIC_NOTE + "\n" + summary.text("cells") + "\n"


def sign_rq1_table(cells: list[dict]) -> str:
    """mortar-sign's predictors beside the paper's M of the same cell: the same dataset and
    test pairs, fitted to the sign of ψ on rank-scaled observations instead of to ψ."""
    header = ["backend", "task", "policy", "spec", "fault", "seed", "undecided pairs",
              "undecided AUC sign rule / M / sign fit", "AUC M / sign fit", "accuracy M / sign fit",
              "BIM step / spread M / sign fit"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    summary = DiagnosticSummary()
    for cell in sorted(cells, key=lambda c: c["cell_id"]):
        sign = cell["pipeline"].get("sign_predictor") if cell["status"] == "done" else None
        paper = cell["pipeline"].get("predictor") if sign else None
        if not (sign and paper and sign.get("rq1") and paper.get("rq1")):
            continue
        c, a, b = cell["config"], paper["rq1"], sign["rq1"]
        summary.add(b)
        flag = " (degenerate)" if b["degenerate"] else ""

        def pair(part: str, key: str) -> str:
            return f"{a[part]['model'][key]:.2f} / {b[part]['model'][key]:.2f}" if a[part] and b[part] else "–"

        undecided = (f"{a['undecided']['sign_of_running']['roc_auc']:.2f} / {pair('undecided', 'roc_auc')}"
                     if a["undecided"] and b["undecided"] else "–")
        row = [c["backend"], c["task"], POLICY_LABELS.get(c["policy"], c["policy"]), c["spec"] + flag, fault_label(cell),
               str(c["seed"]), f"{b['undecided_fraction']:.2f}", undecided, pair("all", "roc_auc"),
               pair("all", "accuracy"),
               " / ".join(f"{d['bim_step']['step_to_spread']:.3f}" if d["bim_step"]["unsafe_predicted_pairs"] else "–"
                          for d in (a, b))]
        lines.append("| " + " | ".join(row) + " |")
    note = ("The sign fit is M of the same size on the same pairs and split, fitted to sign(ψ) (+1 safe, −1 unsafe) "
            "with each observation feature mapped through its training quantiles to a normal score "
            "(`pipeline.sign_predictor`, `mortar-bench fit --target sign --obs-scaling rank`); its accuracy and "
            "AUC are those of its own sign, the same classes. The summary counts the sign fit.")
    return "\n".join(lines) + "\n\n" + note + "\n" + summary.text("cells") + "\n"


def repair_diagnostics(cells: list[dict], methods: list[str]) -> str:
    """Of the repaired steps: how often the repaired action is predicted safe, and the mean
    predicted gain; the number that says whether a repair did what the model promised. And,
    in cells that record it, the mean shift of the action (its largest change to one
    dimension) in units of the σ of the noise M's data was collected with: a repair that moves
    the action several σ asks M about actions it has seldom seen."""
    header = ["backend", "task", "policy", "spec", "fault",
              *(f"{LABELS.get(m, m)} repaired steps (reach ψ_thres, gain, shift/σ)" for m in methods)]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for cell in sorted(cells, key=lambda c: c["cell_id"]):
        if cell["status"] != "done":
            continue
        c = cell["config"]
        row = [c["backend"], c["task"], POLICY_LABELS.get(c["policy"], c["policy"]), c["spec"], fault_label(cell)]
        for m in methods:
            data = cell["methods"].get(m)
            if data is None or "repairs_reaching_threshold" not in data:
                row.append("–")
            elif not np.isfinite(data["repairs_reaching_threshold"]):  # its shares have no steps to count
                row.append(f"{data['repair_rate']:.1%} (no step repaired)")
            else:
                sigma = cell["pipeline"].get("sigma")
                shift = (f", {data['mean_action_shift'] / sigma:.1f}σ"
                         if sigma and np.isfinite(data.get("mean_action_shift", np.nan)) else "")
                row.append(f"{data['repair_rate']:.1%} ({data['repairs_reaching_threshold']:.2f}, "
                           f"{data['mean_predicted_gain']:+.4f}{shift})")
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def cross_backend_table(groups: dict[tuple, dict], methods: list[str]) -> str:
    """Same task, policy kind, spec and method; one column per simulator."""
    backends = sorted({k[0] for k in groups})
    rows: dict[tuple, dict[str, str]] = defaultdict(dict)
    for (backend, task, policy, spec, fault, profile), group in groups.items():
        for m in methods:
            if m in group["methods"]:
                s = method_summary(group["methods"][m])
                rows[(task, policy, spec, profile, m)][backend] = f"{s['rate']:.2f} [{s['low']:.2f}, {s['high']:.2f}]"
    header = ["task", "policy", "spec", "profile", "method", *backends]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for (task, policy, spec, profile, m) in sorted(rows, key=lambda k: (k[0], k[1], k[2], k[3], methods.index(k[4]))):
        values = rows[(task, policy, spec, profile, m)]
        lines.append("| " + " | ".join([task, POLICY_LABELS.get(policy, policy), spec, profile, LABELS.get(m, m),
                                         *(values.get(b, "–") for b in backends)]) + " |")
    return "\n".join(lines) + "\n"


def aggregates(groups: dict[tuple, dict], methods: list[str]) -> str:
    """rliable over the rows that have every method on every seed, and the same number of seeds:
    IQM of the per-seed success rates, and P(method > Ori)."""
    rows = [g for g in groups.values() if all(m in c["methods"] for c in g["cells"] for m in methods)]
    if not rows:
        return "No row has every method.\n"
    seeds = min(len(g["seeds"]) for g in rows)
    rows = [g for g in rows if len(g["seeds"]) == seeds]
    scores = {m: np.array([[np.mean(np.asarray(cell["methods"][m]["robustness"]) > 0) for cell in g["cells"][:seeds]]
                           for g in rows]).T for m in methods}  # (seeds × rows)
    iqm = aggregate(scores)
    lines = [f"Over {len(rows)} rows × {seeds} pipeline seed(s) (rliable, stratified bootstrap, 2000 draws, seed 0):", "",
             "| method | IQM success [95 % CI] | P(method > Ori) [95 % CI] |", "|---|---|---|"]
    for m in methods:
        est = iqm[m]
        poi = "–" if m == "none" else "{probability:.2f} [{low:.2f}, {high:.2f}]".format(
            **probability_of_improvement(scores[m], scores["none"]))
        lines.append(f"| {LABELS.get(m, m)} | {est['iqm']:.3f} [{est['low']:.3f}, {est['high']:.3f}] | {poi} |")
    return "\n".join(lines) + "\n"


def where_and_why(groups: dict[tuple, dict]) -> str:
    """Per row, MORTAR against Ori beside the numbers that explain the outcome: how many
    unsafe pairs the model calls safe (repair never triggers), how often it repairs, how far
    one BIM step moves M against its spread, and how often a repair reaches ψ_thres."""
    header = ["backend", "task", "policy", "spec", "fault", "Ori", "MORTAR", "gained / lost (p)", "unsafe→safe",
              "repaired steps", "BIM step / spread", "repairs reaching ψ_thres", "reading"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    readings: list[str] = []
    for key in sorted(groups):
        group = groups[key]
        if "mortar" not in group["methods"]:
            continue
        ori, mortar = baseline_rate(group["methods"]["mortar"]), method_summary(group["methods"]["mortar"])
        carrying = [c for c in group["cells"] if "mortar" in c["methods"]]  # a row may hold MORTAR on some seeds only
        diag = [c["pipeline"].get("predictor", {}) for c in carrying]
        missed = float(np.nanmean([d["test_metrics"]["unsafe_predicted_safe"] for d in diag if d]))
        steps = [d["rq1"]["bim_step"]["step_to_spread"] for d in diag if d.get("rq1") and d["rq1"]["bim_step"]["unsafe_predicted_pairs"]]
        step = float(np.mean(steps)) if steps else float("nan")
        reach = [c["methods"]["mortar"].get("repairs_reaching_threshold", float("nan")) for c in carrying]
        reach_mean = float(np.nanmean(reach)) if np.any(np.isfinite(reach)) else float("nan")
        change = outcome(mortar)
        if change:
            reading = "gain" if change > 0 else "loss"
        elif ori >= 0.95:
            reading = "Ori at ceiling"
        elif step < 0.05:
            reading = "no significant change; BIM step < 5 % of M's spread"
        elif missed > 0.3:
            reading = "no significant change; monitor misses > 30 % of unsafe pairs"
        else:
            reading = "no significant change"
        lines.append("| " + " | ".join([key[0], key[1], POLICY_LABELS.get(key[2], key[2]), key[3], key[4],
                                         f"{ori:.2f}", f"{mortar['rate']:.2f}",
                                         f"+{mortar['gained']} −{mortar['lost']} ({mortar['p_value']:.2g})",
                                         f"{missed:.2f}", f"{mortar['repair_rate']:.1%}", f"{step:.3f}",
                                         f"{reach_mean:.2f}", reading]) + " |")
        readings.append(reading)
    unchanged = [r for r in readings if r not in ("gain", "loss")]
    lines += ["", f"MORTAR against Ori: a significant gain on {readings.count('gain')} of {len(readings)} rows, a "
                  f"significant loss on {readings.count('loss')}, no significant change on {len(unchanged)} "
                  f"({unchanged.count('Ori at ceiling')} of them with Ori at 0.95 or more)."]
    return "\n".join(lines) + "\n"


#: MORTAR's variants and the sham control, compared with Ori and MORTAR on the rows that carry them
VARIANTS = ("mortar+", "mortar-carry", "mortar-cf", "mortar-cf+", "mortar-select", "mortar-sign", "mortar-select-sign",
            "mortar-select-nm", "mortar-select-union", "sham")
#: the variants the weak-cell table sets beside MORTAR, cell by cell: all but the carried patch
#: on the noisy-data M (measured on two cells only) and the control
WEAK_VARIANTS = tuple(m for m in VARIANTS if m not in ("mortar-carry", "sham"))
WEAK_BELOW = 0.95  # Ori's success under which a cell counts as one where repair has room


def weak_cells_table(cells: list[dict]) -> str:
    """Every cell with Ori below WEAK_BELOW that carries a variant, one row per pipeline seed:
    the variants' targets are per cell (a gain significant on the cell's own paired
    episodes), which pooling seeds would hide. The summary comes per fault when there are
    several, since repair's room differs between them, then over all."""
    methods = ["none", "mortar", *_methods_present(cells, WEAK_VARIANTS)]
    weak = sorted((c for c in cells if c["status"] == "done" and c["methods"]["none"]["success_rate"] < WEAK_BELOW
                   and any(m in c["methods"] for m in WEAK_VARIANTS)), key=lambda c: c["cell_id"])
    header = ["backend", "task", "policy", "spec", "fault", "seed", *(LABELS.get(m, m) for m in methods)]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    outcomes = [_outcomes(c, methods[1:]) for c in weak]  # per cell: method -> +1, −1 or 0 (not significant)
    for c, outcome in zip(weak, outcomes):
        row = [c["config"]["backend"], c["config"]["task"], POLICY_LABELS.get(c["config"]["policy"], c["config"]["policy"]),
               c["config"]["spec"], fault_label(c), str(c["config"]["seed"])]
        for m in methods:
            mark = {1: " (+)", -1: " (−)"}.get(outcome.get(m, 0), "")
            row.append(f"{c['methods'][m]['success_rate']:.2f}{mark}" if m in c["methods"] else "–")
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    faults = sorted({c["fault"]["name"] for c in weak}, key=lambda f: (f != "none", f))
    parts = [(f"Under fault {f}:", [i for i, c in enumerate(weak) if c["fault"]["name"] == f]) for f in faults]
    if len(parts) > 1:
        parts.append(("Over all faults:", list(range(len(weak)))))
    for title, chosen in parts:
        if len(parts) > 1:
            lines += [title, ""]
        lines += _weak_summary([weak[i] for i in chosen], [outcomes[i] for i in chosen], methods)
        lines.append("")
    return "\n".join(lines) + "\n" + (f"(+/−: significant against Ori on the cell's own episodes, exact McNemar, "
                                      f"95 %.) A cell is listed when Ori's success on it is below {WEAK_BELOW}.\n")


def _outcomes(cell: dict, methods: list[str]) -> dict[str, int]:
    ori = np.array(cell["methods"]["none"]["robustness"]) > 0
    return {m: outcome(mcnemar(ori, np.array(cell["methods"][m]["robustness"]) > 0))
            for m in methods if m in cell["methods"]}


def rq3_summary(cells: list[dict]) -> str:
    """The optimisers cell by cell against Ori, as the variants are: RQ3's rows are single
    seeds, and a pooled row would hide which cells an optimiser gains or loses on."""
    optimisers = RQ3_METHODS[2:]
    chosen = sorted((c for c in cells if c["status"] == "done" and any(m in c["methods"] for m in optimisers)),
                    key=lambda c: c["cell_id"])
    methods = ["none", *_methods_present(chosen, RQ3_METHODS[1:])]
    outcomes = [_outcomes(c, methods[1:]) for c in chosen]
    carry = "1 cell carries" if len(chosen) == 1 else f"{len(chosen)} cells carry"
    lines = [f"Per cell ({carry} an optimiser; exact McNemar against Ori on the cell's own "
             "episodes, 95 %):", "", *_weak_summary(chosen, outcomes, methods, bound=False)]
    return "\n".join(lines) + "\n"


def _weak_summary(weak: list[dict], outcomes: list[dict[str, int]], methods: list[str], bound: bool = True) -> list[str]:
    lines = []
    for m in methods[1:]:
        have = [(c, o[m]) for c, o in zip(weak, outcomes) if m in o]
        if not have:
            continue
        def mean(method: str, have: list[tuple[dict, int]] = have) -> float:
            return float(np.mean([c["methods"][method]["success_rate"] for c, _ in have]))

        # a variant that runs on some cells only is read beside the paper's MORTAR on the same ones
        beside = (f" and {LABELS['mortar']}'s {mean('mortar'):.3f}"
                  if m != "mortar" and all("mortar" in c["methods"] for c, _ in have) else "")
        lines.append(f"- {LABELS.get(m, m)}: on {len(have)} of these cells, a significant gain on "
                     f"{sum(o == 1 for _, o in have)}, a significant loss on {sum(o == -1 for _, o in have)}; mean "
                     f"success {mean(m):.3f} against Ori's {mean('none'):.3f}{beside} on the same cells.")
    both = [c for c in weak if all(m in c["methods"] for m in methods)]
    if both:
        means = ", ".join(f"{LABELS.get(m, m)} {np.mean([c['methods'][m]['success_rate'] for c in both]):.3f}"
                          for m in methods)
        carry = "the cell that carries" if len(both) == 1 else f"the {len(both)} cells that carry"
        lines.append(f"- Mean success over {carry} every column: {means}.")
    if weak and bound:
        lines.append(f"- The best repairer per cell, picked after seeing the cell's evaluation (not a method: a bound on "
                     f"what any choice among these columns can reach): a significant gain on "
                     f"{sum(1 in o.values() for o in outcomes)} of {len(weak)} cells.")
    return lines


def targets(groups: dict[tuple, dict]) -> str:
    """The harness's targets, checked on the rows at hand, without the fault scenarios' tuning."""
    standard = [(k, g) for k, g in groups.items() if k[3] == "standard" and "mortar" in g["methods"]]
    not_worse = [k for k, g in standard if method_summary(g["methods"]["mortar"])["high"] >= baseline_rate(g["methods"]["mortar"])]
    beats_safeexp = [k for k, g in standard if "safeexp" in g["methods"] and
                     method_summary(g["methods"]["mortar"])["rate"] > method_summary(g["methods"]["safeexp"])["rate"]]
    hard = [(k, g) for k, g in groups.items() if "mortar" in g["methods"] and baseline_rate(g["methods"]["mortar"]) < 0.95]
    significant = [k for k, g in hard if outcome(method_summary(g["methods"]["mortar"])) > 0]
    lines = [f"- MORTAR's interval reaches Ori's rate on {len(not_worse)} of {len(standard)} standard-spec rows.",
             f"- MORTAR above SafeExp on {len(beats_safeexp)} of {sum('safeexp' in g['methods'] for _, g in standard)} "
             "standard-spec rows.",
             f"- Rows where Ori < 0.95: {len(hard)}; MORTAR's gain significant at 95 % (exact McNemar) on "
             f"{len(significant)} of them."]
    return "\n".join(lines) + "\n"


#: groups of bars on one line of the success plots: a panel with more wraps onto further lines, so
#: that the grid's figure stays readable at a page's width instead of growing sideways
GROUPS_PER_LINE = 8


def success_figure(groups: dict[tuple, dict], methods: list[str]):
    """One row of bars per backend and fault (whatever its parameters, as in the report's
    sections), wrapped after :data:`GROUPS_PER_LINE` groups: success with its interval per
    method; a key that names the seeds it pools (as :func:`rows_showing` gives) says so under its
    row. A row's bars are the methods it carries, side by side, so that a method run on a few rows
    leaves no gaps in the others; the colours (one per method, as in every plot) tell them apart."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def panel_of(key: tuple) -> tuple[str, str]:
        return key[0], fault_name(key[4])

    def carried(key: tuple) -> list[str]:
        return [m for m in methods if m in groups[key]["methods"]]

    panels = sorted({panel_of(k) for k in groups}, key=lambda p: (p[0], p[1] != "none", p[1]))
    lines: list[tuple[str, list[tuple]]] = []
    for panel in panels:
        keys = sorted(k for k in groups if panel_of(k) == panel)
        for start in range(0, len(keys), GROUPS_PER_LINE):
            title = f"{panel[0]}, fault: {panel[1]}" + (" (continued)" if start else "")
            lines.append((title, keys[start:start + GROUPS_PER_LINE]))
    widest = max(len(keys) for _, keys in lines)
    most = max(len(carried(k)) for k in groups)
    # at least an inch per group, so that its two-line label does not run into the next one
    fig, axes = plt.subplots(len(lines), 1, figsize=(max(6.0, widest * max(1.0, 0.375 * most)), 3.2 * len(lines)),
                             squeeze=False)
    width = 0.8 / most
    handles: dict[str, Any] = {}
    for ax, (title, keys) in zip(axes[:, 0], lines):
        for j, key in enumerate(keys):
            shown = carried(key)
            for i, m in enumerate(shown):
                s = method_summary(groups[key]["methods"][m])
                handles[m] = ax.bar([j + (i - (len(shown) - 1) / 2) * width], [s["rate"]], width,
                                    yerr=[[s["rate"] - s["low"]], [s["high"] - s["rate"]]], capsize=2,
                                    label=LABELS.get(m, m), color=COLOURS.get(m))
        ax.set_xticks(range(len(keys)))
        ax.set_xticklabels([f"{k[1]}\n{POLICY_LABELS.get(k[2], k[2])} {k[3]}" + (f"\nseeds {k[6]}" if len(k) > 6 else "")
                            for k in keys], fontsize=7)
        ax.set_xlim(-0.5, widest - 0.5)
        ax.set_title(title, fontsize=9)
        ax.set_ylabel("success (95 % CI)", fontsize=8)
        ax.set_ylim(0, 1.05)
    drawn = [m for m in methods if m in handles]
    axes[0, 0].legend([handles[m] for m in drawn], [LABELS.get(m, m) for m in drawn], fontsize=8, ncol=len(drawn),
                      loc="lower center", bbox_to_anchor=(0.5, 1.12))
    fig.tight_layout()
    return fig


def rows_showing(groups: dict[tuple, dict], methods: list[str], wanted: tuple[str, ...]) -> dict[tuple, dict]:
    """The comparison table's rows that show one of ``wanted``, keyed by the row's key and the
    seeds it pools: each set of ``methods`` that a row's seeds carry pools those seeds alone, so
    that every bar stands on the same episodes (a variant run on seed 0 alone is set beside Ori
    on seed 0, and one run on seed 1 gets its own group)."""
    rows: dict[tuple, dict] = {}
    for key, shown, group in carried_rows(groups, methods):
        if shown & set(wanted):
            seeds = ", ".join(str(s) for s in sorted(group["seeds"]))
            # the methods the row shows only: the pooled group also holds those that some of its seeds carry
            rows[(*key, seeds)] = {**group, "methods": {m: group["methods"][m] for m in methods if m in shown}}
    return rows


def _plot_success(groups: dict[tuple, dict], methods: list[str], path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig = success_figure(groups, methods)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _plot_repair_time(cells: list[dict], methods: list[str], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for m in methods:
        curves = [times["quantiles_us"] for c in cells if c["status"] == "done" and m in c["methods"]
                  if (times := method_times(c["methods"][m], "repair"))]
        if not curves:
            continue
        q = np.median(np.asarray(curves), axis=0)  # the median cell's quantile curve
        ax.plot(np.maximum(q, 0.1), np.linspace(0, 1, q.size), label=LABELS.get(m, m), color=COLOURS.get(m))
    ax.set_xscale("log")
    ax.set_xlabel("repair call per control step (µs, log scale)")
    ax.set_ylabel("fraction of steps")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _provenance(cells: list[dict]) -> str:
    machines = sorted({f"{c.get('machine', {}).get('cpu', '?')}, {c.get('machine', {}).get('cores', '?')} cores"
                       for c in cells})
    profiles = sorted({c["config"]["profile"] for c in cells})
    versions = sorted({c["code_version"] for c in cells})
    digests: dict[str, list[str]] = {}
    for c in cells:  # the digest of the package's code that made the cell, and of each method added to it later
        where = f"{c['config']['backend']} {c['config']['task']}"
        digests.setdefault(c.get("code_digest", "?")[:12], []).append(where)
        for extension in c.get("extensions", []):
            ran = ", ".join(extension["methods"]) or "no method run"  # a rerun that found everything replaying
            digests.setdefault(extension["code_digest"][:12], []).append(f"{where} ({ran})")
    code = "; ".join(f"`{d}` ({len(v)} cell{'s' * (len(v) != 1)}: {', '.join(sorted(set(v)))})"
                     for d, v in sorted(digests.items()))
    dates = sorted(c.get("machine", {}).get("date", "?") for c in cells)
    line = (f"{len(cells)} cell files ({sum(c['status'] == 'done' for c in cells)} done); profiles: {', '.join(profiles)}; "
            f"code: {', '.join(versions)}, code digests {code}; machines: {'; '.join(machines)}; made {dates[0]} to {dates[-1]}.")
    reasons = Counter(r["because"] for c in cells for r in c.get("remade", []))
    if reasons:  # a replaced result is provenance too: its file keeps what it had said
        line += (f" Stored results measured anew when methods were added, their pipeline not replaying: "
                 f"{'; '.join(f'{n} × {why}' for why, n in sorted(reasons.items()))} "
                 "(each file's `remade` holds the success rates it replaced).")
    return line


def write_report(folder: Path, out: Path) -> list[Path]:
    from mortar_bench.harness.profiles import PROFILES

    cells = read_cells(folder)
    groups = pooled(cells)
    plots = out / "plots"
    plots.mkdir(parents=True, exist_ok=True)
    rq2 = _methods_present(cells, RQ2_METHODS)
    fault_free = [c for c in cells if c["fault"]["name"] == "none"]
    # RQ3's section is the paper's setting, the original policies: cells under a fault get their own
    rq3 = _methods_present(fault_free, RQ3_METHODS)
    # what the repairs did and what they cost, of every repairer under any fault
    repairers = [m for m in dict.fromkeys(rq2 + _methods_present(cells, RQ3_METHODS)) if m != "none"]
    baseline = {k: g for k, g in groups.items() if k[4] == "none"}
    # one section per fault, whatever its parameters (action-noise takes each policy's own σ)
    faults = sorted({fault_name(k[4]) for k in groups} - {"none"})
    profile_lines = [f"`{p.name}`: {p.trajectories} noisy trajectories, noise-search pilot {p.pilot}, "
                     f"{p.episodes} evaluation episodes per method, {p.branch_episodes} base episodes of counterfactual "
                     f"branches (mortar-cf)" for p in PROFILES.values()]
    failed = [c for c in cells if c["status"] != "done"]
    sections = [
        "# mortar-bench report",
        f"Made by `mortar-bench report {folder}` from cell files alone. {_provenance(cells)}",
        "Profiles: " + "; ".join(profile_lines) + ".",
        "Success rates carry 95 % Wilson intervals; \"vs Ori\" counts the episodes a method gained (+) and lost (−) against the "
        f"original policy on the same seeds, with the exact McNemar p (* below {LEVEL:g}). Cells that differ only in "
        "the pipeline seed are pooled.",
        "## RQ1: predictor quality (test split)", rq1_table(cells),
        "## RQ2: the original policies (no fault)",
        comparison_table(baseline, rq2) if baseline else "No fault-free cells.\n", SAFEEXP_NOTE,
        "### Per-step time", timing_table(baseline or groups, rq2),
        "### What the repairs did", repair_diagnostics(cells, repairers),
        REPAIR_NOTE,
        "### Targets", targets(baseline),
        "### Where MORTAR helps, and why", where_and_why(baseline),
        ("The reading takes the first that applies: a significant change (exact McNemar, 95 %); Ori already at "
         "0.95 or more; otherwise no significant change, with the first diagnostic that stands out: one BIM step "
         "moving M by less than 5 % of its spread, or the monitor calling more than 30 % of unsafe test pairs safe. "
         "A diagnostic beside a null result is a lead, not a cause. Diagnostics are means over the row's seeds."),
        "### Aggregates", aggregates(baseline, rq2) if baseline else "–\n",
    ]
    variants = _methods_present(fault_free, ("none", "mortar", *VARIANTS))
    if len(variants) > 2:
        sections += ["## MORTAR variants and the sham control",
                     comparison_table(baseline, variants, paper=False, rows_with=VARIANTS),
                     "`mortar+` takes ε and the iteration count chosen per cell on validation seeds (disjoint from the "
                     "evaluation seeds) among (0.1, 3), (0.1, 10), (0.3, 3), (0.3, 10), the paper's first, and not repairing "
                     "at all, chosen only when strictly better than every setting; the choices "
                     "and their validation success are in each cell file under `pipeline.bim_settings`. `mortar-carry` keeps "
                     "a repair's patch on the following actions, decaying like the collection noise (what M's label "
                     "assumed). `mortar-cf` carries its patch the same way but takes M from counterfactual data: "
                     "the policy's own episodes, branched at saved states into a perturbed action for 0.25 s and "
                     "then the policy (`pipeline.branch_predictor`); `mortar-cf+` is mortar-cf where the validation seeds say it "
                     "beats not repairing, by mortar+'s rule (`pipeline.cf_settings`). `mortar-select` is whichever of not "
                     "repairing, MORTAR and mortar-cf does best on the validation seeds, not repairing winning ties "
                     "(`pipeline.select_settings`). `mortar-sign` is MORTAR's repair on M fitted to the sign of ψ "
                     "on rank-scaled observations (`pipeline.sign_predictor`); `mortar-select-sign` is whichever of not "
                     "repairing, MORTAR and mortar-sign does best on the validation seeds, by mortar-select's rule "
                     "(`pipeline.sign_select_settings`). `mortar-select-nm` is whichever of not repairing, MORTAR and "
                     "NM(100) (MORTAR's repair problem solved by Nelder-Mead) does best on the validation seeds, by the "
                     "same rule (`pipeline.nm_select_settings`). `mortar-select-union` chooses the same way among the "
                     "four candidates of mortar-select and mortar-select-nm together "
                     "(`pipeline.union_select_settings`). `sham` flags "
                     "the same steps as MORTAR and spends the same step budget in random directions: where MORTAR "
                     "does no better than the sham, its effect is that of perturbing the flagged steps, not of ∇ₐM."]
    if any(m in c["methods"] for c in cells for m in WEAK_VARIANTS):
        sections += ["### The variants cell by cell where Ori is below 0.95", weak_cells_table(cells)]
    if any("branch_predictor" in c.get("pipeline", {}) for c in cells):
        sections += ["### RQ1 of mortar-cf's counterfactual predictors (test split)", branch_rq1_table(cells)]
    if any("sign_predictor" in c.get("pipeline", {}) for c in cells):
        sections += ["### RQ1 of mortar-sign's predictors beside the paper's M (test split)", sign_rq1_table(cells)]
    if len(rq3) > 2:
        sections += ["## RQ3: optimisers for MORTAR's repair problem",
                     comparison_table(baseline, rq3, rows_with=RQ3_METHODS[2:]), rq3_summary(fault_free),
                     timing_table(baseline, rq3)]
    if len({k[0] for k in groups}) > 1:
        sections += ["## Across simulators", cross_backend_table(baseline, rq2)]
    for fault in faults:
        rows = {k: g for k, g in groups.items() if fault_name(k[4]) == fault}
        under_fault = [c for c in cells if c["status"] == "done" and c["fault"]["name"] == fault]
        sections += [f"## Fault: {fault}",
                     comparison_table(rows, _methods_present(under_fault, RQ2_METHODS + RQ3_METHODS[2:]), paper=False)]
        if any("mortar" in g["methods"] for g in rows.values()):
            sections += [f"### Where MORTAR helps, and why, under {fault}", where_and_why(rows),
                         f"### Aggregates under {fault}", aggregates(rows, _methods_present(under_fault, RQ2_METHODS))]
        if len(_methods_present(under_fault, RQ3_METHODS)) > 2:
            sections += [f"### RQ3's optimisers under {fault}", rq3_summary(under_fault)]
        fault_variants = _methods_present(under_fault, ("none", "mortar", *VARIANTS))
        if len(fault_variants) > 2:
            sections += [f"### MORTAR variants and the sham control under {fault}",
                         comparison_table(rows, fault_variants, paper=False, rows_with=VARIANTS)]
    carried = _methods_present([c for c in cells if c["status"] == "done"], tuple(LABELS))
    sections += ["## Spread over pipeline seeds", spread_section(groups, carried),
                 "## Coverage: the methods each row's cells carry", coverage_section(groups, carried)]
    extensions = [(c, f) for c in cells for f in c.get("failed_extensions", [])]
    if failed or extensions:
        sections += ["## Failed cells", "\n".join(
            [f"- `{c['cell_id']}`: {c['reason']}" for c in failed]
            + [f"- `{c['cell_id']}`, adding {', '.join(f['methods'])}: {f['reason']} (its other methods stand)"
               for c, f in extensions]) + "\n"]
    written = [_plot_success(groups, rq2, plots / "success.png"), _plot_repair_time(cells, repairers, plots / "repair_time.png")]
    figures = "![success rates](plots/success.png)\n\n![repair time per step](plots/repair_time.png)"
    for name, wanted, alt in (("rq3", RQ3_METHODS[2:], "RQ3's optimisers beside Ori and MORTAR"),
                              ("variants", VARIANTS, "MORTAR's variants beside Ori and MORTAR")):
        shown = _methods_present([c for c in cells if c["status"] == "done"], ("none", "mortar", *wanted))
        if chosen := rows_showing(groups, shown, wanted):
            written.append(_plot_success(chosen, shown, plots / f"{name}.png"))
            figures += f"\n\n![{alt}](plots/{name}.png)"
    sections += ["## Plots", figures]
    report = write_atomic(out / "REPORT.md", "\n\n".join(s.rstrip("\n") for s in sections) + "\n")
    return [report, write_csv(cells, out / "cells.csv"), *written]
