"""Where an env.step's time goes: the physics engine's own calls timed inside real episodes,
and each Python stage of the step around them.

``make bench`` compares env.step with raw physics stepped from the reset state; this profile
says what the difference is made of. Every stage is timed by wrapping it (a perf_counter pair
per call, about 0.1 µs, subtracted from nothing: the figures include it), so the parts add up
to the step. Usage::

    python -m mortar_bench.step_profile [--backends mujoco,pybullet] [--episodes 3] [--out FILE.md]
"""
from __future__ import annotations

import argparse
import importlib
import time
from collections import defaultdict
from contextlib import contextmanager
from typing import Any, Callable, Iterator

import numpy as np

import mortar_bench
from mortar_bench.io import write_atomic
from mortar_bench.tasks import TASKS

#: the engine calls each adapter makes per control period: (its module, the engine module's
#: name there, the calls)
PHYSICS_CALLS = {
    "mujoco": ("mortar_bench.backends.mujoco.backend", "mujoco", ("mj_step", "mj_step1", "mj_step2")),
    "pybullet": ("mortar_bench.backends.pybullet.backend", "pb", ("stepSimulation",)),
}
STAGES = ("physics", "backend.apply", "backend.advance (rest)", "backend.read", "task.signals",
          "STL monitors", "task.observe", "task.reward", "env.step (rest)")


class _Timed:
    """A stand-in for ``target`` whose callables named in ``names`` add their time to
    ``totals[stage]``; every other attribute is the target's."""

    def __init__(self, target: Any, names: dict[str, str], totals: dict[str, float]) -> None:
        self._target = target
        for attr, stage in names.items():
            setattr(self, attr, self._timer(getattr(target, attr), stage, totals))

    @staticmethod
    def _timer(call: Callable[..., Any], stage: str, totals: dict[str, float]) -> Callable[..., Any]:
        clock = time.perf_counter

        def timed(*args, **kwargs):
            start = clock()
            try:
                return call(*args, **kwargs)
            finally:
                totals[stage] += clock() - start
        return timed

    def __getattr__(self, attr: str) -> Any:
        return getattr(self._target, attr)


@contextmanager
def _timed_physics(backend: str, totals: dict[str, float]) -> Iterator[None]:
    """Replace the adapter's engine calls, in its own module, by timed ones."""
    module_name, holder_name, calls = PHYSICS_CALLS[backend]
    module = importlib.import_module(module_name)
    holder = getattr(module, holder_name)
    setattr(module, holder_name, _Timed(holder, dict.fromkeys(calls, "physics"), totals))
    try:
        yield
    finally:
        setattr(module, holder_name, holder)


def profile_task(backend: str, task: str, episodes: int = 3) -> dict[str, float]:
    """Mean µs per env.step of every stage, hold action, seeds 0.. (one warm-up episode)."""
    env = mortar_bench.make(task, backend=backend)
    hold = np.zeros(3, np.float32)
    totals: dict[str, float] = defaultdict(float)
    env.reset(seed=0)
    for _ in range(env.task.horizon):
        env.step(hold)
    env.backend = _Timed(env.backend, {"apply": "backend.apply", "advance": "backend.advance", "read": "backend.read"},
                         totals)
    env.task = _Timed(env.task, {"signals": "task.signals", "observe": "task.observe", "reward": "task.reward"}, totals)
    env._monitors = [_Timed(m, {"update": "STL monitors"}, totals) for m in env._monitors]
    steps, wall, sums = 0, 0.0, defaultdict(float)
    with _timed_physics(backend, totals):
        for episode in range(episodes):
            env.reset(seed=episode)
            before = dict(totals)  # the reset's own calls are not a step's
            start = time.perf_counter()
            for _ in range(env.task.horizon):
                env.step(hold)
            wall += time.perf_counter() - start
            steps += env.task.horizon
            for stage, seconds in totals.items():
                sums[stage] += seconds - before.get(stage, 0.0)
    env.close()
    parts = {stage: seconds / steps * 1e6 for stage, seconds in sums.items()}
    parts["backend.advance (rest)"] = parts.pop("backend.advance", 0.0) - parts.get("physics", 0.0)
    step_us = wall / steps * 1e6
    parts["env.step (rest)"] = step_us - sum(parts.values())
    parts["step"] = step_us
    return parts


def profile_table(rows: dict[tuple[str, str], dict[str, float]]) -> str:
    header = "| backend | task | step µs | physics µs | Python µs (share) | " + " | ".join(STAGES[1:]) + " |"
    lines = [header, "|" + "---|" * (5 + len(STAGES) - 1)]
    for (backend, task), p in rows.items():
        python = p["step"] - p.get("physics", 0.0)
        cells = " | ".join(f"{p.get(s, 0.0):.1f}" for s in STAGES[1:])
        lines.append(f"| {backend} | {task} | {p['step']:.0f} | {p.get('physics', 0.0):.0f} | "
                     f"{python:.0f} ({python / p['step']:.0%}) | {cells} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m mortar_bench.step_profile", description=__doc__.split("\n\n")[0])
    parser.add_argument("--backends", default=",".join(PHYSICS_CALLS),
                        help=f"comma-separated, of: {', '.join(PHYSICS_CALLS)} (default: all)")
    parser.add_argument("--tasks", default=",".join(TASKS), help="comma-separated tasks (default: all)")
    parser.add_argument("--episodes", type=int, default=3, help="timed episodes per task (default: 3)")
    parser.add_argument("--out", help="write the Markdown table here (default: print it)")
    args = parser.parse_args(argv)
    backends = [b for b in args.backends.split(",") if b]
    unknown = [b for b in backends if b not in PHYSICS_CALLS]
    if unknown:
        parser.error(f"no physics call known for backend(s) {', '.join(unknown)}; choose from: {', '.join(PHYSICS_CALLS)}")
    rows = {(b, t): profile_task(b, t, args.episodes) for b in backends for t in args.tasks.split(",")}
    table = profile_table(rows)
    if args.out:
        write_atomic(args.out, "# Where an env.step's time goes\n\nMean µs per step over "
                     f"{args.episodes} episodes of the hold action, one core (`python -m mortar_bench.step_profile`).\n\n"
                     + table)
    else:
        print(table, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
