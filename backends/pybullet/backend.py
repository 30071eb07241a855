"""PyBullet adapter: pybullet_data's Panda under PyBullet's own IK and position motors,
task objects built from the task spec; one DIRECT physics client per environment."""
from __future__ import annotations

import copy

import numpy as np
import pybullet as pb

from mortar_bench.backends.base import Backend, SimulationError
from mortar_bench.backends.panda import (
    ARM_DOF, HAND_DOWN, JOINT_HIGH, JOINT_LOW, READY_JOINTS, TCP_IN_HAND, WORLD_IN_HAND_WXYZ, hand_target,
    held_pose_in_hand,
)
from mortar_bench.backends.pybullet.scene import FINGER_JOINTS, HAND_LINK, PHYSICS_DT, build_world, physics_substeps
from mortar_bench.tasks.spec import BodyState, Command, InitialState, SimState, TaskSpec

#: hand pointing down as a PyBullet quaternion (x, y, z, w): a half turn about x
HAND_DOWN_XYZW = (1.0, 0.0, 0.0, 0.0)
ARM_FORCES = [87.0] * 4 + [12.0] * 3
FINGER_FORCE = 40.0
#: motor position gain and IK iterations per control step, tuned together for tracking:
#: a 0.5 m/s diagonal move stays within 6 mm of its target (0.1 and 5 lag by 5 cm)
POSITION_GAIN = 0.3
IK_ITERATIONS = 20
HOLD_FORCE = 2000.0
_ARM = list(range(ARM_DOF))
# the IK call's constant arguments as the lists pybullet takes, converted once
_JOINT_LOW, _JOINT_HIGH, _REST = JOINT_LOW.tolist(), JOINT_HIGH.tolist(), READY_JOINTS.tolist()


