"""Build a task's scene in one PyBullet client: pybullet_data's Panda plus the spec's objects."""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import pybullet as pb
import pybullet_data

from mortar_bench.tasks.spec import ObjectSpec, TaskSpec

PANDA_URDF = os.path.join(pybullet_data.getDataPath(), "franka_panda", "panda.urdf")
HAND_LINK = 8
FINGER_JOINTS = (9, 10)
#: links that never touch the scene (as in the MuJoCo model): base and arm links
ARM_LINKS = tuple(range(-1, 8))
PHYSICS_DT = 1.0 / 240.0

_SHAPES = {"box": pb.GEOM_BOX, "sphere": pb.GEOM_SPHERE, "cylinder": pb.GEOM_CYLINDER}


@dataclass(frozen=True)
class SceneObject:
    """A spec object's body id and its frame's offset from the body's centre of mass
    (PyBullet reports and resets base poses at the centre of mass)."""

    spec: ObjectSpec
    body: int
    frame_from_com: np.ndarray
    offset: bool  # the frame is away from the centre of mass (the peg's tip, say)


def _collision_shape(obj: ObjectSpec, com: np.ndarray, client: int) -> int:
    kinds, extents, radii, lengths, frames = [], [], [], [], []
    for g in obj.geoms:
        kinds.append(_SHAPES[g.shape])
        extents.append(list(g.size) if g.shape == "box" else [0.0, 0.0, 0.0])
        radii.append(g.size[0] if g.shape != "box" else 0.0)
        lengths.append(2.0 * g.size[1] if g.shape == "cylinder" else 0.0)
        frames.append((np.asarray(g.offset) - com).tolist())
    return pb.createCollisionShapeArray(
        shapeTypes=kinds, halfExtents=extents, radii=radii, lengths=lengths,
        collisionFramePositions=frames, physicsClientId=client,
    )


def _centre_of_mass(obj: ObjectSpec) -> np.ndarray:
    """Geometric centre of the object's primitives, weighted by volume."""
    volumes, centres = [], []
    for g in obj.geoms:
        s = g.size
        volumes.append({"box": 8 * s[0] * s[1] * s[2] if len(s) == 3 else 0.0,
                        "sphere": 4.19 * s[0] ** 3, "cylinder": 6.28 * s[0] ** 2 * s[-1]}[g.shape])
        centres.append(g.offset)
    return np.average(np.asarray(centres, float), axis=0, weights=volumes)


def build_object(obj: ObjectSpec, index: int, client: int) -> SceneObject:
    """Create the body, parked out of everything's way (a saved world keeps it there)."""
    dynamic = obj.kind == "free"
    com = _centre_of_mass(obj) if dynamic else np.zeros(3)
    shape = -1 if obj.kind == "marker" else _collision_shape(obj, com, client)
    mass = obj.mass if dynamic else 0.0
    body = pb.createMultiBody(baseMass=mass, baseCollisionShapeIndex=shape, basePosition=[5.0 * (index + 1), 0, 5],
                              physicsClientId=client)
    if shape >= 0:
        pb.changeDynamics(body, -1, lateralFriction=obj.friction, spinningFriction=0.001, physicsClientId=client)
    return SceneObject(obj, body, -com, bool(np.any(com)))


def load_robot(client: int) -> int:
    robot = pb.loadURDF(PANDA_URDF, useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
    for link in ARM_LINKS:
        pb.setCollisionFilterGroupMask(robot, link, 0, 0, physicsClientId=client)
    for link in (HAND_LINK, *FINGER_JOINTS):
        pb.changeDynamics(robot, link, lateralFriction=1.5, physicsClientId=client)
    return robot


def physics_substeps(task: TaskSpec) -> int:
    substeps = task.dt / PHYSICS_DT
    if abs(substeps - round(substeps)) > 1e-9:
        raise ValueError(f"control period {task.dt} s is not a whole number of {PHYSICS_DT} s physics steps")
    return int(round(substeps))


def build_world(task: TaskSpec, client: int) -> tuple[int, dict[str, SceneObject]]:
    """Empty ``client`` and fill it with ground plane, robot and task objects."""
    pb.resetSimulation(physicsClientId=client)
    pb.setGravity(0, 0, -9.81, physicsClientId=client)
    pb.setPhysicsEngineParameter(fixedTimeStep=PHYSICS_DT, numSubSteps=0, deterministicOverlappingPairs=1,
                                 physicsClientId=client)
    plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=client)
    pb.createMultiBody(0, plane, physicsClientId=client)
    robot = load_robot(client)
    objects = {o.name: build_object(o, i, client) for i, o in enumerate(task.objects)}
    return robot, objects
