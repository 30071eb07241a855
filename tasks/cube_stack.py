"""Cube stacking: carry the held cube over the target cube and release it on top."""
from __future__ import annotations

import numpy as np

from mortar_bench.tasks.common import ROBOT_FEATURES, body_feature, difference_feature, distance, pos, xy_distance
from mortar_bench.tasks.spec import GeomSpec, ObjectSpec, Range, SimState, TaskSpec
from mortar_bench.tasks.stl import And, Eventually, Predicate

HALF = 0.025  # 5 cm cubes


def _signals(s: SimState) -> dict[str, float]:
    cube, target = pos(s, "cube"), pos(s, "target_cube")
    return {"d": xy_distance(cube, target), "z": float(cube[2] - target[2])}


def _fingers_open(s: SimState) -> bool:
    cube, target = pos(s, "cube"), pos(s, "target_cube")
    return distance(cube, target) <= 0.08 and cube[2] - target[2] >= 0.025


def _reward(s: SimState) -> dict[str, float]:
    cube, target = pos(s, "cube"), pos(s, "target_cube")
    d = xy_distance(cube, target)
    stacked = d <= 0.024 and abs(cube[2] - target[2] - 2 * HALF) <= 0.01
    return {
        "xy_distance": -2.0 * d,
        "height_error": -abs(cube[2] - target[2] - 2 * HALF),
        "stacked_bonus": 2.0 if stacked else 0.0,
    }


TASK = TaskSpec(
    name="cube_stack",
    env_id="CubeStack-v0",
    description="Stack the 5 cm cube held in the gripper on a 5 cm target cube on the table.",
    tcp_start=Range((0.4, 0.0, 0.3)),
    workspace_low=(0.15, -0.5, 0.02),
    workspace_high=(0.85, 0.5, 0.6),
    max_speed=0.5,
    objects=(
        ObjectSpec("cube", (GeomSpec("box", (HALF, HALF, HALF)),), mass=0.1, friction=1.0,
                   rgba=(0.9, 0.2, 0.2, 1.0), attachment="grasp"),
        ObjectSpec("target_cube", (GeomSpec("box", (HALF, HALF, HALF)),), mass=0.1, friction=1.0,
                   rgba=(0.2, 0.3, 0.9, 1.0)),
    ),
    object_ranges={"target_cube": Range((0.6, -0.1, HALF), (0.15, 0.15, 0.0))},
    object_velocities={},
    features=ROBOT_FEATURES
    + (body_feature("cube"), body_feature("cube", "quat"),
       difference_feature("cube_minus_target", "cube", "target_cube")),
    observed_signals=lambda f: {"d": float(np.hypot(*f("cube_minus_target")[:2])), "z": float(f("cube_minus_target")[2])},
    fingers_open=_fingers_open,
    finger_rule_latches=False,
    signals=_signals,
    reward=_reward,
    specs={
        "standard": Eventually(And(Predicate("d", "<=", 0.024), Predicate("z", ">=", 0.0))),
        "strict": Eventually(And(Predicate("d", "<=", 0.012), Predicate("z", ">=", 0.0))),
    },
    notes="Target range narrowed from ±0.2 to ±0.15 m: at (0.8, -0.3) the table is outside the "
    "Panda's reach with the hand pointing down.",
)
