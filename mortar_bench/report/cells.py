"""Tables from cell result files alone: the comparison `mortar-bench run` prints and the
sections of ``results/REPORT.md``. Cells that differ only in the pipeline seed pool their
episodes (same method, same spec), so a row's interval covers every seed's episodes."""
from __future__ import annotations

import re
from collections import Counter, defaultdict
from typing import Any, Iterable

import numpy as np

from mortar_bench.harness.stats import LEVEL, mcnemar, wilson

LABELS = {"none": "Ori", "safeexp": "SafeExp", "mortar": "MORTAR", "nm3": "NM(3)", "nm100": "NM(100)",
          "co3": "CO(3)", "co100": "CO(100)", "mortar+": "MORTAR+", "mortar-carry": "MORTAR-carry",
          "mortar-cf": "MORTAR-CF", "mortar-cf+": "MORTAR-CF+", "mortar-select": "MORTAR-select",
          "mortar-sign": "MORTAR-sign", "mortar-select-sign": "MORTAR-select-sign",
          "mortar-select-nm": "MORTAR-select-NM", "mortar-select-union": "MORTAR-select-union",
          "sham": "sham"}
POLICY_LABELS = {"zoo:ppo": "PPO", "zoo:trpo": "TRPO", "scripted": "scripted"}
#: the parts of a control step a cell times (``<part>_time`` in a method result)
TIMED = ("policy", "step", "repair")
#: a step this long, in a cell timed before the harness left stalls out (its time statistics
#: carry no ``stalled_steps``), is the run paused, not a method's cost: apart from paused runs
#: (126 s to 29 min), the longest step in any committed cell is 3.5 s, most likely a first call's
#: numba compile
UNDETECTED_STALL_US = 10e6
#: the paper's success rates (Isaac Sim): Table 4 (RQ2: Ori, SafeExp, MORTAR) and Table 6
#: (RQ3: NM(3), NM(100), CO(3), CO(100)), per (task, policy, spec)
_PAPER_ROWS = """
point_reach  zoo:ppo  standard 0.99 0.97 1.00 0.99 1.00 0.99 0.99
cube_stack   zoo:ppo  standard 1.00 1.00 1.00 1.00 1.00 1.00 1.00
peg_in_hole  zoo:ppo  standard 0.82 0.74 0.86 0.74 0.68 0.78 0.75
ball_balance zoo:ppo  standard 0.98 0.98 0.99 0.99 0.99 0.97 0.96
ball_catch   zoo:ppo  standard 1.00 0.70 1.00 1.00 1.00 1.00 1.00
point_reach  zoo:ppo  strict   0.66 0.60 0.69 0.68 0.75 0.66 0.60
cube_stack   zoo:ppo  strict   0.86 0.83 0.92 0.87 0.82 0.87 0.87
ball_balance zoo:ppo  strict   0.21 0.20 0.29 0.24 0.24 0.27 0.29
point_reach  zoo:trpo standard 1.00 1.00 1.00 1.00 1.00 1.00 1.00
cube_stack   zoo:trpo standard 1.00 0.99 1.00 1.00 0.99 0.99 1.00
peg_in_hole  zoo:trpo standard 0.92 0.94 0.98 0.91 0.93 0.92 0.95
ball_balance zoo:trpo standard 1.00 0.99 0.93 1.00 1.00 0.99 1.00
ball_catch   zoo:trpo standard 0.97 0.60 0.99 0.95 1.00 0.97 0.99
point_reach  zoo:trpo strict   0.71 0.21 0.73 0.69 0.74 0.72 0.67
cube_stack   zoo:trpo strict   0.80 0.86 0.83 0.85 0.90 0.78 0.87
ball_balance zoo:trpo strict   0.99 1.00 0.99 0.97 0.99 0.97 0.93
"""
_PAPER_METHODS = ("none", "safeexp", "mortar", "nm3", "nm100", "co3", "co100")
PAPER: dict[tuple[str, str, str], dict[str, float]] = {
    (task, policy, spec): dict(zip(_PAPER_METHODS, map(float, values)))
    for task, policy, spec, *values in (line.split() for line in _PAPER_ROWS.strip().splitlines())
}
PAPER_STEP_MS = {"none": 7.5, "mortar": 8.8, "nm3": 10.9, "nm100": 28.1, "co3": 8.8, "co100": 18.2}


