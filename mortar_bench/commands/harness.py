"""``run`` and ``report``: the comparison of methods, and the report made from its files."""
from __future__ import annotations

import argparse
import json
import sys
from itertools import product
from pathlib import Path

from mortar_bench.commands.common import UsageError, add_jobs, add_json, csv_list

# A user's own cells go to a git-ignored folder: results/cells holds the committed grid, which
# `make grid` writes explicitly, and a quick demo cell there would be pooled into its report.
DEFAULT_OUT = "runs/cells"
COMMITTED_CELLS = "results/cells"


def cell_configs(args: argparse.Namespace) -> list:
    """Every cell the arguments name, validated before any work starts."""
    from mortar_bench.harness import CellConfig
    from mortar_bench.tasks import get_task

    configs = []
    for backend, task_name, policy, fault in product(args.backends, args.tasks, args.policies, args.faults):
        task = get_task(task_name)
        specs = list(task.specs) if args.spec == "all" else [args.spec]
        for spec, seed in product(specs, range(args.seed, args.seed + args.seeds)):
            config = CellConfig(backend, task_name, policy, spec, seed, fault, tuple(args.methods), args.profile)
            config.validate()
            configs.append(config)
    return configs


def run_configs(configs: list, out: Path, jobs: int, fresh: bool, progress: bool,
                cache_dir: str | Path = ".cache/harness") -> tuple[list[dict], dict[str, str]]:
    """Run what is not finished yet, one cell after another (each cell uses the pool): the
    stored cells, and the reason of each run that failed (a failed extension of a finished
    cell keeps that cell's file as it was, but is a failure all the same)."""
    from mortar_bench.harness import Cache, run_cell
    from mortar_bench.harness.results import covers, read_cell, stored, write_cell

    cache = Cache(cache_dir, fresh=fresh)
    cells, failures = [], {}
    for config in configs:
        done = None if fresh else stored(out, config)
        if not covers(done, config):
            if progress:
                print(f"cell {config.cell_id}", file=sys.stderr)
            result = run_cell(config, cache, jobs, progress, done)
            if result.status != "done":
                failures[config.cell_id] = result.reason
            done = read_cell(write_cell(out, result, done))
        cells.append(done)
    return cells, failures


def cmd_run(args: argparse.Namespace) -> int:
    from mortar_bench.report.cells import comparison_table, pooled, timing_table

    args.backends, args.tasks, args.policies, args.faults = [args.backend], [args.task], args.policy, [args.fault]
    configs = cell_configs(args)
    progress = sys.stderr.isatty()
    cells, failed = run_configs(configs, Path(args.out), args.jobs, args.fresh, progress, args.cache)
    groups = pooled(cells)
    if args.json:
        print(json.dumps({"cells": [c["cell_id"] for c in cells], "failed": failed,
                          "table": comparison_table(groups, args.methods) if groups else None}))
        return 1 if failed else 0
    if groups:
        print(comparison_table(groups, args.methods))
        print(timing_table(groups, args.methods))
        print("Success rate [95 % Wilson interval]; best of a row in bold; \"vs Ori\": episodes gained (+) and "
              "lost (−) against the original policy on the same seeds, exact McNemar p (* below 0.05).")
    for cell_id, reason in failed.items():
        print(f"cell {cell_id} failed: {reason}", file=sys.stderr)
    print(f"cell files in {args.out}/ (mortar-bench report {args.out} writes the full report)")
    return 1 if failed else 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from mortar_bench.harness.sweep import EXECUTORS, sweep
    from mortar_bench.tasks import TASKS

    if args.executor not in EXECUTORS:
        raise UsageError(f"unknown executor {args.executor!r}; choose one of: {', '.join(EXECUTORS)}")
    if not args.heartbeat >= 0:  # NaN too
        raise UsageError(f"--heartbeat {args.heartbeat:g}: give seconds between heartbeats, or 0 for none")
    args.tasks = list(TASKS) if args.tasks == ["all"] else args.tasks
    args.policies = [p if p == "scripted" or p.startswith("zoo:") else f"zoo:{p}" for p in args.algos]
    configs = cell_configs(args)
    terminal = sys.stderr.isatty()
    summary = sweep(configs, Path(args.out), args.executor, args.jobs, args.address, cache_dir=args.cache,
                    fresh=args.fresh, progress=terminal, heartbeat=args.heartbeat,
                    log=None if terminal else lambda line: print(line, file=sys.stderr, flush=True))
    if args.json:
        print(json.dumps({"cells": len(configs), **summary.as_dict()}))
    else:
        print(f"{len(configs)} cells: {len(summary.done)} run, {len(summary.skipped)} finished before, "
              f"{len(summary.failed)} failed, {len(summary.lost)} lost, {summary.seconds / 60:.1f} min")
        for cell_id, reason in summary.failed.items():
            print(f"  failed {cell_id}: {reason}")
        if summary.lost:
            print(f"  {len(summary.lost)} cells lost with their worker; rerun the same command to finish them")
    return 1 if summary.failed or summary.lost else 0


