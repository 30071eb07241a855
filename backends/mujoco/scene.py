"""Compile a task's scene into an MjModel: the shipped Panda plus the spec's objects."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco

from mortar_bench.backends.panda import WORLD_IN_HAND_WXYZ, held_pose_in_hand
from mortar_bench.tasks.spec import ObjectSpec, TaskSpec

PANDA_XML = Path(__file__).with_name("assets") / "panda.xml"

_SHAPES = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
}


@dataclass(frozen=True)
class Scene:
    model: mujoco.MjModel
    physics_substeps: int


def _add_geoms(body: mujoco.MjsBody, obj: ObjectSpec) -> None:
    collides = obj.kind != "marker"
    for geom in obj.geoms:
        size = list(geom.size) + [0.0] * (3 - len(geom.size))
        g = body.add_geom(
            type=_SHAPES[geom.shape], size=size, pos=list(geom.offset), rgba=list(obj.rgba),
            friction=[obj.friction, 0.005, 0.0001],
        )
        g.contype = g.conaffinity = 1 if collides else 0
        g.condim = 4 if geom.shape == "box" else 3
        if obj.kind == "free" and obj.attachment != "rigid":
            g.mass = obj.mass / len(obj.geoms)
        else:
            g.density = 0.0


def build_scene(task: TaskSpec) -> Scene:
    """A fresh model for ``task``; object names become MuJoCo body names."""
    spec = mujoco.MjSpec.from_file(str(PANDA_XML))
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3.0, 3.0, 0.1], rgba=[0.8, 0.75, 0.65, 1])
    spec.worldbody.add_light(pos=[0.5, 0.0, 3.0], dir=[0.0, 0.0, -1.0])
    hand = spec.body("hand")
    for obj in task.objects:
        if obj.attachment == "rigid":
            body = hand.add_body(name=obj.name, pos=held_pose_in_hand(obj).tolist(), quat=WORLD_IN_HAND_WXYZ.tolist())
            body.gravcomp = 1.0
        elif obj.kind in ("fixed", "marker"):
            body = spec.worldbody.add_body(name=obj.name, mocap=True)
        else:
            body = spec.worldbody.add_body(name=obj.name)
            body.add_freejoint()
        _add_geoms(body, obj)
        if obj.attachment == "grasp":
            relpos = held_pose_in_hand(obj)
            spec.add_equality(
                name=f"grasp_{obj.name}", type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                name1="hand", name2=obj.name,
                data=[0.0, 0.0, 0.0, *relpos, *WORLD_IN_HAND_WXYZ, 1.0],
            )
    model = spec.compile()
    substeps = task.dt / model.opt.timestep
    if abs(substeps - round(substeps)) > 1e-6:
        raise ValueError(f"control period {task.dt} s is not a whole number of physics steps of {model.opt.timestep} s")
    return Scene(model=model, physics_substeps=int(round(substeps)))
