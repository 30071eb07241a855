"""Differential inverse kinematics: turn a TCP target into arm joint targets.

Damped least squares on the 6-D pose error (hand kept pointing down) with a null-space
pull toward the ready pose. Written for a small budget, as it runs every control step: one
6x6 Cholesky solve through MuJoCo's C routines, no explicit pseudo-inverse."""
from __future__ import annotations

import mujoco
import numpy as np

DAMPING = 0.05
ORIENTATION_GAIN = 0.5
NULL_SPACE_GAIN = 0.05
_DAMPING_6 = DAMPING**2 * np.eye(6)


def orientation_error(current: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Small-angle rotation vector taking ``current`` to ``target`` (3x3, columns = axes):
    half the sum of column cross products, computed as the skew part of target·currentᵀ."""
    m = (target @ current.T).tolist()
    return 0.5 * np.array([m[2][1] - m[1][2], m[0][2] - m[2][0], m[1][0] - m[0][1]])


def dls_step(jacobian: np.ndarray, task_error: np.ndarray, posture: np.ndarray) -> np.ndarray:
    """``J⁺ (e − J p) + p``: the joint step reducing the 6-D ``task_error`` while moving
    along ``posture`` only in the Jacobian's null space (J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹)."""
    gram = jacobian @ jacobian.T + _DAMPING_6
    rhs = task_error - jacobian @ posture
    mujoco.mju_cholFactor(gram, 0.0)
    solved = np.empty(6)
    mujoco.mju_cholSolve(solved, gram, rhs)
    return jacobian.T @ solved + posture
