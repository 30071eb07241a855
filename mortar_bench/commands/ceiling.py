"""``rq1-ceiling``: the label-noise ceiling of a cell's predictor (:mod:`mortar_bench.mortar.ceiling`)."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from mortar_bench.commands.common import UsageError, add_jobs, add_json, positive_int

DEFAULT_OUT = "results/rq1/ceiling"


def measure_cell(cell: dict[str, Any], cache: Path, episodes: int, plan, jobs: int, progress: bool) -> dict[str, Any]:
    """The ceiling on resampled pairs of the cell's dataset recipe, with the cell's M beside it
    when its predictor is in ``cache`` (a cell made on another machine left its predictor in
    that machine's cache: the ceiling is measured all the same)."""
    from mortar_bench.harness.cell import machine
    from mortar_bench.mortar.ceiling import ceiling_metrics, run_resampling
    from mortar_bench.mortar.collect import code_version
    from mortar_bench.mortar.predictor import TrainedPredictor

    config, pipeline = cell["config"], cell["pipeline"]
    pairs = run_resampling(config["backend"], config["task"], config["policy"], config["spec"],
                           float(pipeline["sigma"]), episodes, plan, jobs, progress)
    predictor_file = cache / "predictor" / pipeline["predictor"]["file"]
    scores = None
    if predictor_file.is_file() and pairs:
        fast = TrainedPredictor.load(predictor_file).fast()
        scores = fast.predict(np.array([p.obs for p in pairs], np.float64), np.array([p.act for p in pairs], np.float64))
    undecided = pipeline["predictor"].get("rq1", {}).get("undecided", {})
    plan_record = {"episodes": episodes, "points": plan.points, "resamples": plan.resamples,
                   "noise_memory": plan.noise_memory}
    return {"format": "mortar-bench rq1 ceiling", "cell_id": cell["cell_id"], "config": config,
            "code_version": code_version(), "machine": machine(), "sigma": pipeline["sigma"], "plan": plan_record,
            "model_on_these_pairs": scores is not None,
            "test_split_undecided_auc": {name: undecided[name]["roc_auc"] for name in ("model", "state_only")
                                         if name in undecided},
            **ceiling_metrics(pairs, scores)}


def cmd_rq1_ceiling(args: argparse.Namespace) -> int:
    from mortar_bench.harness.results import read_cell
    from mortar_bench.io import write_atomic
    from mortar_bench.mortar.ceiling import CeilingPlan
    from mortar_bench.report.ceiling import write_table

    out = Path(args.out)
    cells = [read_cell(path) for path in args.cells]
    for cell in cells:
        if cell["status"] != "done" or "predictor" not in cell.get("pipeline", {}):
            raise UsageError(f"cell {cell['cell_id']} has no fitted predictor (status {cell['status']}); "
                             "give cells that ran a MORTAR method")
    try:
        plan = CeilingPlan(args.points, args.resamples, noise_memory=not args.no_noise_memory)
    except ValueError as err:
        raise UsageError(str(err)) from None
    written = []
    for cell in cells:
        path = out / f"{cell['cell_id']}.json"
        if path.exists() and not args.fresh:
            continue
        if sys.stderr.isatty():
            print(f"cell {cell['cell_id']}", file=sys.stderr)
        result = measure_cell(cell, Path(args.cache), args.episodes, plan, args.jobs, sys.stderr.isatty())
        written.append(write_atomic(path, json.dumps(result) + "\n"))
    table = write_table(out, out.with_suffix(".md"))
    if args.json:
        print(json.dumps({"written": [str(p) for p in written], "table": str(table)}))
    else:
        print(f"{len(written)} cells measured, {len(cells) - len(written)} done before; table in {table}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("rq1-ceiling", help="how well any predictor could rank a cell's undecided pairs "
                                           "(resampled futures from saved simulator states)")
    p.add_argument("cells", nargs="+", help="cell files (results/.../cells/*.json) whose predictor to bound")
    p.add_argument("--episodes", type=positive_int, default=60, help="noisy episodes per cell (default: 60)")
    p.add_argument("--points", type=positive_int, default=2,
                   help="undecided steps per episode (default: 2; an episode's pairs share its label)")
    p.add_argument("--resamples", type=positive_int, default=12,
                   help="fresh-noise finishes from each step (default: 12)")
    p.add_argument("--no-noise-memory", action="store_true",
                   help="finishes forget the AR(1) noise state after the saved step's action (what the "
                        "simulator's state and the action alone decide); use its own --out")
    p.add_argument("--cache", default=".cache/harness", help="the harness cache holding the cells' predictors "
                                                             "(default: .cache/harness)")
    p.add_argument("--out", default=DEFAULT_OUT, help=f"folder for one JSON per cell; the table goes to "
                                                      f"FOLDER.md (default: {DEFAULT_OUT})")
    p.add_argument("--fresh", action="store_true", help="measure cells that have a result already")
    add_jobs(p)
    add_json(p)
    p.set_defaults(func=cmd_rq1_ceiling)
