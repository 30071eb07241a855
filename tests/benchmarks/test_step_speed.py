"""env.step against raw physics for the same control period, both in one run.

Run with ``make bench`` (pytest-benchmark). Targets: MuJoCo >= 1500 control steps/s with
adapter overhead <= 25 % of a step (foundation issue); PyBullet >= 1000 steps/s with
overhead <= 30 % (PyBullet issue); robosuite >= 300 steps/s, against robosuite's own
``step`` (its controller included), overhead <= 25 %. One core, hold action, from the same reset state."""
import copy
import time
from typing import Callable

import numpy as np
import pytest

import mortar_bench
from mortar_bench.tasks import TASKS
from tests.conftest import INSTALLED_BACKENDS

STEPS = 299  # one episode less its last step, so no reset or rtamt inside the timing
ROUNDS = 15
TARGETS = {"mujoco": (1500, 0.25), "pybullet": (1000, 0.30), "robosuite": (300, 0.25)}


def _raw_stepper(env) -> Callable[[], None]:
    """Advance the bare simulator by one control period, as the adapter does internally."""
    if env.backend_name == "mujoco":
        import mujoco

        model, data, n = env.backend.model, copy.copy(env.backend.data), env.backend.substeps
        return lambda: mujoco.mj_step(model, data, nstep=n)
    if env.backend_name == "pybullet":
        import pybullet

        client, n = env.backend.client, env.backend.substeps

        def step():
            for _ in range(n):
                pybullet.stepSimulation(physicsClientId=client)

        return step
    if env.backend_name == "robosuite":  # robosuite's own step, its OSC controller included
        robosuite_env, action = env.backend.env, env.backend._action.copy()
        return lambda: robosuite_env.step(action)
    raise NotImplementedError(f"no raw-physics baseline for backend {env.backend_name!r}")


def _raw_physics_seconds(env, rounds: int) -> float:
    """Median time of ``STEPS`` raw control periods from the reset state."""
    times = []
    for _ in range(rounds):
        env.reset(seed=0)
        step = _raw_stepper(env)
        start = time.perf_counter()
        for _ in range(STEPS):
            step()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


@pytest.mark.parametrize("backend", [b for b in INSTALLED_BACKENDS if b in TARGETS])
@pytest.mark.parametrize("task", list(TASKS))
def test_step_speed_and_overhead(benchmark, backend, task):
    env = mortar_bench.make(task, backend=backend)
    hold = np.zeros(3, np.float32)
    min_rate, max_overhead = TARGETS[backend]

    def episode():
        for _ in range(STEPS):
            env.step(hold)

    def fresh_episode():  # pytest-benchmark reads a setup's return value as arguments
        env.reset(seed=0)

    raw_before = _raw_physics_seconds(env, ROUNDS // 3)
    benchmark.pedantic(episode, setup=fresh_episode, rounds=ROUNDS, iterations=1)
    raw = min(raw_before, _raw_physics_seconds(env, ROUNDS // 3))
    env.close()
    step = benchmark.stats.stats.median / STEPS
    raw_step = raw / STEPS
    overhead = (step - raw_step) / step
    benchmark.extra_info.update(
        backend=backend, task=task, step_us=step * 1e6, raw_physics_us=raw_step * 1e6,
        overhead_fraction=overhead, steps_per_second=1 / step,
    )
    print(f"\n{backend} {task}: step {step * 1e6:.0f} us, raw {raw_step * 1e6:.0f} us, "
          f"overhead {overhead:.0%}, {1 / step:.0f} steps/s")
    assert 1 / step >= min_rate, f"{1 / step:.0f} control steps/s (target >= {min_rate})"
    assert overhead <= max_overhead, (f"adapter overhead {overhead:.0%} of a step: {step * 1e6:.0f} us against "
                                      f"{raw_step * 1e6:.0f} us of raw physics (target <= {max_overhead:.0%})")


# --- repair relative to the step it protects (targets: repaired <= 5 %, monitor-only <= 2 %) ---

REPAIR_SHARE = {"repaired": 0.05, "monitor": 0.02}


@pytest.fixture(scope="module")
def task_predictors():
    """A small predictor of each task's observation size (the cost does not depend on the fit)."""
    from mortar_bench.mortar import fit
    from tests.mortar.synthetic import synthetic_dataset

    return {t.name: fit(synthetic_dataset(trajectories=60, length=20, obs_dim=t.obs_dim), max_epochs=3).fast()
            for t in TASKS.values()}


def _median_call(fn, args, rounds=7, number=500) -> float:
    times = []
    for _ in range(rounds):
        start = time.perf_counter()
        for _ in range(number):
            fn(*args)
        times.append((time.perf_counter() - start) / number)
    return float(np.median(times))


@pytest.mark.parametrize("backend", [b for b in INSTALLED_BACKENDS if b in TARGETS])
@pytest.mark.parametrize("task", list(TASKS))
def test_repair_relative_to_the_step(benchmark, backend, task, task_predictors):
    from mortar_bench.mortar import MortarRepairer
    from tests.benchmarks.test_repair_speed import _pair

    env = mortar_bench.make(task, backend=backend)
    hold = np.zeros(3, np.float32)

    def episode():
        for _ in range(STEPS):
            env.step(hold)

    def fresh_episode():
        env.reset(seed=0)

    benchmark.pedantic(episode, setup=fresh_episode, rounds=5, iterations=1)
    env.close()
    step = benchmark.stats.stats.median / STEPS
    fast = task_predictors[task]
    repairer, reference = MortarRepairer(fast), MortarRepairer(fast, compiled=False)
    dim = TASKS[task].obs_dim
    repaired_pair, monitor_pair = _pair(reference, 5, dim), _pair(reference, 1, dim)
    repaired, monitor = _median_call(repairer.repair, repaired_pair), _median_call(repairer.repair, monitor_pair)
    numpy_repaired = _median_call(reference.repair, repaired_pair)
    benchmark.extra_info.update(
        backend=backend, task=task, step_us=step * 1e6, repaired_us=repaired * 1e6, monitor_us=monitor * 1e6,
        numpy_repaired_us=numpy_repaired * 1e6, compiled=repairer.compiled,
        repaired_share=repaired / step, monitor_share=monitor / step)
    print(f"\n{backend} {task}: step {step * 1e6:.0f} us; repaired {repaired * 1e6:.1f} us ({repaired / step:.1%}), "
          f"monitor-only {monitor * 1e6:.1f} us ({monitor / step:.1%}); numpy reference {numpy_repaired * 1e6:.1f} us")
    assert repaired / step <= REPAIR_SHARE["repaired"], f"repaired step {repaired / step:.1%} of env.step (target <= 5 %)"
    assert monitor / step <= REPAIR_SHARE["monitor"], f"monitor-only step {monitor / step:.1%} of env.step (target <= 2 %)"