def method_times(m: dict[str, Any], part: str) -> dict[str, Any] | None:
    """A method result's time statistics of ``part``, or None where they hold a stall that the
    cell was timed too early to leave out (:data:`UNDETECTED_STALL_US`): a mean over 30,000
    steps of microseconds with one of half an hour in it says nothing of the method."""
    times = m.get(f"{part}_time")
    if not times or ("stalled_steps" not in times and times["quantiles_us"][-1] > UNDETECTED_STALL_US):
        return None
    return times


def pooled(cells: Iterable[dict[str, Any]], fault: str | None = None) -> dict[tuple, dict[str, Any]]:
    """(backend, task, policy, spec, fault, profile) → per method: outcomes pooled over seeds, the
    baseline's outcomes on the same episodes, and time statistics per seed."""
    groups: dict[tuple, dict[str, Any]] = defaultdict(lambda: {"methods": defaultdict(lambda: {
        "success": [], "baseline": [], "repair_rate": [], "stalled_parts": [],
        **{f"{part}_{stat}_us": [] for part in TIMED for stat in ("median", "mean")}}), "seeds": [], "cells": []})
    for cell in cells:
        if cell["status"] != "done":
            continue
        c = cell["config"]
        label = fault_label(cell)
        if fault is not None and c["fault"] != fault:
            continue
        key = (c["backend"], c["task"], c["policy"], c["spec"], label, c["profile"])
        group = groups[key]
        group["seeds"].append(c["seed"])
        group["cells"].append(cell)
        base = np.asarray(cell["methods"]["none"]["robustness"]) > 0
        for method, m in cell["methods"].items():
            slot = group["methods"][method]
            slot["success"] += (np.asarray(m["robustness"]) > 0).tolist()
            slot["baseline"] += base.tolist()
            slot["repair_rate"].append(m["repair_rate"])
            for part in TIMED:
                times = method_times(m, part)
                if times is None and f"{part}_time" in m:
                    slot["stalled_parts"].append(part)
                for stat in ("median", "mean"):
                    slot[f"{part}_{stat}_us"].append(times[f"{stat}_us"] if times else float("nan"))
    return dict(groups)


def fault_label(cell: dict[str, Any]) -> str:
    f = cell["fault"]
    return f["name"] + "".join(f" {k}={v:g}" for k, v in sorted(f["params"].items()))


def fault_name(label: str) -> str:
    """The fault of a :func:`fault_label` without its parameters: the report gives each fault
    one section, whose rows may differ in them (action-noise takes each policy's own σ)."""
    return label.split(" ", 1)[0]


def method_summary(slot: dict[str, Any]) -> dict[str, Any]:
    success = np.asarray(slot["success"], bool)
    low, high = wilson(int(success.sum()), success.size)
    test = mcnemar(slot["baseline"], success)
    return {"rate": float(success.mean()), "low": low, "high": high, "n": int(success.size), **test,
            "repair_rate": float(np.mean(slot["repair_rate"])),
            **{f"{part}_{stat}_us": _over_cells(slot[f"{part}_{stat}_us"], stat) for part in TIMED
               for stat in ("median", "mean")}}


def baseline_rate(slot: dict[str, Any]) -> float:
    """Ori's success on the episodes a method ran: a row may carry the method on some of its
    seeds only, and Ori pooled over every seed would set it beside other episodes."""
    return float(np.mean(slot["baseline"]))


def _over_cells(values: list[float], stat: str) -> float:
    """The median (of medians) or mean (of means) over a group's cells, those whose timing is
    left out (NaN) aside; NaN when none is left."""
    kept = [v for v in values if np.isfinite(v)]
    return float(np.median(kept) if stat == "median" else np.mean(kept)) if kept else float("nan")


def _rate_cell(s: dict[str, Any], best: bool) -> str:
    text = f"{s['rate']:.2f} [{s['low']:.2f}, {s['high']:.2f}]"
    return f"**{text}**" if best else text


def _marks(summaries: dict[str, dict[str, Any]]) -> set[str]:
    """The methods with the best success rate of a row (ties all marked, as the paper does)."""
    top = max(s["rate"] for s in summaries.values())
    return {m for m, s in summaries.items() if s["rate"] == top}


def _significance(s: dict[str, Any]) -> str:
    star = "*" if s["p_value"] < LEVEL else ""
    return f"+{s['gained']} −{s['lost']} p={s['p_value']:.2g}{star}"


