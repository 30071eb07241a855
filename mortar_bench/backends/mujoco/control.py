"""Differential inverse kinematics: turn a TCP target into arm joint targets.

Damped least squares on the 6-D pose error (hand kept pointing down) with a null-space
pull toward the ready pose, plus velocity feed-forward so that the joint servos' damping
does not make the TCP lag its target by kv/kp seconds."""
from __future__ import annotations

import numpy as np

DAMPING = 0.05
ORIENTATION_GAIN = 0.5
NULL_SPACE_GAIN = 0.05


def orientation_error(current: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Small-angle rotation vector taking ``current`` to ``target`` (both 3x3, columns = axes)."""
    return 0.5 * (np.cross(current[:, 0], target[:, 0]) + np.cross(current[:, 1], target[:, 1])
                  + np.cross(current[:, 2], target[:, 2]))


def dls_step(
    jacobian: np.ndarray, pose_error: np.ndarray, q: np.ndarray, q_rest: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Joint step for ``pose_error`` and the pseudo-inverse used (for feed-forward)."""
    jjt = jacobian @ jacobian.T
    jjt[np.diag_indices_from(jjt)] += DAMPING**2
    pinv = np.linalg.solve(jjt, jacobian).T
    null = np.eye(q.shape[0]) - pinv @ jacobian
    return pinv @ pose_error + null @ (NULL_SPACE_GAIN * (q_rest - q)), pinv
