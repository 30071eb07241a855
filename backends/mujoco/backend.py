"""MuJoCo adapter: the shipped primitive Panda with joint position servos driven by
differential IK, task objects compiled from the task spec."""
from __future__ import annotations

import copy
import math

import mujoco
import numpy as np

from mortar_bench.backends.base import Backend, SimulationError
from mortar_bench.backends.mujoco.control import (
    NULL_SPACE_GAIN, ORIENTATION_GAIN, dls_step, orientation_error, solve_pose_ik,
)
from mortar_bench.backends.mujoco.scene import build_scene
from mortar_bench.backends.mujoco.state import StateReader, place_free_body
from mortar_bench.backends.panda import ARM_DOF, HAND_DOWN, READY_JOINTS
from mortar_bench.tasks.spec import Command, InitialState, SimState, TaskSpec

#: the arm servos' kv/kp (450/4500, 350/3500, 200/2000 in panda.xml)
SERVO_LAG = 0.1
_ARM_INDEX = np.arange(ARM_DOF)
# enum members read once: an attribute look-up through mujoco's enum type costs more than the call
_BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)


class MujocoBackend(Backend):
    name = "mujoco"

    def __init__(self, task: TaskSpec) -> None:
        super().__init__(task)
        scene = build_scene(task)
        self.model = scene.model
        self.data = mujoco.MjData(self.model)
        self.substeps = scene.physics_substeps
        m = self.model
        self._tcp = m.site("tcp").id
        self._q_rest = READY_JOINTS.copy()
        self._q_low, self._q_high = m.jnt_range[:ARM_DOF, 0].copy(), m.jnt_range[:ARM_DOF, 1].copy()
        self._finger_qpos = [m.jnt_qposadr[m.joint(f"finger_joint{i}").id] for i in (1, 2)]
        self._bodies = {o.name: m.body(o.name).id for o in task.objects}
        self._free_qpos = {o.name: m.jnt_qposadr[m.body_jntadr[self._bodies[o.name]]]
                           for o in task.objects if m.body_jntnum[self._bodies[o.name]] == 1}
        self._free_qvel = {n: m.jnt_dofadr[m.body_jntadr[self._bodies[n]]] for n in self._free_qpos}
        self._mocap = {o.name: m.body_mocapid[self._bodies[o.name]] for o in task.objects
                       if m.body_mocapid[self._bodies[o.name]] >= 0}
        self._grasps = [m.equality(f"grasp_{o.name}").id for o in task.objects if o.attachment == "grasp"]
        self._reader = StateReader(m, self.data, self._tcp, self._bodies, tuple(self._finger_qpos))
        self._jacp = np.zeros((3, m.nv))
        self._jacr = np.zeros((3, m.nv))
        self._jac = np.zeros((6, ARM_DOF))
        self._err = np.zeros(6)
        self._low = np.array(task.workspace_low)
        self._high = np.array(task.workspace_high)
        self._target = np.zeros(3)
        self._ik_cache: dict[tuple[float, ...], np.ndarray] = {}

    # -- kinematics -------------------------------------------------------------------
    def _jacobian(self) -> np.ndarray:
        mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self._tcp)
        self._jac[:3] = self._jacp[:, :ARM_DOF]
        self._jac[3:] = self._jacr[:, :ARM_DOF]
        return self._jac

    def _pose_error(self, target: np.ndarray) -> np.ndarray:
        d, err = self.data, self._err
        err[:3] = target - d.site_xpos[self._tcp]
        err[3:] = ORIENTATION_GAIN * orientation_error(d.site_xmat[self._tcp].reshape(3, 3), HAND_DOWN)
        return err

    def _solve_ik(self, tcp: np.ndarray) -> np.ndarray:
        """Arm joints putting the TCP at ``tcp`` with the hand down (cached per target)."""
        key = tuple(np.round(tcp, 9))
        if key not in self._ik_cache:
            self._ik_cache[key] = solve_pose_ik(self.model, self.data, self._tcp, tcp, HAND_DOWN, self._q_rest,
                                                self._q_low, self._q_high, _ARM_INDEX, _ARM_INDEX)
        return self._ik_cache[key]

    # -- Backend interface -------------------------------------------------------------
    def reset(self, initial: InitialState) -> SimState:
        m, d = self.model, self.data
        q_arm = self._solve_ik(np.asarray(initial.tcp_pos))
        mujoco.mj_resetData(m, d)
        d.qpos[:ARM_DOF] = q_arm
        half = self.task.closed_finger_width() / 2
        for adr in self._finger_qpos:
            d.qpos[adr] = half
        d.ctrl[:ARM_DOF] = q_arm
        d.ctrl[ARM_DOF:ARM_DOF + 2] = half
        mujoco.mj_kinematics(m, d)
        tcp = d.site_xpos[self._tcp].copy()
        for obj in self.task.objects:
            if obj.attachment == "grasp":
                pos = tcp + np.asarray(obj.held_offset)
            elif obj.attachment == "rigid":
                continue
            else:
                pos = np.asarray(initial.object_pos[obj.name])
            if obj.name in self._mocap:
                d.mocap_pos[self._mocap[obj.name]] = pos
            else:
                place_free_body(d, self._free_qpos[obj.name], self._free_qvel[obj.name], pos,
                                initial.object_vel.get(obj.name))
        d.eq_active[self._grasps] = 1
        self._target = tcp
        mujoco.mj_forward(m, d)
        return self.read()

    def apply(self, command: Command) -> None:
        d = self.data
        velocity = np.asarray(command.tcp_velocity)
        self._target = np.minimum(np.maximum(self._target + velocity * self.task.dt, self._low), self._high)
        q = d.qpos[:ARM_DOF]
        # the servo-lag feed-forward rides in the task error: J⁺ is linear
        error = self._pose_error(self._target)
        error[:3] += SERVO_LAG * velocity
        dq = dls_step(self._jacobian(), error, NULL_SPACE_GAIN * (self._q_rest - q))
        d.ctrl[:ARM_DOF] = np.minimum(np.maximum(q + dq, self._q_low), self._q_high)
        d.ctrl[ARM_DOF:ARM_DOF + 2] = command.finger_width / 2
        if command.release and self._grasps and d.eq_active[self._grasps[0]]:
            d.eq_active[self._grasps] = 0
            mujoco.mj_step1(self.model, d)  # mj_step1 built the constraints: rebuild them without the grasp

    def advance(self) -> None:
        m, d = self.model, self.data
        warning = d.warning[_BADQACC]
        warnings_before = warning.number
        # A period ends on mj_step1 (positions and velocities of its last state: what reads
        # and the next command need) and the next one starts with mj_step2 (actuation and
        # integration, with the command just applied). n mj_steps, split where they join,
        # compute the same as before without refreshing the kinematics after every period.
        mujoco.mj_step2(m, d)
        if self.substeps > 1:
            mujoco.mj_step(m, d, nstep=self.substeps - 1)
        mujoco.mj_step1(m, d)
        if warning.number != warnings_before or not math.isfinite(d.qpos.sum()):  # NaN or inf anywhere
            raise SimulationError(f"MuJoCo rejected the accelerations at t = {d.time:.3f} s (unstable simulation)")

    def push(self, name: str, delta_velocity) -> None:
        if name not in self._free_qvel:
            raise ValueError(f"{name!r} is not a free object of {self.task.name}; free: {', '.join(self._free_qvel)}")
        adr = self._free_qvel[name]
        self.data.qvel[adr:adr + 3] += np.asarray(delta_velocity, float)
        mujoco.mj_step1(self.model, self.data)  # the velocity-dependent terms of the new velocity

    def snapshot(self) -> object:
        return copy.copy(self.data), self._target.copy()  # MjData's copy is whole, warm starts included

    def restore(self, snapshot: object) -> None:
        data, target = snapshot
        self.data = self._reader.data = copy.copy(data)  # the snapshot stays intact for the next restore
        self._target = target.copy()

    def read(self) -> SimState:
        return self._reader.read()
