"""Fixtures shared by the tests of MORTAR's data collection."""
import pytest


@pytest.fixture(scope="module")
def env():
    """A MuJoCo point_reach env per module (the tests that snapshot and restore it)."""
    pytest.importorskip("mujoco")
    from mortar_bench.env import MortarEnv

    env = MortarEnv("point_reach", backend="mujoco")
    yield env
    env.close()