def _cross(a, b) -> np.ndarray:
    """3-vector cross product; numpy's np.cross costs ~30 µs per call, this ~1 µs."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _wxyz(q_xyzw) -> np.ndarray:
    return np.array([q_xyzw[3], q_xyzw[0], q_xyzw[1], q_xyzw[2]])


class PybulletBackend(Backend):
    name = "pybullet"

    def __init__(self, task: TaskSpec) -> None:
        super().__init__(task)
        self.client = pb.connect(pb.DIRECT)
        self.substeps = physics_substeps(task)
        self.robot, self.objects = build_world(task, self.client)
        self._hand_com = np.asarray(pb.getDynamicsInfo(self.robot, HAND_LINK, physicsClientId=self.client)[3])
        self._low, self._high = np.array(task.workspace_low), np.array(task.workspace_high)
        self._ranges = (JOINT_HIGH - JOINT_LOW).tolist()
        self._target = np.zeros(3)
        self._physics_steps = 0
        self._static: dict[str, BodyState] = {}
        self._ik_cache: dict[tuple[float, ...], np.ndarray] = {}
        # Every held object keeps one constraint for the life of the world; a release sets
        # its force to zero, so each episode starts from a world of the same structure.
        self._holds = {o.name: self._attach(o.name) for o in task.objects if o.attachment != "none"}
        self._saved = pb.saveState(physicsClientId=self.client)

    # -- helpers ------------------------------------------------------------------------
    def _attach(self, name: str) -> int:
        """Fix an object to the hand at its held pose (frames relative to the COM frames)."""
        obj = self.objects[name]
        constraint = pb.createConstraint(
            self.robot, HAND_LINK, obj.body, -1, pb.JOINT_FIXED, [0, 0, 0],
            parentFramePosition=(held_pose_in_hand(obj.spec) - self._hand_com).tolist(),
            childFramePosition=(-obj.frame_from_com).tolist(),
            parentFrameOrientation=tuple(WORLD_IN_HAND_WXYZ[[1, 2, 3, 0]]),
            physicsClientId=self.client,
        )
        pb.changeConstraint(constraint, maxForce=HOLD_FORCE, physicsClientId=self.client)
        return constraint

    def _ik(self, tcp: np.ndarray, iterations: int) -> np.ndarray:
        q = pb.calculateInverseKinematics(
            self.robot, HAND_LINK, hand_target(tcp).tolist(), HAND_DOWN_XYZW,
            lowerLimits=_JOINT_LOW, upperLimits=_JOINT_HIGH, jointRanges=self._ranges,
            restPoses=_REST, maxNumIterations=iterations, residualThreshold=1e-6,
            physicsClientId=self.client,
        )
        return np.minimum(np.maximum(np.asarray(q[:ARM_DOF]), JOINT_LOW), JOINT_HIGH)

    def _start_joints(self, tcp: np.ndarray) -> np.ndarray:
        key = tuple(np.round(tcp, 9))
        if key not in self._ik_cache:
            for j, q in enumerate(READY_JOINTS):
                pb.resetJointState(self.robot, j, q, physicsClientId=self.client)
            for _ in range(20):  # IK from the current joints: iterate with resets to converge
                q = self._ik(tcp, 200)
                for j in _ARM:
                    pb.resetJointState(self.robot, j, q[j], physicsClientId=self.client)
            error = np.linalg.norm(self._tcp_pose()[0] - tcp)
            if error > 1e-3:
                raise ValueError(f"TCP start {tcp} is unreachable with the hand pointing down (error {error:.3g} m)")
            self._ik_cache[key] = q
        return self._ik_cache[key]

    def _tcp_pose(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """TCP position and velocity, and the hand's rotation matrix."""
        state = pb.getLinkState(self.robot, HAND_LINK, computeLinkVelocity=1, computeForwardKinematics=1,
                                physicsClientId=self.client)
        rot = np.asarray(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        tcp = np.asarray(state[4]) + rot @ TCP_IN_HAND
        velocity = np.asarray(state[6]) + _cross(state[7], tcp - np.asarray(state[0]))
        return tcp, velocity, rot

    # -- Backend interface --------------------------------------------------------------
    def reset(self, initial: InitialState) -> SimState:
        c = self.client
        q = self._start_joints(np.asarray(initial.tcp_pos))
        pb.restoreState(self._saved, physicsClientId=c)
        # Objects are parked apart in the saved state; one collision pass there drops the
        # last episode's contact manifolds, whose warm-start would otherwise leak into this
        # episode and make it differ from a fresh one.
        pb.performCollisionDetection(physicsClientId=c)
        for name, constraint in self._holds.items():
            pb.changeConstraint(constraint, maxForce=HOLD_FORCE, physicsClientId=c)
            for link in (HAND_LINK, *FINGER_JOINTS):
                pb.setCollisionFilterPair(self.robot, self.objects[name].body, link, -1, 0, physicsClientId=c)
        for j in _ARM:
            pb.resetJointState(self.robot, j, q[j], physicsClientId=c)
        half = self.task.closed_finger_width() / 2
        for j in FINGER_JOINTS:
            pb.resetJointState(self.robot, j, half, physicsClientId=c)
        pb.setJointMotorControlArray(self.robot, _ARM, pb.POSITION_CONTROL, targetPositions=q.tolist(),
                                     forces=ARM_FORCES, positionGains=[POSITION_GAIN] * ARM_DOF, physicsClientId=c)
        pb.setJointMotorControlArray(self.robot, list(FINGER_JOINTS), pb.POSITION_CONTROL, targetPositions=[half] * 2,
                                     forces=[FINGER_FORCE] * 2, physicsClientId=c)
        tcp = self._tcp_pose()[0]
        hand_rot = HAND_DOWN
        for name, obj in self.objects.items():
            spec = obj.spec
            if spec.attachment == "none":
                frame = np.asarray(initial.object_pos[name])
            else:
                frame = tcp + hand_rot @ (held_pose_in_hand(spec) - TCP_IN_HAND)
            pb.resetBasePositionAndOrientation(obj.body, (frame - obj.frame_from_com).tolist(), (0, 0, 0, 1),
                                               physicsClientId=c)
            velocity = initial.object_vel.get(name, np.zeros(3))
            pb.resetBaseVelocity(obj.body, list(velocity), [0, 0, 0], physicsClientId=c)
        self._target, self._arm_target = tcp, q
        self._physics_steps = 0
        self._released = False
        self._unclear: list[tuple[int, int]] = []  # (object, hand link) pairs kept apart until clear
        self._finger_target = half
        self._static = {}
        self._static = {n: b for n, b in self.read().bodies.items() if self.objects[n].spec.kind != "free"}
        return self.read()

    def apply(self, command: Command) -> None:
        c = self.client
        velocity = np.asarray(command.tcp_velocity)
        self._target = np.minimum(np.maximum(self._target + velocity * self.task.dt, self._low), self._high)
        q = self._arm_target = self._ik(self._target, IK_ITERATIONS)
        pb.setJointMotorControlArray(self.robot, _ARM, pb.POSITION_CONTROL, targetPositions=q.tolist(),
                                     forces=ARM_FORCES, positionGains=[POSITION_GAIN] * ARM_DOF, physicsClientId=c)
        half = command.finger_width / 2
        if half != self._finger_target:  # the fingers' command changes a few times per episode
            self._finger_target = half
            pb.setJointMotorControlArray(self.robot, list(FINGER_JOINTS), pb.POSITION_CONTROL,
                                         targetPositions=[half] * 2, forces=[FINGER_FORCE] * 2, physicsClientId=c)
        if command.release and not self._released:
            self._released = True
            for name, constraint in self._holds.items():
                if self.objects[name].spec.attachment == "grasp":
                    pb.changeConstraint(constraint, maxForce=0, physicsClientId=c)
                    self._unclear += [(self.objects[name].body, link) for link in (HAND_LINK, *FINGER_JOINTS)]

    def advance(self) -> None:
        for _ in range(self.substeps):
            pb.stepSimulation(physicsClientId=self.client)
        self._physics_steps += self.substeps
        if self._unclear:
            self._collide_once_clear()

    def _collide_once_clear(self) -> None:
        """Let the hand touch a released object, link by link, once they no longer overlap.
        A held peg reaches 3.6 mm into the hand's collision mesh: switched on at release, the
        contact threw the peg off the pillar (released 4 mm off centre, it landed on the floor)."""
        c, still = self.client, []
        for body, link in self._unclear:
            if pb.getClosestPoints(self.robot, body, 0.0, linkIndexA=link, physicsClientId=c):
                still.append((body, link))
            else:
                pb.setCollisionFilterPair(self.robot, body, link, -1, 1, physicsClientId=c)
        self._unclear = still

    def push(self, name: str, delta_velocity) -> None:
        free = [n for n, o in self.objects.items() if o.spec.kind == "free" and o.spec.attachment != "rigid"]
        if name not in free:
            raise ValueError(f"{name!r} is not a free object of {self.task.name}; free: {', '.join(free)}")
        body = self.objects[name].body
        linvel, angvel = pb.getBaseVelocity(body, physicsClientId=self.client)
        pb.resetBaseVelocity(body, (np.asarray(linvel) + np.asarray(delta_velocity, float)).tolist(), angvel,
                             physicsClientId=self.client)

    _PYTHON_STATE = ("_target", "_arm_target", "_physics_steps", "_released", "_unclear", "_finger_target")

    def snapshot(self) -> object:
        python = {k: copy.copy(getattr(self, k)) for k in self._PYTHON_STATE}
        return pb.saveState(physicsClientId=self.client), python

    def restore(self, snapshot: object) -> None:
        state, python = snapshot
        pb.restoreState(state, physicsClientId=self.client)
        for k, v in python.items():
            setattr(self, k, copy.copy(v))
        # the motors' targets are not part of a saved state
        pb.setJointMotorControlArray(self.robot, _ARM, pb.POSITION_CONTROL, targetPositions=self._arm_target.tolist(),
                                     forces=ARM_FORCES, positionGains=[POSITION_GAIN] * ARM_DOF,
                                     physicsClientId=self.client)
        pb.setJointMotorControlArray(self.robot, list(FINGER_JOINTS), pb.POSITION_CONTROL,
                                     targetPositions=[self._finger_target] * 2, forces=[FINGER_FORCE] * 2,
                                     physicsClientId=self.client)

    def discard(self, snapshot: object) -> None:
        pb.removeState(snapshot[0], physicsClientId=self.client)

    def read(self) -> SimState:
        c = self.client
        tcp, tcp_vel, _ = self._tcp_pose()
        bodies = dict(self._static)  # fixed objects and markers do not move within an episode
        for name, obj in self.objects.items():
            if name in bodies:
                continue
            com, orn = pb.getBasePositionAndOrientation(obj.body, physicsClientId=c)
            linvel, angvel = pb.getBaseVelocity(obj.body, physicsClientId=c)
            if obj.offset:
                rot = np.asarray(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
                offset = rot @ obj.frame_from_com
                bodies[name] = BodyState(np.asarray(com) + offset, _wxyz(orn), np.asarray(linvel) + _cross(angvel, offset))
            else:
                bodies[name] = BodyState(np.asarray(com), _wxyz(orn), np.asarray(linvel))
        fingers = pb.getJointStates(self.robot, list(FINGER_JOINTS), physicsClientId=c)
        width = fingers[0][0] + fingers[1][0]
        if not np.isfinite(tcp.sum()):
            raise SimulationError("PyBullet produced a non-finite robot state")
        return SimState(time=self._physics_steps * PHYSICS_DT, tcp_pos=tcp, tcp_vel=tcp_vel, finger_width=float(width), bodies=bodies)

    def close(self) -> None:
        if pb.isConnected(self.client):
            pb.disconnect(self.client)
