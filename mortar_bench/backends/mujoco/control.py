"""Differential inverse kinematics: turn a TCP target into arm joint targets.

Damped least squares on the 6-D pose error (hand kept pointing down) with a null-space
pull toward the ready pose, plus velocity feed-forward so that the joint servos' damping
does not make the TCP lag its target by kv/kp seconds. Written for a ~20 µs budget: this
runs every control step."""
from __future__ import annotations

import numpy as np

DAMPING = 0.05
ORIENTATION_GAIN = 0.5
NULL_SPACE_GAIN = 0.05
_DAMPING_6 = DAMPING**2 * np.eye(6)


def orientation_error(current: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Small-angle rotation vector taking ``current`` to ``target`` (3x3, columns = axes):
    half the sum of column cross products, computed as the skew part of target·currentᵀ."""
    m = target @ current.T
    return 0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])


def dls_step(
    jacobian: np.ndarray, pose_error: np.ndarray, q: np.ndarray, q_rest: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Joint step for ``pose_error`` and the pseudo-inverse used (for feed-forward)."""
    pinv = np.linalg.solve(jacobian @ jacobian.T + _DAMPING_6, jacobian).T
    posture = NULL_SPACE_GAIN * (q_rest - q)
    return pinv @ (pose_error - jacobian @ posture) + posture, pinv
