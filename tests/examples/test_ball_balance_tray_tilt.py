"""The tray-tilt diagnostic: its angle, and one episode's printout."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

EXAMPLE = Path(__file__).parents[2] / "examples" / "ball_balance_tray_tilt.py"


@pytest.fixture(scope="module")
def example():
    spec = importlib.util.spec_from_file_location("ball_balance_tray_tilt", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_tilt_is_the_angle_of_the_normal_from_vertical(example):
    assert example.tilt_degrees(np.array([1.0, 0.0, 0.0, 0.0])) == pytest.approx(0.0, abs=1e-6)
    for axis in ("x", "y"):
        quat = Rotation.from_euler(axis, 10, degrees=True).as_quat(scalar_first=True)
        assert example.tilt_degrees(quat) == pytest.approx(10.0)
    yaw = Rotation.from_euler("z", 40, degrees=True).as_quat(scalar_first=True)
    assert example.tilt_degrees(yaw) == pytest.approx(0.0, abs=1e-6)  # turning in the plane is no tilt


def test_one_episode_prints_its_robustness_and_a_trace(example, capsys):
    example.main("mujoco", "ppo", [1])
    out = capsys.readouterr().out
    assert out.startswith("seed 1: robustness +0.2")  # the zoo row's seed 1 succeeds (robustness 0.22)
    assert out.count("tilt=") == 10  # every half second of the 5 s episode
