"""RQ1 table (predictor quality) from the JSON that ``collect --json`` and ``fit --json`` print;
the runner that makes those files is :mod:`mortar_bench.harness.rq1`."""
from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from mortar_bench.io import read_json, write_atomic
from mortar_bench.tasks import TASKS

#: TASKS.md: the paper's predictors over its five tasks and two policies (ranges)
PAPER_RQ1 = "accuracy 0.83–0.94, F1 0.80–0.94, AUC 0.88–0.98"


def collection_summary(dataset, path: Path) -> dict[str, Any]:
    """What ``collect --json`` prints and ``*_collect.json`` holds."""
    return {"dataset": str(path), "policy_id": dataset.meta.get("policy_id"), "sigma": dataset.meta["sigma"],
            "noise_search": dataset.meta["noise_search"],
            "dropped_sim_errors": dataset.meta["dropped_sim_errors"], **dataset.summary(),
            **({"branch_labels": dataset.meta["branch_labels"]} if "branch_labels" in dataset.meta else {})}


def fit_summary(trained, path: Path) -> dict[str, Any]:
    """One spec's entry in what ``fit --json`` prints and ``*_fit.json`` holds."""
    return {"predictor": str(path), **trained.meta["test_metrics"], "epochs": trained.meta["epochs"],
            "psi_max": trained.meta["psi_max"], "rq1": trained.meta.get("rq1")}


def stem(backend: str, task: str, policy: str) -> str:
    return f"{backend}_{task}" if policy == "scripted" else f"{backend}_{task}_{policy.replace(':', '-')}"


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


def rq1_baseline_lines(diag: dict[str, Any]) -> str:
    """What ``fit`` prints below its table: the model beside the trivial baselines."""
    names = (("majority", "majority"), ("sign_of_running", "sign"), ("state_only", "M(s)"), ("model", "M(s,a)"))
    all_pairs = ", ".join(f"{label} {diag['all'][k]['accuracy']:.3f}/{diag['all'][k]['roc_auc']:.3f}" for k, label in names)
    text = f"accuracy/AUC {all_pairs}"
    if diag["undecided"]:
        text += (f"; undecided pairs {diag['undecided_fraction']:.0%}, AUC "
                 + ", ".join(f"{label} {diag['undecided'][k]['roc_auc']:.3f}" for k, label in names[1:]))
    step = diag["bim_step"]
    if step["unsafe_predicted_pairs"]:
        text += f"; one BIM step moves M by {step['step_to_spread']:.3f} of its std, crossing ψ_thres {step['step_crosses_threshold']:.0%}"
    return text + (" (degenerate: minority class under 5 %)" if diag["degenerate"] else "")


#: the model and, on the same test pairs, the trivial predictors it must beat
RQ1_PREDICTORS = (("majority", "majority"), ("sign_of_running", "sign"), ("state_only", "M(s)"), ("model", "M(s,a)"))
_NAMES = " / ".join(label for _, label in RQ1_PREDICTORS)
DIAGNOSTIC_HEADER = (f"accuracy {_NAMES}", f"AUC {_NAMES}", "undecided pairs", f"undecided AUC {_NAMES}",
                     "BIM step / spread (crosses ψ_thres)")
DIAGNOSTIC_NOTE = (
    "Baselines on the same test pairs: *majority* predicts the training split's majority class; *sign* says "
    "safe iff the spec's running robustness (the observation's last entries) is positive; *M(s)* is a model of "
    "the same size on the state alone, so M(s,a) − M(s) is what the action adds. *Undecided* pairs are those "
    "whose label the running robustness does not fix yet (◇ not yet met; □ not yet broken inside its window). "
    "*BIM step / spread*: the mean change of M by one BIM step (ε = 0.1) on pairs M predicts unsafe, over the "
    "std of M; in brackets the share of those steps that cross ψ_thres = 0.")
#: issue target: undecided-pair AUC of M(s, a)
UNDECIDED_AUC_GOAL = 0.90


