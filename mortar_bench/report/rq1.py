"""RQ1 table (predictor quality) from the JSON that ``collect --json`` and ``fit --json`` print."""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any, Sequence

from mortar_bench.io import read_json, write_atomic
from mortar_bench.tasks import TASKS

#: TASKS.md: the paper's predictors over its five tasks and two policies (ranges)
PAPER_RQ1 = "accuracy 0.83–0.94, F1 0.80–0.94, AUC 0.88–0.98"


def collection_summary(dataset, path: Path) -> dict[str, Any]:
    """What ``collect --json`` prints and ``*_collect.json`` holds."""
    return {"dataset": str(path), "policy_id": dataset.meta.get("policy_id"), "sigma": dataset.meta["sigma"],
            "noise_search": dataset.meta["noise_search"],
            "dropped_sim_errors": dataset.meta["dropped_sim_errors"], **dataset.summary()}


def fit_summary(trained, path: Path) -> dict[str, Any]:
    """One spec's entry in what ``fit --json`` prints and ``*_fit.json`` holds."""
    return {"predictor": str(path), **trained.meta["test_metrics"], "epochs": trained.meta["epochs"],
            "psi_max": trained.meta["psi_max"]}


def stem(backend: str, task: str, policy: str) -> str:
    return f"{backend}_{task}" if policy == "scripted" else f"{backend}_{task}_{policy.replace(':', '-')}"


def run_rq1(backend: str, tasks: Sequence[str], policies: Sequence[str], trajectories: int, jobs: int,
            folder: Path, datasets: Path = Path(".cache/datasets"), predictors: Path = Path(".cache/predictors"),
            force: bool = False, progress: bool = False) -> list[str]:
    """``collect --noise auto`` and ``fit`` for every task x policy, one JSON pair per cell.

    A cell whose two JSON files exist is skipped unless ``force`` (an interrupted grid resumes
    where it stopped) or unless they came from a zoo policy that has since been re-trained. A
    zoo policy the zoo does not have is skipped with a message: the grid uses zoo policies
    *where they exist*. Returns the stems written.
    """
    from mortar_bench.mortar import LabelBalanceError, fit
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
                    read_result(collected, "collect").get("policy_id") in (None, current):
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
                except LabelBalanceError as err:  # a degenerate cell is a finding, not a crash
                    print(f"rq1: {name} {spec}: skipped: {err}", file=sys.stderr)
                    specs[spec] = {"skipped": str(err)}
                    continue
                specs[spec] = fit_summary(trained, trained.save(predictors / f"{path.stem}_{spec}.pt"))
            write_atomic(fitted, json.dumps({"dataset": str(path), "specs": specs}))
            written.append(name)
    return written


def read_result(path: Path, kind: str) -> dict[str, Any]:
    """A ``*_collect.json`` or ``*_fit.json`` cell file, checked for the keys the table reads."""
    keys = ("trajectories", "sigma") if kind == "collect" else ("specs",)
    return read_json(path, f"the JSON that `mortar-bench {kind} --json` prints", "Make it with: mortar-bench rq1",
                     keys=keys)


def _parse_stem(stem: str) -> tuple[str, str, str]:
    """``BACKEND_TASK`` (scripted controller) or ``BACKEND_TASK_POLICY`` -> the three names."""
    for task in TASKS:
        backend, found, policy = stem.partition(f"_{task}")
        if found and (policy == "" or policy.startswith("_")):
            return backend, task, policy.lstrip("_") or "scripted"
    raise ValueError(f"cannot read backend and task from the file name {stem!r}")


def render_rq1(folder: Path) -> str:
    """``folder`` holds ``STEM_collect.json`` and ``STEM_fit.json`` pairs, where STEM is
    ``BACKEND_TASK`` for the scripted controller or ``BACKEND_TASK_POLICY`` otherwise."""
    rows = []
    for fit_path in sorted(folder.glob("*_fit.json")):
        stem = fit_path.name[: -len("_fit.json")]
        backend, task, policy = _parse_stem(stem)
        collected = read_result(folder / f"{stem}_collect.json", "collect")
        for spec, m in read_result(fit_path, "fit")["specs"].items():
            rows.append((list(TASKS).index(task), backend, task, policy, spec, collected, m))
    rows.sort(key=lambda r: (r[1], r[0], r[3], r[4]))
    lines = [
        "# RQ1: predictor quality",
        "",
        "Generated by `mortar-bench rq1-report` from the JSON of `mortar-bench collect --json` and "
        "`mortar-bench fit --json` (`mortar-bench rq1`, `make rq1`). Metrics on the test split (20 % of trajectories), "
        "unsafe as the positive class, ψ_thres = 0.",
        "",
        f"Paper (Isaac Sim, trained PPO/TRPO policies): {PAPER_RQ1}.",
        "",
        "| backend | task | policy | spec | trajectories | σ | noisy success | accuracy | F1 | ROC-AUC | MSE | unsafe → safe |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for _, backend, task, policy, spec, c, m in rows:
        if "skipped" in m:
            lines.append(f"| {backend} | {task} | {policy} | {spec} | {c['trajectories']} | {c['sigma']:.3g} | "
                         f"{c[spec]['success_rate']:.2f} | skipped: {m['skipped']} |||||")
            continue
        lines.append(
            f"| {backend} | {task} | {policy} | {spec} | {c['trajectories']} | {c['sigma']:.3g} | {c[spec]['success_rate']:.2f} | "
            f"{m['accuracy']:.3f} | {m['f1']:.3f} | {m['roc_auc']:.3f} | {m['mse']:.2e} | {m['unsafe_predicted_safe']:.3f} |"
        )
    return "\n".join(lines) + "\n"
