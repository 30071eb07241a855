"""The RQ1 experiment: noisy datasets and predictors for every task × policy of a backend,
one pair of JSON summaries per cell (``results/rq1/``), rendered by :mod:`mortar_bench.report.rq1`.
The harness's cells record the same predictor metrics for every cell they evaluate."""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Sequence

from mortar_bench.io import write_atomic
from mortar_bench.report.rq1 import collection_summary, fit_summary, read_result, stem


def _has_baselines(fitted: dict) -> bool:
    """Every spec of a ``*_fit.json`` was skipped or fitted by a version that records the
    baseline diagnostics (``rq1``: null where the task has none, absent before they existed)."""
    return all("skipped" in m or "rq1" in m for m in fitted["specs"].values())


def run_rq1(backend: str, tasks: Sequence[str], policies: Sequence[str], trajectories: int, jobs: int,
            folder: Path, datasets: Path = Path(".cache/datasets"), predictors: Path = Path(".cache/predictors"),
            force: bool = False, progress: bool = False) -> list[str]:
    """``collect --noise auto`` and ``fit`` for every task x policy, one JSON pair per cell.

    A cell whose two JSON files exist is skipped unless ``force`` (an interrupted grid resumes
    where it stopped), unless they came from a zoo policy that has since been re-trained, or
    unless a spec's fit predates the trivial baselines and undecided pairs (``rq1``), which
    the table would show as "–". A
    zoo policy the zoo does not have is skipped with a message: the grid uses zoo policies
    *where they exist*. Returns the stems written.
    """
    from mortar_bench.mortar import FitError, fit
    from mortar_bench.mortar.collect import collect
    from mortar_bench.policies.zoo import PolicyFileError, policy_id

    written = []
    for task in tasks:
        for policy in policies:
            name = stem(backend, task, policy)
            collected, fitted = folder / f"{name}_collect.json", folder / f"{name}_fit.json"
            try:
                current = policy_id(backend, task, policy)
            except PolicyFileError as err:
                print(f"rq1: skipping {name}: {err}", file=sys.stderr)
                continue
            if not force and fitted.exists() and collected.exists() and \
                    read_result(collected, "collect").get("policy_id") in (None, current) and \
                    _has_baselines(read_result(fitted, "fit")):
                print(f"rq1: {name} done already (--force to redo)", file=sys.stderr)
                continue
            print(f"rq1: {name}: collecting {trajectories} trajectories", file=sys.stderr)
            dataset = collect(backend, task, policy, trajectories, "auto", jobs=jobs, progress=progress)
            path = dataset.save(datasets / f"{backend}_{task}_{policy.replace(':', '-')}.npz")
            write_atomic(collected, json.dumps(collection_summary(dataset, path)))
            specs = {}
            for spec in dataset.scores:
                try:
                    trained = fit(dataset, spec, progress=progress)
                except FitError as err:  # a degenerate cell is a finding, not a crash
                    print(f"rq1: {name} {spec}: skipped: {err}", file=sys.stderr)
                    specs[spec] = {"skipped": str(err)}
                    continue
                specs[spec] = fit_summary(trained, trained.save(predictors / f"{path.stem}_{spec}.pt"))
            write_atomic(fitted, json.dumps({"dataset": str(path), "specs": specs}))
            written.append(name)
    return written
