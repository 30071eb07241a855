"""The task layer on its own: no simulator, just data and functions."""
import subprocess
import sys

import numpy as np
import pytest

from mortar_bench.tasks import TASKS, UnknownNameError, get_task
from mortar_bench.tasks.stl import signals_of


def test_five_tasks_with_the_papers_specs():
    assert list(TASKS) == ["point_reach", "cube_stack", "peg_in_hole", "ball_balance", "ball_catch"]
    for name in ("peg_in_hole", "ball_catch"):
        assert set(TASKS[name].specs) == {"standard"}
    for name in ("point_reach", "cube_stack", "ball_balance"):
        assert set(TASKS[name].specs) == {"standard", "strict"}


def test_unknown_task_names_the_choices():
    with pytest.raises(UnknownNameError, match="point_reach, cube_stack"):
        get_task("stacking")


def test_task_layer_imports_no_simulator():
    code = "import sys, mortar_bench.tasks; print(sorted(m for m in ('mujoco','pybullet','robosuite') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


@pytest.mark.parametrize("task", TASKS.values(), ids=list(TASKS))
def test_timing_and_interface(task):
    assert task.control_hz == 60 and task.horizon == 300 and task.horizon * task.dt == pytest.approx(5.0)
    assert task.action_dim == 3
    assert task.obs_dim == sum(f.size for f in task.features) + len(task.specs)
    for name in task.object_ranges:
        task.object(name)  # every sampled object exists
    for f in task.specs.values():
        assert set(signals_of(f)) <= {"d", "z"}


@pytest.mark.parametrize("task", TASKS.values(), ids=list(TASKS))
def test_reset_distribution_is_seeded_and_in_range(task):
    a = task.sample_initial(np.random.default_rng(7))
    b = task.sample_initial(np.random.default_rng(7))
    for name, r in task.object_ranges.items():
        np.testing.assert_array_equal(a.object_pos[name], b.object_pos[name])
    samples = [task.sample_initial(np.random.default_rng(s)) for s in range(200)]
    for name, r in task.object_ranges.items():
        points = np.array([s.object_pos[name] for s in samples])
        assert all(r.contains(p) for p in points)
        spread = points.max(axis=0) - points.min(axis=0)
        np.testing.assert_array_less(np.asarray(r.half_extent) * 2 * 0.8 - 1e-12, spread + 1e-12)


def test_feature_slices_tile_the_observation():
    task = TASKS["cube_stack"]
    assert task.feature_slice("time") == slice(0, 1)
    assert task.feature_slice("tcp_pos") == slice(1, 4)
    assert task.feature_slice("cube_minus_target").stop == task.feature_slice("running_robustness").start
    assert task.feature_slice("running_robustness") == slice(task.obs_dim - 2, task.obs_dim)
    with pytest.raises(KeyError, match="features"):
        task.feature_slice("nope")
