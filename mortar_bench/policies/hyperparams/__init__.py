"""Versioned training hyper-parameters, one TOML file per algorithm (rl-zoo style)."""
from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

from mortar_bench.io import InputFileError, read_toml
from mortar_bench.tasks import UnknownNameError, get_task

ALGOS = ("ppo", "trpo")
FOLDER = Path(__file__).parent


def _merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for key, value in override.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def check_algo(algo: str) -> None:
    if algo not in ALGOS:
        raise UnknownNameError(f"unknown algorithm {algo!r}; choose one of: {', '.join(ALGOS)}")


def hyperparameters(algo: str, task: str) -> dict[str, Any]:
    """The task's table merged over the algorithm's defaults, with ``file`` and ``version``."""
    check_algo(algo)
    get_task(task)
    path = FOLDER / f"{algo}.toml"
    expected = f"the {algo.upper()} hyper-parameter file: a [defaults] table and one [TASK] table per task"
    remedy = "Restore it from the repository (git checkout)"
    table = read_toml(path, expected, remedy)
    for name in ("defaults", task):
        if not isinstance(table.get(name), dict):
            raise InputFileError(path, f"has no [{name}] table", expected, remedy)
    merged = _merge(table["defaults"], table[task])
    return {**merged, "algo": algo, "task": task, "file": f"mortar_bench/policies/hyperparams/{path.name}"}
