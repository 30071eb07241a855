"""PyBullet backend (``pip install 'mortar-bench[pybullet]'``)."""
from mortar_bench.backends.pybullet.backend import PybulletBackend

__all__ = ["PybulletBackend"]