def cmd_report(args: argparse.Namespace) -> int:
    from mortar_bench.report.harness import write_report

    folder = Path(args.folder)
    if not folder.is_dir() or not any(folder.glob("*.json")):
        raise UsageError(f"no cell files in {folder}/; make them with `mortar-bench run` or `mortar-bench sweep`")
    written = write_report(folder, Path(args.out) if args.out else folder.parent)
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def add_cell_arguments(p: argparse.ArgumentParser, seeds: int) -> None:
    from mortar_bench.harness.cell import DEFAULT_METHODS
    from mortar_bench.harness.faults import FAULTS
    from mortar_bench.harness.profiles import PROFILES

    p.add_argument("--spec", default="all", help="standard, strict or all (default: all the task has)")
    p.add_argument("--methods", type=csv_list, default=list(DEFAULT_METHODS),
                   help=f"comma-separated repairers, 'none' first (default: {','.join(DEFAULT_METHODS)}; "
                        "see `mortar-bench list`)")
    p.add_argument("--seeds", type=int, default=seeds, help=f"pipeline seeds per cell (default: {seeds})")
    p.add_argument("--seed", type=int, default=0, help="first pipeline seed (default: 0)")
    p.add_argument("--profile", default="quick", help=f"one of: {', '.join(PROFILES)} (default: quick)")
    p.add_argument("--fresh", action="store_true", help="ignore cached datasets, models and finished cells")
    p.add_argument("--out", default=DEFAULT_OUT, help=f"folder for the cell files (default: {DEFAULT_OUT}, git-ignored)")
    p.add_argument("--cache", default=".cache/harness", help="folder of the content-keyed cache (default: .cache/harness)")
    add_jobs(p)
    add_json(p)
    p.epilog = "faults: " + "; ".join(f"{f.name} ({f.description})" for f in FAULTS.values())


def register(sub) -> None:
    from mortar_bench.harness.faults import FAULTS

    p = sub.add_parser("run", help="compare the original policy, SafeExp and MORTAR on one backend and task",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--backend", default="pybullet", help="simulator backend (default: pybullet)")
    p.add_argument("--task", required=True, help="the task (see `mortar-bench list`)")
    p.add_argument("--policy", type=csv_list, default=["zoo:ppo"],
                   help="comma-separated: zoo:ppo, zoo:trpo, scripted (default: zoo:ppo)")
    p.add_argument("--fault", default="none", help=f"one of: {', '.join(FAULTS)}, optionally NAME:key=value,... "
                                                   "(default: none, the paper's RQ2)")
    add_cell_arguments(p, seeds=1)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("sweep", help="many cells on a local process pool or a Ray cluster (resumable)",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--backends", type=csv_list, default=["mujoco", "pybullet"], help="comma-separated (default: mujoco,pybullet)")
    p.add_argument("--tasks", type=csv_list, default=["all"], help="comma-separated tasks, or all (default: all)")
    p.add_argument("--algos", type=csv_list, default=["ppo", "trpo"],
                   help="comma-separated zoo algorithms (ppo, trpo) or scripted (default: ppo,trpo)")
    p.add_argument("--faults", type=csv_list, default=["none"], help=f"comma-separated faults: {', '.join(FAULTS)} "
                                                                     "(default: none)")
    p.add_argument("--executor", default="local", help="local (a process pool) or ray (default: local)")
    p.add_argument("--address", default=None, help="Ray cluster address, e.g. auto (default: start a local Ray)")
    p.add_argument("--heartbeat", type=float, default=300.0,
                   help="seconds without a cell ending after which each running cell's progress is said; "
                        "0 for none (default: 300; with --jobs 2 or more, or Ray)")
    add_cell_arguments(p, seeds=3)  # the grid's
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("report", help="results/REPORT.md and its plots from cell files")
    p.add_argument("folder", nargs="?", default=COMMITTED_CELLS,
                   help=f"folder of cell files (default: {COMMITTED_CELLS}, the committed grid)")
    p.add_argument("--out", default=None,
                   help="folder for REPORT.md, cells.csv and plots/ (default: the cell folder's parent, "
                        "e.g. results for results/cells)")
    p.set_defaults(func=cmd_report)
