"""How far a row's pipeline seeds disagree. A row pools its seeds' episodes, so its Wilson
interval speaks of episodes alone; a repairer whose dataset, predictor or safety layer comes
out differently per seed can swing further than that interval, and a rerun with other
seeds would land outside it. Ori's seeds differ only in their episodes, which makes Ori the
test's calibration: about 5 % of its rows should be flagged by chance."""
from __future__ import annotations

from typing import Any

from mortar_bench.harness.stats import LEVEL, seed_homogeneity
from mortar_bench.report.cells import LABELS, POLICY_LABELS

SPREAD_NOTE = ("Each (row, method) with two or more pipeline seeds is tested for one success rate across its seeds "
               "(χ² of seeds × outcome, p by Monte Carlo over tables with the same margins, 9999 draws). Ori's seeds "
               "differ only in their evaluation episodes, so Ori's share is the test's false-alarm rate; a repairer's "
               "share above it is the part of its spread that comes from refitting its pipeline per seed, which the "
               "rows' pooled intervals do not cover.")


def seed_spread(groups: dict[tuple, dict[str, Any]], methods: list[str]) -> list[dict[str, Any]]:
    """Per row and method carried by two or more of the row's seeds: the per-seed success
    rates and the homogeneity test's p."""
    tested = []
    for key in sorted(groups):
        cells = sorted(groups[key]["cells"], key=lambda c: c["config"]["seed"])
        for m in methods:
            carrying = [c for c in cells if m in c["methods"]]
            if len(carrying) < 2:
                continue
            won = [int(c["methods"][m]["successes"]) for c in carrying]
            n = [int(c["methods"][m]["episodes"]) for c in carrying]
            tested.append({"key": key, "method": m, "seeds": [c["config"]["seed"] for c in carrying],
                           "rates": [w / k for w, k in zip(won, n)], "p_value": seed_homogeneity(won, n)})
    return tested


def spread_section(groups: dict[tuple, dict[str, Any]], methods: list[str]) -> str:
    tested = seed_spread(groups, methods)
    if not tested:
        return "No row has two or more pipeline seeds.\n"
    lines = [f"| method | rows tested | seeds disagree (p < {LEVEL:g}) | share |", "|---|---|---|---|"]
    for m in methods:
        mine = [t for t in tested if t["method"] == m]
        if mine:
            flagged = sum(t["p_value"] < LEVEL for t in mine)
            lines.append(f"| {LABELS.get(m, m)} | {len(mine)} | {flagged} | {flagged / len(mine):.0%} |")
    lines += ["", SPREAD_NOTE, "", "The flagged rows:", "",
              "| backend | task | policy | spec | fault | method | success per seed | p |", "|---|---|---|---|---|---|---|---|"]
    for t in tested:
        if t["p_value"] < LEVEL:
            backend, task, policy, spec, fault, _ = t["key"]
            rates = ", ".join(f"{r:.2f} (s{s})" for s, r in zip(t["seeds"], t["rates"]))
            lines.append(f"| {backend} | {task} | {POLICY_LABELS.get(policy, policy)} | {spec} | {fault} | "
                         f"{LABELS.get(t['method'], t['method'])} | {rates} | {t['p_value']:.2g} |")
    return "\n".join(lines) + "\n"
