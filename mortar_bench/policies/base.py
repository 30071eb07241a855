"""The policy seam: repairers and harness treat every controller as a black box."""
from __future__ import annotations

from typing import Callable

import numpy as np

from mortar_bench.tasks import UnknownNameError
from mortar_bench.tasks.spec import TaskSpec

Policy = Callable[[np.ndarray], np.ndarray]

POLICY_KINDS = ("scripted", "random")


class RandomPolicy:
    """Uniform actions in [-1, 1]^n from its own seeded generator (the vacuity check)."""

    def __init__(self, action_dim: int, seed: int | None = None) -> None:
        self.action_dim = action_dim
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, self.action_dim).astype(np.float32)


def check_policy_kind(kind: str) -> None:
    if kind not in POLICY_KINDS:
        raise UnknownNameError(f"unknown policy {kind!r}; choose one of: {', '.join(POLICY_KINDS)}")


def make_policy(kind: str, task: TaskSpec, seed: int | None = None) -> Policy:
    from mortar_bench.policies.scripted import ScriptedController

    check_policy_kind(kind)
    if kind == "scripted":
        return ScriptedController(task)
    return RandomPolicy(task.action_dim, seed)