def carried_rows(groups: dict[tuple, dict[str, Any]], methods: list[str]):
    """(key, methods shown, pooled group) per table row. Each distinct set of ``methods`` that
    a key's cells carry makes a row of the cells carrying at least that set, largest set first:
    a method added to some seeds only (MORTAR+ on seed 0, say) gets a row of those seeds beside
    the row of all seeds, and no row ever compares methods run on different episodes."""
    for key in sorted(groups):
        group = groups[key]
        carried = {}
        for c in sorted(group["cells"], key=lambda c: c["config"]["seed"]):
            carried.setdefault(frozenset(m for m in methods if m in c["methods"]), c["config"]["seed"])
        for shown in sorted(carried, key=lambda s: (-len(s), carried[s])):  # then by their first seed
            cells = [c for c in group["cells"] if shown <= set(c["methods"])]
            yield key, shown, group if len(cells) == len(group["cells"]) else pooled(cells)[key]


def comparison_table(groups: dict[tuple, dict[str, Any]], methods: Iterable[str], paper: bool = True,
                     rows_with: Iterable[str] | None = None) -> str:
    """Rows backend × task × policy × spec (× fault); per method the success rate with its
    95 % Wilson interval, best per row in bold; then MORTAR against Ori on the same seeds
    (episodes gained + and lost −, exact McNemar p, * below 0.05).

    A row pools only the seeds whose cells carry every method it shows (:func:`carried_rows`), so
    that methods added to some seeds (RQ3's optimisers on one seed, say) are compared on the same
    episodes as the others; ``rows_with`` keeps only the rows that show one of those methods."""
    methods = list(methods)
    header = ["backend", "task", "policy", "spec", "fault", "profile", "seeds", "episodes",
              *(LABELS.get(m, m) for m in methods)]
    paired = [m for m in methods if m != "none"]
    header += [f"{LABELS.get(m, m)} vs Ori" for m in paired]
    if paper:
        header.append("paper " + " / ".join(LABELS.get(m, m) for m in methods))
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for key, shown, group in carried_rows(groups, methods):
        backend, task, policy, spec, fault, profile = key
        if rows_with is not None and not shown & set(rows_with):
            continue
        slots = group["methods"]
        summaries = {m: method_summary(slots[m]) for m in methods if m in shown}
        if not summaries:
            continue
        best = _marks(summaries)
        seeds = ", ".join(str(c["config"]["seed"]) for c in sorted(group["cells"], key=lambda c: c["config"]["seed"]))
        row = [backend, task, POLICY_LABELS.get(policy, policy), spec, fault, profile, seeds,
               str(summaries[next(iter(summaries))]["n"])]
        row += [_rate_cell(summaries[m], m in best) if m in summaries else "–" for m in methods]
        row += [_significance(summaries[m]) if m in summaries else "–" for m in paired]
        if paper:
            ref = PAPER.get((task, policy, spec), {})
            row.append(" / ".join(f"{ref[m]:.2f}" if m in ref else "–" for m in methods) if ref else "–")
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def short_cpu(cpu: str) -> str:
    """``Intel Xeon`` for ``Intel(R) Xeon(R) Processor``: a table column has room for the make only."""
    return " ".join(re.sub(r"\((R|TM)\)|\b(Processor|CPU)\b", " ", cpu).split()) or cpu


def method_machine(cell: dict[str, Any], method: str) -> str:
    """The CPU that ran ``method`` in ``cell``: the last extension that added it (a method added
    to a replaying cell runs on the machine of that day), else the cell's own."""
    machine = cell.get("machine", {})
    for extension in cell.get("extensions", []):
        if method in extension.get("methods", []) and "machine" in extension:
            machine = extension["machine"]
    return short_cpu(machine.get("cpu", "?"))


