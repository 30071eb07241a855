"""A task's :class:`ObjectSpec` as a robosuite object: its primitive classes for one centred
geom, a ``CompositeObject`` for the rest (the peg with its frame at the tip, the pillar's
four walls around the hole, the tray with its handle, the catching tool)."""
from __future__ import annotations

import math

from robosuite.models.objects import BallObject, BoxObject, CompositeObject, CylinderObject, MujocoObject

from mortar_bench.tasks.spec import GeomSpec, ObjectSpec

_PRIMITIVES = {"box": BoxObject, "sphere": BallObject, "cylinder": CylinderObject}


def _volume(geom: GeomSpec) -> float:
    s = geom.size
    if geom.shape == "box":
        return 8.0 * s[0] * s[1] * s[2]
    if geom.shape == "sphere":
        return 4.0 / 3.0 * math.pi * s[0] ** 3
    return math.pi * s[0] ** 2 * 2.0 * s[1]


def _half_extent(geom: GeomSpec) -> tuple[float, float, float]:
    s = geom.size
    if geom.shape == "box":
        return s[0], s[1], s[2]
    return (s[0], s[0], s[0]) if geom.shape == "sphere" else (s[0], s[0], s[1])


def moves(obj: ObjectSpec) -> bool:
    """Whether the object gets a free joint: loose and grasped objects do; fixed ones,
    markers and the ones rigidly part of the hand do not."""
    return obj.kind == "free" and obj.attachment != "rigid"


def build_object(obj: ObjectSpec) -> MujocoObject:
    """The robosuite object for ``obj``; its root body's frame is the spec's object frame.

    Moving objects get the spec's mass through robosuite's density; the rest weigh nothing,
    as in the other adapters (a held tray is part of the hand, a pillar never moves)."""
    joints = "default" if moves(obj) else None
    density = obj.mass / sum(_volume(g) for g in obj.geoms) if moves(obj) else 0.0
    obj_type = "visual" if obj.kind == "marker" else "all"
    common = dict(name=obj.name, rgba=list(obj.rgba), density=density, joints=joints,
                  solref=(0.02, 1.0), solimp=(0.9, 0.95, 0.001))
    friction = (obj.friction, 0.005, 0.0001)
    only = obj.geoms[0]
    if len(obj.geoms) == 1 and not any(only.offset):
        return _PRIMITIVES[only.shape](size=list(only.size), friction=friction, obj_type=obj_type, **common)
    extents = [[abs(o) + h for o, h in zip(g.offset, _half_extent(g))] for g in obj.geoms]
    total = [max(e[i] for e in extents) for i in range(3)]
    return CompositeObject(
        total_size=total, geom_types=[g.shape for g in obj.geoms], geom_sizes=[list(g.size) for g in obj.geoms],
        geom_locations=[list(g.offset) for g in obj.geoms], geom_frictions=[friction] * len(obj.geoms),
        locations_relative_to_center=True, obj_types=obj_type, **common,
    )
