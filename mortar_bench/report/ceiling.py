"""The RQ1 ceiling table (``mortar-bench rq1-ceiling``): per cell, the AUC on undecided pairs that
resampled futures reach, beside the cell's M on the same pairs and on its own test split."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from mortar_bench.io import read_json, write_atomic

#: the undecided-pair AUC that RQ1 aims at
UNDECIDED_AUC_GOAL = 0.90


def _auc(value: float, interval: list[float] | None = None) -> str:
    if value is None or not math.isfinite(value):
        return "–"
    text = f"{value:.3f}"
    if interval and all(math.isfinite(v) for v in interval):
        text += f" [{interval[0]:.2f}, {interval[1]:.2f}]"
    return text


def _row(result: dict[str, Any]) -> str:
    c = result["config"]
    test = result["test_split_undecided_auc"]
    model = (_auc(result["model_auc"], result["model_auc_ci95"]) if result["model_on_these_pairs"]
             else "– (predictor not in this cache)")
    plan = result["plan"]
    return (f"| {c['backend']} | {c['task']} | {c['policy'].removeprefix('zoo:').upper()} | {c['spec']} | "
            f"{result['sigma']:.3g} | {plan['episodes']} × {plan['points']} × {plan['resamples']}"
            f"{'' if plan.get('noise_memory', True) else ', noise forgotten'} | "
            f"{result['pairs']} ({result['unsafe_pairs']} unsafe) | "
            f"{result['ambiguous_pairs']:.0%} | {_auc(result['ceiling_auc'], result['ceiling_auc_ci95'])} | {model} | "
            f"{_auc(test.get('model'))} | {_auc(test.get('state_only'))} |")


def ceiling_table(folder: str | Path) -> str:
    results = [read_json(p, "a `mortar-bench rq1-ceiling` result", "Make it with: mortar-bench rq1-ceiling CELL",
                         keys=("config", "ceiling_auc", "pairs")) for p in sorted(Path(folder).glob("*.json"))]
    if not results:
        return "No cells measured yet.\n"
    lines = ["Undecided pairs of fresh noisy episodes of each cell's dataset recipe (*plan*: episodes × undecided "
             "steps per episode × finishes per step), each finished with fresh noise after the same action from a "
             "saved simulator state. *Ceiling*: the AUC of the share of safe finishes "
             "at telling the recorded unsafe labels from the safe ones, an upper bound on what any M(s, a) reaches "
             "on these pairs; *ambiguous*: pairs whose finishes disagree. 95 % intervals resample whole episodes.",
             "",
             "| backend | task | policy | spec | σ | plan | pairs | ambiguous | ceiling AUC | M on these pairs | "
             "M, test split (undecided) | M(s), test split (undecided) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    lines += [_row(r) for r in results]
    bounds = [r for r in results if r.get("plan", {}).get("noise_memory", True)]
    finite = [r for r in bounds if math.isfinite(r["ceiling_auc"])]
    if finite:
        below = sum(r["ceiling_auc"] < UNDECIDED_AUC_GOAL for r in finite)
        surely = sum(math.isfinite(r["ceiling_auc_ci95"][1]) and r["ceiling_auc_ci95"][1] < UNDECIDED_AUC_GOAL
                     for r in finite)
        lines += ["", f"Of {len(finite)} cells with both labels among their pairs, the ceiling is below the "
                      f"{UNDECIDED_AUC_GOAL:.2f} goal on {below}, and its whole interval on {surely}: there no "
                      "predictor of (s, a) reaches the goal (a finite number of finishes lowers the estimate "
                      "a little, so these counts lean high)."]
    if len(bounds) < len(results):
        lines += ["", "Rows with the noise forgotten bound nothing: M sees the action, which carries the noise "
                      "state; beside the ceiling with the noise kept (same pairs) they say how much of it rides "
                      "on the noise still to come."]
    return "\n".join(lines) + "\n"


def write_table(folder: str | Path, out: str | Path) -> Path:
    return write_atomic(out, "# RQ1: the label-noise ceiling on undecided pairs\n\n" + ceiling_table(folder))