def timing_table(groups: dict[tuple, dict[str, Any]], methods: Iterable[str]) -> str:
    """Per-step times (µs) of policy inference, the env step and each method's repair call,
    and the repair's overhead relative to policy + step. Means over all steps, as the paper's
    per-step times are: a repairer that optimises on a few steps only has a median of its
    monitor call alone, which would hide what its optimisation costs; the median stands beside.
    A method timed on one thread has its repair divided by the policy + step of its own episodes,
    timed in the same run and cells: Ori is timed again whenever a method is added to a cell, so
    Ori's columns may come from a later run under another load than the repair they would divide.
    A method timed before the harness recorded its thread pools is divided by Ori's instead:
    its own policy calls can carry a spinning library thread (docs/harness.md)."""
    methods = [m for m in methods if m != "none"]
    header = ["backend", "task", "policy", "policy µs", "env step µs",
              *(f"{LABELS.get(m, m)} repair µs, mean / median (overhead)" for m in methods), "timed on (cells)"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    seen = set()
    left_out = 0
    machines: Counter[str] = Counter()
    threaded: dict[str, bool | None] = {}  # cell id → timed with more than one thread (None: not recorded)
    by_ori = False  # some overhead divided by Ori's times rather than its own method's
    for key in sorted(groups):
        backend, task, policy, spec, fault, profile = key
        if (backend, task, policy) in seen:
            continue
        seen.add((backend, task, policy))
        slots = groups[key]["methods"]
        timed_on: Counter[str] = Counter()
        one_thread = dict.fromkeys(methods, True)  # method → every cell of the row timed it on one thread
        for cell in groups[key]["cells"]:
            shown = [m for m in ("none", *methods) if m in cell["methods"]]
            counts = [cell["methods"][m].get("timed_threads") for m in shown]
            threaded[cell["cell_id"]] = None if None in counts else max(counts) > 1
            for m, count in zip(shown, counts):
                if m != "none":
                    one_thread[m] &= count == 1
            timed_on.update({method_machine(cell, m) for m in shown})
        machines.update(timed_on)
        # the statistics the row shows: Ori's policy and env step, each method's repair call
        left_out += sum(p in ("policy", "step") for p in slots["none"]["stalled_parts"])
        left_out += sum(slots[m]["stalled_parts"].count("repair") for m in methods if m in slots)
        ori = method_summary(slots["none"])
        row = [backend, task, POLICY_LABELS.get(policy, policy), f"{ori['policy_mean_us']:.0f}",
               f"{ori['step_mean_us']:.0f}"]
        for m in methods:
            s = method_summary(slots[m]) if m in slots else None
            if s is None or not np.isfinite(s["repair_mean_us"]):
                row.append("–")
            else:
                own = one_thread[m]
                by_ori |= not own
                base = s["policy_mean_us"] + s["step_mean_us"] if own else ori["policy_mean_us"] + ori["step_mean_us"]
                overhead = f"{s['repair_mean_us'] / base:.1%}" if np.isfinite(base) else "–"
                row.append(f"{s['repair_mean_us']:.1f} / {s['repair_median_us']:.1f} ({overhead})")
        row.append(", ".join(f"{cpu} ×{n}" for cpu, n in sorted(timed_on.items())))
        lines.append("| " + " | ".join(row) + " |")
    paper = ", ".join(f"{LABELS[m]} {v} ms" for m, v in PAPER_STEP_MS.items())
    note = ""
    if left_out:
        note = (f" Left out: {left_out} time statistics (a part of a step, of one method, in one cell) of cells timed "
                "before the harness left stalls out, whose longest step exceeds "
                f"{UNDETECTED_STALL_US / 1e6:.0f} s (the run was paused): the row's other cells give its figure, "
                "\"–\" where none is left.")
    unrecorded = sum(t is None for t in threaded.values())
    several = sum(t is True for t in threaded.values())
    if unrecorded or several:
        note += (f" Of the {len(threaded)} cells behind this table, {unrecorded} were timed before the harness recorded "
                 f"its processes' thread pools and {several} with more than one thread: in a process pool such times "
                 "can carry idle library threads spinning on the same cores (up to 12x on the policy call; "
                 "docs/harness.md, \"The committed grid\").")
    if len(machines) > 1:
        note += (f" The cells were timed on {len(machines)} machine types ({', '.join(sorted(machines))}): "
                 "microseconds compare within one machine only, and a row timed on several mixes their speeds; "
                 "the overhead, a ratio of times from the same cells, travels better.")
    note = (" Each overhead divides a method's repair by the policy + env step of its own episodes, timed in the same "
            "run (Ori's columns are timed again whenever a method is added to a cell, under that run's load)"
            + ("; a method whose cells were timed before the harness recorded its thread pools, by Ori's, since its "
               "own policy calls can carry a spinning library thread." if by_ori else ".") + note)
    return ("\n".join(lines) + f"\n\nPaper (Isaac Sim, whole control step): {paper}; MORTAR's overhead 1.3 ms (17 %)."
            f"{note}\n")
