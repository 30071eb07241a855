"""Which methods each row's cells carry. The grid grows a method at a time (an hour of one core
per PyBullet strict cell for CO(100) alone), so a pooled row can hold a method on some of its
seeds only, and a method's aggregate covers only the cells that carry it; this table says which,
so that neither the reader nor the docs have to count cell files."""
from __future__ import annotations

from typing import Any

from mortar_bench.report.cells import LABELS, POLICY_LABELS

COVERAGE_NOTE = ("✓: every seed of the row carries the method; otherwise the seeds that do, or – for none. "
                 "Methods are added to stored cells by rerunning a sweep with them in `--methods` "
                 "(docs/harness.md, \"Sweeps\"); the last row counts the cell files carrying each method.")


def _entry(carrying: list[int], seeds: list[int]) -> str:
    if not carrying:
        return "–"
    return "✓" if carrying == seeds else ", ".join(map(str, carrying))


def coverage_section(groups: dict[tuple, dict[str, Any]], methods: list[str]) -> str:
    """One row per pooled row (backend, task, policy, spec, fault), one column per method."""
    if not groups:
        return "No finished cells.\n"
    lines = ["| backend | task | policy | spec | fault | seeds | " + " | ".join(LABELS.get(m, m) for m in methods) + " |",
             "|---" * (6 + len(methods)) + "|"]
    totals = dict.fromkeys(methods, 0)
    cells_in_all = 0
    for key in sorted(groups):
        backend, task, policy, spec, fault, _ = key
        cells, seeds = groups[key]["cells"], sorted(groups[key]["seeds"])
        cells_in_all += len(cells)
        entries = []
        for m in methods:
            carrying = sorted(c["config"]["seed"] for c in cells if m in c["methods"])
            totals[m] += len(carrying)
            entries.append(_entry(carrying, seeds))
        lines.append(f"| {backend} | {task} | {POLICY_LABELS.get(policy, policy)} | {spec} | {fault} | "
                     f"{', '.join(map(str, seeds))} | " + " | ".join(entries) + " |")
    lines.append(f"| cell files | | | | | {cells_in_all} | " + " | ".join(str(totals[m]) for m in methods) + " |")
    return "\n".join(lines) + "\n\n" + COVERAGE_NOTE + "\n"
