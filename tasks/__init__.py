"""The five Franka Panda tasks, defined once and realised by every backend."""
from __future__ import annotations

from mortar_bench.tasks import ball_balance, ball_catch, cube_stack, peg_in_hole, point_reach
from mortar_bench.tasks.spec import TaskSpec

TASKS: dict[str, TaskSpec] = {
    m.TASK.name: m.TASK for m in (point_reach, cube_stack, peg_in_hole, ball_balance, ball_catch)
}


class UnknownNameError(ValueError):
    """A task, backend or spec name that does not exist; the message lists the choices."""


def get_task(name: str) -> TaskSpec:
    try:
        return TASKS[name]
    except KeyError:
        raise UnknownNameError(f"unknown task {name!r}; choose one of: {', '.join(TASKS)}") from None


__all__ = ["TASKS", "TaskSpec", "UnknownNameError", "get_task"]
