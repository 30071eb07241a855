"""Franka Emika Panda facts every adapter shares, so that all backends agree on the robot.

Joint limits are Franka's datasheet values (the same as MuJoCo Menagerie); some URDFs
carry older, wider ones, so adapters clamp joint targets to these."""
from __future__ import annotations

import numpy as np

from mortar_bench.tasks.spec import ObjectSpec

#: "ready" pose: IK seed and null-space posture
READY_JOINTS = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
JOINT_LOW = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
JOINT_HIGH = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
ARM_DOF = 7
#: tool-centre point (centre of the finger pads) in the hand frame: Franka's standard TCP
TCP_IN_HAND = np.array([0.0, 0.0, 0.1034])
#: the orientation every task holds: hand pointing down, fingers closing along world y.
#: Columns are the hand's x, y, z axes in the base frame (a half turn about x).
HAND_DOWN = np.diag([1.0, -1.0, -1.0])
#: quaternion (w, x, y, z) of a world-aligned frame seen from the downward hand
WORLD_IN_HAND_WXYZ = np.array([0.0, 1.0, 0.0, 0.0])


def held_pose_in_hand(obj: ObjectSpec) -> np.ndarray:
    """Position in the hand frame of an object held ``held_offset`` (world axes) from the TCP."""
    return TCP_IN_HAND + HAND_DOWN.T @ np.asarray(obj.held_offset)


def hand_target(tcp_target: np.ndarray) -> np.ndarray:
    """Hand-frame origin that puts the TCP at ``tcp_target`` with the hand pointing down."""
    return tcp_target - HAND_DOWN @ TCP_IN_HAND
