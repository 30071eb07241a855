"""One task as a robosuite environment: robosuite's Panda, its OSC controller and objects,
an empty arena whose floor is the work surface at the robot base's height, as in the
suite's other adapters (a table would move every task coordinate)."""
from __future__ import annotations

from collections import OrderedDict

import numpy as np
from robosuite.controllers import load_composite_controller_config
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
from robosuite.models.arenas import EmptyArena
from robosuite.models.grippers import register_gripper
from robosuite.models.grippers.panda_gripper import PandaGripperBase
from robosuite.models.tasks import ManipulationTask
from robosuite.utils.mjcf_utils import array_to_string, find_elements, new_element
from scipy.spatial.transform import Rotation

from mortar_bench.backends.robosuite.objects import build_object
from mortar_bench.tasks.spec import TaskSpec

#: robosuite's grip site pointing down with the fingers closing along world y: its gripper
#: frame is turned a quarter about z from Franka's hand frame (columns = site axes)
HAND_DOWN = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
#: (w, x, y, z) of a world-aligned frame seen from the downward grip site
WORLD_IN_SITE_WXYZ = np.roll(Rotation.from_matrix(HAND_DOWN.T).as_quat(), 1)
#: finger travel of robosuite's Panda gripper: each finger 0–4 cm
FINGER_STROKE = 0.04
PHYSICS_SUBSTEPS = 4  # 1/240 s (PyBullet's step): robosuite's controller runs every physics step, so half the 1/480 s cost; the scripted controller and the tracking are unchanged


@register_gripper
class WidthPandaGripper(PandaGripperBase):
    """robosuite's Panda gripper with one action, the opening: −1 closed, +1 open (8 cm).
    Its stock ``PandaGripper`` steps toward open or closed at a fixed rate; a task's finger
    rule commands a width (just wider than a held object), so the adapter drives both
    fingers to it through robosuite's gripper controller."""

    def format_action(self, action):
        return np.array([action[0], -action[0]])

    @property
    def dof(self):
        return 1


def width_action(width: float) -> float:
    """The gripper action that opens the fingers to ``width`` metres."""
    return float(np.clip(width / FINGER_STROKE - 1.0, -1.0, 1.0))


#: OSC stiffness: the top of robosuite's own kp range. Following 0.5 m/s (with the adapter's
#: lead), the default 150 lags the target by up to 21 mm and overshoots a stop by 28 mm; 300
#: lags by 14 mm and overshoots by 21 mm (MuJoCo's adapter: 5 mm; PyBullet's: 8 mm)
OSC_KP = 300


def controller_config() -> dict:
    """robosuite's default Panda controller (BASIC composite, OSC_POSE arm) taking absolute
    targets in the base frame: the adapter integrates the TCP velocity itself, as the other
    adapters do, and holds the hand down with the orientation target (position-only OSC lets
    a held tray's weight tip the hand)."""
    config = load_composite_controller_config(controller="BASIC", robot="Panda")
    arm = config["body_parts"]["right"]
    arm.update(input_type="absolute", input_ref_frame="base", kp=OSC_KP)
    return config


class TaskEnv(ManipulationEnv):
    """A ``ManipulationEnv`` holding one task's scene. The suite drives it through ``step``
    with its own time limit and seeding (``ignore_done``, no ``GymWrapper``), and reads the
    simulator state itself, so robosuite's observables are not set up."""

    def __init__(self, task: TaskSpec) -> None:
        self.task = task
        self.task_objects = {o.name: build_object(o) for o in task.objects}
        super().__init__(
            robots="Panda", gripper_types="WidthPandaGripper", base_types="NullMount",
            controller_configs=controller_config(), control_freq=task.control_hz, horizon=task.horizon,
            ignore_done=True, hard_reset=False, has_renderer=False, has_offscreen_renderer=False,
            use_camera_obs=False, lite_physics=True,
        )

    @property
    def gripper(self):
        return self.robots[0].gripper["right"]

    @property
    def eef_body(self) -> str:
        return self.gripper.naming_prefix + "eef"

    def _load_model(self) -> None:
        super()._load_model()
        robot_model = self.robots[0].robot_model
        robot_model.set_base_xpos([0.0, 0.0, 0.0])
        eef = find_elements(robot_model.worldbody, "body", {"name": self.eef_body}, return_first=True)
        loose = []
        for spec in self.task.objects:
            obj = self.task_objects[spec.name]
            if spec.attachment == "rigid":
                body = obj.get_obj()
                body.set("pos", array_to_string(HAND_DOWN.T @ np.asarray(spec.held_offset)))
                body.set("quat", array_to_string(WORLD_IN_SITE_WXYZ))
                eef.append(body)
                robot_model.merge_assets(obj)
            else:
                loose.append(obj)
        self.model = ManipulationTask(mujoco_arena=EmptyArena(), mujoco_robots=[robot_model], mujoco_objects=loose)
        for spec in self.task.objects:
            if spec.attachment == "grasp":
                relpose = np.concatenate([HAND_DOWN.T @ np.asarray(spec.held_offset), WORLD_IN_SITE_WXYZ])
                self.model.equality.append(new_element(
                    "weld", name=f"grasp_{spec.name}", body1=self.eef_body,
                    body2=self.task_objects[spec.name].root_body, relpose=array_to_string(relpose)))

    def initialize_time(self, control_freq) -> None:
        super().initialize_time(control_freq)
        self.model_timestep = self.control_timestep / PHYSICS_SUBSTEPS
        if int(self.control_timestep / self.model_timestep) != PHYSICS_SUBSTEPS:
            raise ValueError(f"control period {self.control_timestep} s is not {PHYSICS_SUBSTEPS} physics steps")
        self.sim.model.opt.timestep = self.model_timestep

    def _setup_observables(self) -> OrderedDict:
        return OrderedDict()

    def reward(self, action=None) -> float:
        return 0.0  # the task layer computes rewards from the simulator state
