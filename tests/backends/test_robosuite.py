"""What the robosuite adapter adds to robosuite: the finger width as one action, the lead
that makes its OSC follow a TCP velocity, the 60 Hz control period, a quiet import."""
import logging

import numpy as np
import pytest

pytest.importorskip("robosuite")

import mortar_bench  # noqa: E402
from mortar_bench.backends.robosuite.env import PHYSICS_SUBSTEPS, width_action  # noqa: E402
from mortar_bench.tasks.spec import Command  # noqa: E402


@pytest.fixture(scope="module")
def adapter():
    env = mortar_bench.make("point_reach", backend="robosuite")
    env.reset(seed=0)
    yield env.backend
    env.close()


def _hold(adapter, velocity, width, steps):
    for _ in range(steps):
        adapter.apply(Command(np.asarray(velocity, float), width, False))
        adapter.advance()
    return adapter.read()


def test_width_action_maps_the_stroke_onto_minus_one_to_one():
    assert width_action(0.0) == -1.0 and width_action(0.08) == 1.0 and width_action(0.04) == 0.0
    assert width_action(0.2) == 1.0  # beyond the stroke: clipped


@pytest.mark.parametrize("width", [0.08, 0.03, 0.0])
def test_the_fingers_reach_the_commanded_width(adapter, width):
    state = _hold(adapter, (0.0, 0.0, 0.0), width, 40)
    assert state.finger_width == pytest.approx(width, abs=3e-3)


def test_the_tcp_follows_a_velocity_command(adapter):
    """0.5 m/s diagonally for 2/3 s: without the lead, robosuite's OSC trails by ~6 cm."""
    adapter.env.reset()
    adapter.reset(adapter.task.sample_initial(np.random.default_rng(0)))
    start = adapter.read().tcp_pos
    velocity = np.array([0.35, 0.35, 0.0])
    state = _hold(adapter, velocity, 0.0, 40)
    np.testing.assert_allclose(state.tcp_pos, start + velocity * 40 / 60, atol=0.02)
    np.testing.assert_allclose(state.tcp_vel, velocity, atol=0.08)


def test_a_control_step_is_one_sixtieth_of_a_second(adapter):
    adapter.reset(adapter.task.sample_initial(np.random.default_rng(1)))
    t0 = adapter.read().time
    _hold(adapter, (0.0, 0.0, 0.0), 0.0, 6)
    assert adapter.read().time - t0 == pytest.approx(6 / 60, abs=1e-9)
    assert adapter.model.opt.timestep == pytest.approx(1 / 60 / PHYSICS_SUBSTEPS)


def test_robosuite_info_and_warnings_are_filtered_errors_are_not():
    logger = logging.getLogger("robosuite_logs")
    record = lambda level: logging.LogRecord("robosuite_logs", level, __file__, 1, "m", None, None)  # noqa: E731
    assert not logger.filter(record(logging.INFO)) and not logger.filter(record(logging.WARNING))
    assert logger.filter(record(logging.ERROR))
