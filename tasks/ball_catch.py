"""Ball catching: intercept a ball thrown toward the robot with a hand-held box."""
from __future__ import annotations

import numpy as np

from mortar_bench.tasks.common import ROBOT_FEATURES, body_feature, difference_feature, distance, pos
from mortar_bench.tasks.spec import GeomSpec, ObjectSpec, Range, SimState, TaskSpec
from mortar_bench.tasks.stl import Eventually, Predicate

BALL_RADIUS = 0.01
BOX_HALF = 0.08
WALL_HALF_HEIGHT = 0.03
#: The hand grips the box's near wall (robot side) so the ball, thrown from +x, falls into
#: the open box and not onto the hand; the rim sits just below the fingertips.
TOOL_FROM_TCP = (BOX_HALF + 0.02, 0.0, -(0.015 + WALL_HALF_HEIGHT))
TOOL_START = (0.35, 0.0, 0.5)
TCP_START = tuple(t - o for t, o in zip(TOOL_START, TOOL_FROM_TCP))


def _tool() -> tuple[GeomSpec, ...]:
    """An open box; the tool frame is the centre of its volume (the spec's "tool centre")."""
    t = 0.005
    h, c = WALL_HALF_HEIGHT, BOX_HALF
    return (
        GeomSpec("box", (c, c, t), (0.0, 0.0, -h)),
        GeomSpec("box", (c, t, h), (0.0, c, 0.0)),
        GeomSpec("box", (c, t, h), (0.0, -c, 0.0)),
        GeomSpec("box", (t, c, h), (c, 0.0, 0.0)),
        GeomSpec("box", (t, c, h), (-c, 0.0, 0.0)),
    )


def _signals(s: SimState) -> dict[str, float]:
    return {"d": distance(pos(s, "ball"), pos(s, "tool"))}


def _reward(s: SimState) -> dict[str, float]:
    d = distance(pos(s, "ball"), pos(s, "tool"))
    return {"distance": -d, "caught_bonus": 1.0 if d <= 0.05 else 0.0}


TASK = TaskSpec(
    name="ball_catch",
    env_id="BallCatch-v0",
    description="Catch a ball thrown toward the robot at 1 m/s with a 16 cm box held in the gripper.",
    tcp_start=Range(TCP_START),
    workspace_low=(0.15, -0.4, 0.3),
    workspace_high=(0.75, 0.4, 0.8),
    max_speed=1.0,
    objects=(
        ObjectSpec("tool", _tool(), rgba=(0.3, 0.7, 0.9, 1.0), attachment="rigid",
                   held_offset=TOOL_FROM_TCP, friction=0.8),
        ObjectSpec("ball", (GeomSpec("sphere", (BALL_RADIUS,)),), mass=0.05, friction=0.8,
                   rgba=(0.9, 0.4, 0.1, 1.0)),
    ),
    object_ranges={"ball": Range((1.1, 0.0, 1.5), (0.05, 0.05, 0.0))},
    object_velocities={"ball": (-1.0, 0.0, 0.0)},
    features=ROBOT_FEATURES
    + (body_feature("ball"), difference_feature("tool_minus_ball", "tool", "ball"), body_feature("ball", "linvel")),
    observed_signals=lambda f: {"d": float(np.linalg.norm(f("tool_minus_ball")))},
    fingers_open=lambda s: False,
    finger_rule_latches=False,
    signals=_signals,
    reward=_reward,
    specs={"standard": Eventually(Predicate("d", "<=", 0.10))},
    notes="Tool held at z = 0.5 m instead of 0.88 m, by its near wall: the ball falls to 0.88 m at "
    "x ≈ 0.75 m after 0.36 s, out of the Panda's reach (hand pointing down) and time budget; at 0.5 m "
    "it arrives at x ≈ 0.65 m after 0.45 s. "
    "Maximum TCP speed is 1 m/s for this task (0.5 m/s elsewhere).",
)
