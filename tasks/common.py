"""Observation blocks and geometry shared by the five tasks."""
from __future__ import annotations

import math

import numpy as np

from mortar_bench.tasks.spec import CONTROL_HZ, HORIZON, Feature, SimState

EPISODE_SECONDS = HORIZON / CONTROL_HZ

#: Robot block of every observation. ``time`` (fraction of the 5 s episode elapsed) is
#: part of the state of a time-bounded task: whether "eventually" can still be met, or
#: how long "always" must still hold, depends on it, for the policy and for M(s, a).
ROBOT_FEATURES: tuple[Feature, ...] = (
    Feature("time", 1, lambda s: np.array([s.time / EPISODE_SECONDS])),
    Feature("tcp_pos", 3, lambda s: s.tcp_pos),
    Feature("tcp_vel", 3, lambda s: s.tcp_vel),
    Feature("finger_width", 1, lambda s: np.array([s.finger_width * 10.0])),
)


def pos(state: SimState, body: str) -> np.ndarray:
    return state.bodies[body].pos


def xy_distance(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.hypot(a[0] - b[0], a[1] - b[1]))


def distance(a: np.ndarray, b: np.ndarray) -> float:
    d = a - b
    return math.sqrt(d @ d)  # what np.linalg.norm computes for a vector, without its dispatch


def body_feature(body: str, field: str = "pos") -> Feature:
    size = 4 if field == "quat" else 3
    return Feature(f"{body}_{field}", size, lambda s: getattr(s.bodies[body], field))


def difference_feature(name: str, a: str, b: str) -> Feature:
    """``pos(a) - pos(b)``, where ``"tcp"`` stands for the tool-centre point."""

    def compute(s: SimState) -> np.ndarray:
        pa = s.tcp_pos if a == "tcp" else s.bodies[a].pos
        pb = s.tcp_pos if b == "tcp" else s.bodies[b].pos
        return pa - pb

    return Feature(name, 3, compute)
