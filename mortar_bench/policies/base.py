"""The policy seam: repairers and harness treat every controller as a black box."""
from __future__ import annotations

from typing import Callable

import numpy as np

from mortar_bench.tasks import UnknownNameError
from mortar_bench.tasks.spec import TaskSpec

Policy = Callable[[np.ndarray], np.ndarray]

POLICY_KINDS = ("scripted", "random", "zoo:ppo", "zoo:trpo")


#: mixed into the random policy's seeds, so its draws never repeat the environment's
#: reset draws for the same seed (both would otherwise be PCG64 seeded with that number)
RANDOM_POLICY_STREAM = 0x5EED


def reset_policy(policy: Policy, seed: int) -> None:
    """Start ``policy``'s episode with ``seed`` if it has episode state (``reset(seed)``),
    so that episode ``seed`` replays alone, whatever ran before it."""
    reset = getattr(policy, "reset", None)
    if callable(reset):
        reset(seed)


class RandomPolicy:
    """Uniform actions in [-1, 1]^n (the vacuity check), re-seeded by every episode's seed
    through :meth:`reset`; ``seed`` seeds the draws made before any reset."""

    def __init__(self, action_dim: int, seed: int | None = None) -> None:
        self.action_dim = action_dim
        self.reset(seed)

    def reset(self, seed: int | None) -> None:
        self.rng = np.random.default_rng(None if seed is None else [RANDOM_POLICY_STREAM, seed])

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, self.action_dim).astype(np.float32)


def check_policy_kind(kind: str) -> None:
    if kind not in POLICY_KINDS:
        raise UnknownNameError(f"unknown policy {kind!r}; choose one of: {', '.join(POLICY_KINDS)}")


def make_policy(kind: str, task: TaskSpec, seed: int | None = None, backend: str = "mujoco") -> Policy:
    """``scripted``, ``random`` (seeded), or ``zoo:ALGO``, the zoo's policy for ``backend``."""
    check_policy_kind(kind)
    if kind == "scripted":
        from mortar_bench.policies.scripted import ScriptedController

        return ScriptedController(task)
    if kind == "random":
        return RandomPolicy(task.action_dim, seed)
    from mortar_bench.policies.zoo import load_zoo_policy

    return load_zoo_policy(backend, task.name, kind.split(":", 1)[1])
