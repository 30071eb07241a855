"""Point reaching: bring the fingertip centre to a randomly placed target sphere."""
from __future__ import annotations

import numpy as np

from mortar_bench.tasks.common import ROBOT_FEATURES, body_feature, difference_feature, distance, pos
from mortar_bench.tasks.spec import GeomSpec, ObjectSpec, Range, SimState, TaskSpec
from mortar_bench.tasks.stl import Eventually, Predicate


def _signals(s: SimState) -> dict[str, float]:
    return {"d": distance(s.tcp_pos, pos(s, "target"))}


def _reward(s: SimState) -> dict[str, float]:
    d = distance(s.tcp_pos, pos(s, "target"))
    return {"distance": -d, "near_bonus": 1.0 if d <= 0.06 else 0.0}


TASK = TaskSpec(
    name="point_reach",
    env_id="PointReach-v0",
    description="Reach a target sphere sampled in a 0.4 x 0.8 x 0.4 m box in front of the robot.",
    tcp_start=Range((0.307, 0.0, 0.487)),
    workspace_low=(0.1, -0.6, 0.05),
    workspace_high=(0.85, 0.6, 0.95),
    max_speed=0.5,
    objects=(
        ObjectSpec("target", (GeomSpec("sphere", (0.02,)),), kind="marker", rgba=(0.1, 0.8, 0.1, 0.6)),
    ),
    object_ranges={"target": Range((0.5, 0.0, 0.6), (0.2, 0.4, 0.2))},
    object_velocities={},
    features=ROBOT_FEATURES
    + (body_feature("target"), difference_feature("tcp_minus_target", "tcp", "target")),
    observed_signals=lambda f: {"d": float(np.linalg.norm(f("tcp_minus_target")))},
    fingers_open=lambda s: False,
    finger_rule_latches=False,
    signals=_signals,
    reward=_reward,
    specs={
        "standard": Eventually(Predicate("d", "<=", 0.24)),
        "strict": Eventually(Predicate("d", "<=", 0.06)),
    },
    notes="Target range as in the reference benchmark; its far corners lie at the edge of the "
    "Panda's reach with the hand pointing down, which is part of why the strict spec is harder.",
)
