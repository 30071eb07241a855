"""mortar-bench: runtime action repair of robot-manipulation controllers across simulators."""
from __future__ import annotations

from typing import Any

__version__ = "0.1.0"


def make(task: str, backend: str = "mujoco", spec: str = "standard", **options: Any):
    """A :class:`~mortar_bench.env.MortarEnv` for ``task`` on ``backend``, without wrappers."""
    from mortar_bench.env import MortarEnv

    return MortarEnv(task, backend=backend, spec=spec, **options)


def _register_gymnasium_ids() -> None:
    import gymnasium

    from mortar_bench.tasks import TASKS

    for task in TASKS.values():
        env_id = f"mortar_bench/{task.env_id}"
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id, entry_point="mortar_bench.env:MortarEnv", kwargs={"task": task.name},
                max_episode_steps=task.horizon,
            )


_register_gymnasium_ids()

__all__ = ["__version__", "make"]
