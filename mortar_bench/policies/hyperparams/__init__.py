"""Versioned training hyper-parameters, one TOML file per algorithm (rl-zoo style)."""
from __future__ import annotations

import copy
import tomllib
from pathlib import Path
from typing import Any

from mortar_bench.tasks import UnknownNameError, get_task

ALGOS = ("ppo", "trpo")
FOLDER = Path(__file__).parent


def _merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for key, value in override.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def hyperparameters(algo: str, task: str) -> dict[str, Any]:
    """The task's table merged over the algorithm's defaults, with ``file`` and ``version``."""
    if algo not in ALGOS:
        raise UnknownNameError(f"unknown algorithm {algo!r}; choose one of: {', '.join(ALGOS)}")
    get_task(task)
    path = FOLDER / f"{algo}.toml"
    table = tomllib.loads(path.read_text())
    if task not in table:
        raise KeyError(f"{path.name} has no [{task}] table")
    merged = _merge(table["defaults"], table[task])
    return {**merged, "algo": algo, "task": task, "file": f"mortar_bench/policies/hyperparams/{path.name}"}
