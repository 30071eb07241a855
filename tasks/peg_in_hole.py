"""Peg in hole: bring the held peg's tip over the hole of a pillar and let it drop in."""
from __future__ import annotations

import numpy as np

from mortar_bench.tasks.common import ROBOT_FEATURES, body_feature, difference_feature, distance, pos, xy_distance
from mortar_bench.tasks.spec import GeomSpec, ObjectSpec, Range, SimState, TaskSpec
from mortar_bench.tasks.stl import Always, Predicate

PILLAR_HEIGHT = 0.10
HOLE_HALF = 0.02  # 4 cm square hole
WALL = 0.03
PEG_HALF = 0.012
PEG_LENGTH = 0.10


def _pillar() -> tuple[GeomSpec, ...]:
    """Four walls around a square hole; the pillar frame is the centre of the opening."""
    hz, z = PILLAR_HEIGHT / 2, -PILLAR_HEIGHT / 2
    long_half, offset = HOLE_HALF + WALL, HOLE_HALF + WALL / 2
    return (
        GeomSpec("box", (long_half, WALL / 2, hz), (0.0, offset, z)),
        GeomSpec("box", (long_half, WALL / 2, hz), (0.0, -offset, z)),
        GeomSpec("box", (WALL / 2, HOLE_HALF, hz), (offset, 0.0, z)),
        GeomSpec("box", (WALL / 2, HOLE_HALF, hz), (-offset, 0.0, z)),
    )


def _signals(s: SimState) -> dict[str, float]:
    return {"d": xy_distance(pos(s, "peg"), pos(s, "pillar"))}


def _fingers_open(s: SimState) -> bool:
    return distance(pos(s, "peg"), pos(s, "pillar")) <= 0.024


def _reward(s: SimState) -> dict[str, float]:
    peg, hole = pos(s, "peg"), pos(s, "pillar")
    inserted = xy_distance(peg, hole) <= 0.01 and peg[2] <= hole[2] - 0.03
    return {"distance": -2.0 * distance(peg, hole), "inserted_bonus": 2.0 if inserted else 0.0}


TASK = TaskSpec(
    name="peg_in_hole",
    env_id="PegInHole-v0",
    description="Insert the held peg into the 4 cm hole of a pillar placed at random on the table.",
    tcp_start=Range((0.45, 0.0, 0.35)),
    workspace_low=(0.15, -0.5, 0.05),
    workspace_high=(0.85, 0.5, 0.6),
    max_speed=0.5,
    objects=(
        # The peg frame is its bottom tip, so "peg - hole" is tip minus opening.
        ObjectSpec("peg", (GeomSpec("box", (PEG_HALF, PEG_HALF, PEG_LENGTH / 2), (0.0, 0.0, PEG_LENGTH / 2)),),
                   mass=0.05, friction=0.5, rgba=(0.9, 0.6, 0.1, 1.0), attachment="grasp",
                   held_offset=(0.0, 0.0, -0.06)),
        ObjectSpec("pillar", _pillar(), kind="fixed", friction=0.5, rgba=(0.5, 0.5, 0.55, 1.0)),
    ),
    object_ranges={"pillar": Range((0.5, 0.0, PILLAR_HEIGHT), (0.2, 0.2, 0.0))},
    object_velocities={},
    features=ROBOT_FEATURES
    + (body_feature("peg"), body_feature("peg", "quat"), difference_feature("peg_minus_hole", "peg", "pillar")),
    observed_signals=lambda f: {"d": float(np.hypot(*f("peg_minus_hole")[:2]))},
    fingers_open=_fingers_open,
    finger_rule_latches=True,
    signals=_signals,
    reward=_reward,
    specs={"standard": Always(Predicate("d", "<=", 0.12), (4.0, 5.0))},
    notes="Hole range ±0.2 m as in the reference training set-up (the reference evaluates on ±0.1 m).",
)
