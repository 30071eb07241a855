"""MuJoCo backend (``pip install 'mortar-bench[mujoco]'``)."""
from mortar_bench.backends.mujoco.backend import MujocoBackend

__all__ = ["MujocoBackend"]
