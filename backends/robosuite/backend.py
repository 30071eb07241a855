"""robosuite adapter: robosuite's Panda under its operational-space controller, task
objects from robosuite's object classes, driven step by step with the suite's own clock."""
from __future__ import annotations

import math

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from mortar_bench.backends.base import Backend, SimulationError
from mortar_bench.backends.mujoco.control import solve_pose_ik
from mortar_bench.backends.mujoco.state import StateReader, place_free_body
from mortar_bench.backends.panda import JOINT_HIGH, JOINT_LOW, READY_JOINTS
from mortar_bench.backends.robosuite.env import HAND_DOWN, TaskEnv, width_action
from mortar_bench.backends.robosuite.objects import moves
from mortar_bench.tasks.spec import Command, InitialState, SimState, TaskSpec

_BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)
_HAND_DOWN_ROTVEC = Rotation.from_matrix(HAND_DOWN).as_rotvec()


class RobosuiteBackend(Backend):
    name = "robosuite"

    def __init__(self, task: TaskSpec) -> None:
        super().__init__(task)
        self.env = TaskEnv(task)
        self._bind()
        self._low, self._high = np.array(task.workspace_low), np.array(task.workspace_high)
        self._target = np.zeros(3)
        self._action = np.zeros(self.env.action_dim)
        self._action[3:6] = _HAND_DOWN_ROTVEC
        self._ik_cache: dict[tuple[float, ...], np.ndarray] = {}

    def _bind(self) -> None:
        """Ids and views into robosuite's simulation (raw MuJoCo model and data)."""
        env = self.env
        self.model, self.data = env.sim.model._model, env.sim.data._data
        m, robot = self.model, env.robots[0]
        self._tcp = m.site(env.gripper.important_sites["grip_site"]).id
        self._arm_qpos = np.array(robot._ref_joint_pos_indexes)
        self._arm_dof = np.array(robot._ref_joint_vel_indexes)
        fingers = self._fingers = robot._ref_gripper_joint_pos_indexes["right"]
        self._bodies = {o.name: m.body(env.task_objects[o.name].root_body).id for o in self.task.objects}
        self._free_qpos = {o.name: m.jnt_qposadr[m.joint(env.task_objects[o.name].joints[0]).id]
                           for o in self.task.objects if moves(o)}
        self._free_qvel = {o.name: m.jnt_dofadr[m.joint(env.task_objects[o.name].joints[0]).id]
                           for o in self.task.objects if moves(o)}
        self._grasps = [m.equality(f"grasp_{o.name}").id for o in self.task.objects if o.attachment == "grasp"]
        self._reader = StateReader(m, self.data, self._tcp, self._bodies, (fingers[0], fingers[1]), (1.0, -1.0))
        arm = robot.composite_controller.part_controllers["right"]
        #: lead of the position target that cancels OSC's steady lag behind a moving target
        #: (its damping pulls toward zero velocity: kd/kp seconds of travel)
        self._lead = float(arm.kd[0] / arm.kp[0])

    def _start_joints(self, tcp: np.ndarray) -> np.ndarray:
        key = tuple(np.round(tcp, 9))
        if key not in self._ik_cache:
            self._ik_cache[key] = solve_pose_ik(self.model, self.data, self._tcp, tcp, HAND_DOWN, READY_JOINTS,
                                                JOINT_LOW, JOINT_HIGH, self._arm_qpos, self._arm_dof)
        return self._ik_cache[key]

    # -- Backend interface --------------------------------------------------------------
    def reset(self, initial: InitialState) -> SimState:
        env, m, d = self.env, self.model, self.data
        env.robots[0].init_qpos = self._start_joints(np.asarray(initial.tcp_pos))
        env.reset()
        half = self.task.closed_finger_width() / 2
        d.qpos[self._fingers] = (half, -half)
        mujoco.mj_kinematics(m, d)
        tcp = d.site_xpos[self._tcp].copy()
        for obj in self.task.objects:
            if obj.attachment == "rigid":
                continue
            pos = tcp + np.asarray(obj.held_offset) if obj.attachment == "grasp" else np.asarray(initial.object_pos[obj.name])
            if obj.name in self._free_qpos:
                place_free_body(d, self._free_qpos[obj.name], self._free_qvel[obj.name], pos,
                                initial.object_vel.get(obj.name))
            else:  # fixed objects and markers have no joint: their body sits where the model says
                m.body_pos[self._bodies[obj.name]] = pos
        d.eq_active[self._grasps] = 1
        self._target = tcp
        self._action[6] = width_action(self.task.closed_finger_width())
        mujoco.mj_forward(m, d)
        return self.read()

    def apply(self, command: Command) -> None:
        velocity = np.asarray(command.tcp_velocity)
        self._target = np.minimum(np.maximum(self._target + velocity * self.task.dt, self._low), self._high)
        self._action[:3] = self._target + self._lead * velocity
        self._action[6] = width_action(command.finger_width)
        if command.release and self._grasps:
            self.data.eq_active[self._grasps] = 0

    def advance(self) -> None:
        d = self.data
        warning = d.warning[_BADQACC]
        before = warning.number
        self.env.step(self._action)
        if warning.number != before or not math.isfinite(d.qpos.sum()):
            raise SimulationError(f"MuJoCo rejected the accelerations at t = {d.time:.3f} s (unstable simulation)")
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        mujoco.mj_comVel(self.model, d)

    def push(self, name: str, delta_velocity) -> None:
        if name not in self._free_qvel:
            raise ValueError(f"{name!r} is not a free object of {self.task.name}; free: {', '.join(self._free_qvel)}")
        adr = self._free_qvel[name]
        self.data.qvel[adr:adr + 3] += np.asarray(delta_velocity, float)

    def read(self) -> SimState:
        return self._reader.read()

    def close(self) -> None:
        self.env.close()
