"""Ball balancing: keep a ball dropped onto a hand-held tray near the tray's centre."""
from __future__ import annotations

import numpy as np

from mortar_bench.tasks.common import ROBOT_FEATURES, body_feature, difference_feature, pos, xy_distance
from mortar_bench.tasks.spec import GeomSpec, ObjectSpec, Range, SimState, TaskSpec
from mortar_bench.tasks.stl import Always, Predicate

BALL_RADIUS = 0.02
TRAY_HALF = 0.2
#: The hand grips a handle on the tray's side, so the ball falls onto the tray and not onto
#: the hand: the tray centre sits 30 cm to the side (+y) and just below the fingertips.
TRAY_FROM_TCP = (0.0, 0.30, -0.015)
TRAY_START = (0.34, 0.0, 0.5)
TCP_START = tuple(t - o for t, o in zip(TRAY_START, TRAY_FROM_TCP))


def _signals(s: SimState) -> dict[str, float]:
    return {"d": xy_distance(pos(s, "ball"), pos(s, "tray"))}


def _reward(s: SimState) -> dict[str, float]:
    ball, tray = pos(s, "ball"), pos(s, "tray")
    return {"xy_distance": -2.0 * xy_distance(ball, tray), "dropped": -1.0 if ball[2] < tray[2] - 0.05 else 0.0}


TASK = TaskSpec(
    name="ball_balance",
    env_id="BallBalance-v0",
    description="Keep a ball, dropped 10 cm above a 40 cm tray held in the gripper, near the tray centre.",
    tcp_start=Range(TCP_START),
    workspace_low=(0.1, -0.6, 0.3),
    workspace_high=(0.7, 0.2, 0.7),
    max_speed=0.5,
    objects=(
        # The tray frame is the centre of its top surface.
        ObjectSpec("tray", (GeomSpec("box", (TRAY_HALF, TRAY_HALF, 0.005), (0.0, 0.0, -0.005)),
                            GeomSpec("box", (0.015, 0.05, 0.005), (0.0, -TRAY_HALF - 0.05, -0.005))),
                   rgba=(0.6, 0.6, 0.6, 1.0), attachment="rigid", held_offset=TRAY_FROM_TCP,
                   friction=0.8),
        ObjectSpec("ball", (GeomSpec("sphere", (BALL_RADIUS,)),), mass=0.15, friction=0.8,
                   rgba=(0.9, 0.9, 0.1, 1.0)),
    ),
    object_ranges={
        "ball": Range((TRAY_START[0], TRAY_START[1], TRAY_START[2] + BALL_RADIUS + 0.10), (0.15, 0.15, 0.0)),
    },
    object_velocities={},
    features=ROBOT_FEATURES
    + (body_feature("ball"), difference_feature("tray_minus_ball", "tray", "ball"), body_feature("ball", "linvel")),
    observed_signals=lambda f: {"d": float(np.hypot(*f("tray_minus_ball")[:2]))},
    fingers_open=lambda s: False,
    finger_rule_latches=False,
    signals=_signals,
    reward=_reward,
    specs={
        "standard": Always(Predicate("d", "<=", 0.25), (1.0, 5.0)),
        "strict": Always(Predicate("d", "<=", 0.10), (1.0, 5.0)),
    },
    notes="Tray centre at z = 0.5 m instead of the reference 1.0 m, held by a side handle: with the "
    "hand pointing down the reference height is out of the Panda's reach, and a tray held at its "
    "centre would put the hand in the ball's path.",
)