def diagnostic_columns(diag: dict[str, Any] | None, metrics: dict[str, Any]) -> list[str]:
    """The :data:`DIAGNOSTIC_HEADER` columns of one fit; a fit made before the baselines
    existed shows the model's own accuracy and AUC beside dashes."""
    if not diag:
        return [f"– / – / – / {metrics['accuracy']:.2f}", f"– / – / – / {metrics['roc_auc']:.2f}", "–", "–", "–"]

    def quadruple(part: str, key: str) -> str:
        return " / ".join(f"{diag[part][k][key]:.2f}" if k in diag[part] else "–" for k, _ in RQ1_PREDICTORS)

    step = diag["bim_step"]
    bim = (f"{step['step_to_spread']:.3f} ({step['step_crosses_threshold']:.2f})" if step["unsafe_predicted_pairs"]
           else "no unsafe prediction")
    return [quadruple("all", "accuracy"), quadruple("all", "roc_auc"), f"{diag['undecided_fraction']:.2f}",
            quadruple("undecided", "roc_auc") if diag["undecided"] else "–", bim]


class DiagnosticSummary:
    """Means over fits, degenerate ones (minority class under 5 %) left out, and how many
    fits meet the RQ1 goals: M(s, a) above every trivial baseline, undecided AUC ≥ 0.90."""

    def __init__(self) -> None:
        self.values: dict[str, list[float]] = defaultdict(list)
        self.degenerate = self.counted = self.beats_baselines = self.undecided_goal = self.undecided_counted = 0

    def add(self, diag: dict[str, Any] | None) -> None:
        if not diag:
            return
        if diag["degenerate"]:
            self.degenerate += 1
            return
        self.counted += 1
        everything = diag["all"]
        for k, label in RQ1_PREDICTORS:
            self.values[f"accuracy {label}"].append(everything[k]["accuracy"])
            self.values[f"AUC {label}"].append(everything[k]["roc_auc"])
            if diag["undecided"]:
                self.values[f"undecided AUC {label}"].append(diag["undecided"][k]["roc_auc"])
        model = everything["model"]
        self.beats_baselines += all(model["accuracy"] > everything[k]["accuracy"] and model["roc_auc"] > everything[k]["roc_auc"]
                                    for k in ("majority", "sign_of_running"))
        if diag["undecided"]:
            self.undecided_counted += 1
            self.undecided_goal += diag["undecided"]["model"]["roc_auc"] >= UNDECIDED_AUC_GOAL

    def text(self, what: str = "fits") -> str:
        if not self.counted:
            return ""
        means = "; ".join(f"{key} {np.nanmean(v):.3f}" for key, v in self.values.items())
        return (f"Means over {self.counted} {what} ({self.degenerate} degenerate, with a minority class under 5 % of the "
                f"test pairs, left out): {means}. M(s,a) beats both the majority class and the sign rule, in accuracy "
                f"and in AUC, on {self.beats_baselines} of {self.counted}; its undecided-pair AUC reaches "
                f"{UNDECIDED_AUC_GOAL:.2f} on {self.undecided_goal} of {self.undecided_counted}.")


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
        "| backend | task | policy | spec | trajectories | σ | noisy success | F1 | MSE | unsafe → safe | "
        + " | ".join(DIAGNOSTIC_HEADER) + " |",
        "|" + "---|" * (10 + len(DIAGNOSTIC_HEADER)),
    ]
    summary = DiagnosticSummary()
    for _, backend, task, policy, spec, c, m in rows:
        if "skipped" in m:
            lines.append(f"| {backend} | {task} | {policy} | {spec} | {c['trajectories']} | {c['sigma']:.3g} | "
                         f"{c[spec]['success_rate']:.2f} | skipped: {m['skipped']} |" + "|" * (2 + len(DIAGNOSTIC_HEADER)))
            continue
        diag = m.get("rq1")
        flag = " (degenerate)" if diag and diag["degenerate"] else ""
        summary.add(diag)
        lines.append(
            f"| {backend} | {task} | {policy} | {spec}{flag} | {c['trajectories']} | {c['sigma']:.3g} | "
            f"{c[spec]['success_rate']:.2f} | {m['f1']:.3f} | {m['mse']:.2e} | {m['unsafe_predicted_safe']:.3f} | "
            + " | ".join(diagnostic_columns(diag, m)) + " |"
        )
    return "\n".join(lines + ["", DIAGNOSTIC_NOTE, "", summary.text()]) + "\n"
