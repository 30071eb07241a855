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


def solve_pose_ik(model: mujoco.MjModel, data: mujoco.MjData, site: int, position: np.ndarray,
                  rotation: np.ndarray, seed: np.ndarray, low: np.ndarray, high: np.ndarray,
                  qpos_index: np.ndarray, dof_index: np.ndarray, iterations: int = 200) -> np.ndarray:
    """Arm joints (at ``qpos_index``) putting ``site`` at ``position`` with frame ``rotation``,
    by damped least squares from ``seed``; leaves them in ``data.qpos``. Shared by every
    adapter that runs on MuJoCo, whatever its robot model's naming.

    Raises ``ValueError`` when the pose is out of reach: a task's start must be reachable."""
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    jac, err = np.zeros((6, len(dof_index))), np.zeros(6)
    data.qpos[qpos_index] = seed
    for _ in range(iterations):
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        err[:3] = position - data.site_xpos[site]
        err[3:] = orientation_error(data.site_xmat[site].reshape(3, 3), rotation)
        if np.linalg.norm(err) < 1e-5:
            return data.qpos[qpos_index].copy()
        mujoco.mj_jacSite(model, data, jacp, jacr, site)
        jac[:3], jac[3:] = jacp[:, dof_index], jacr[:, dof_index]
        # no null-space pull here: the seed pose shapes the solution instead
        dq = dls_step(jac, err, np.zeros(len(dof_index)))
        data.qpos[qpos_index] = np.clip(data.qpos[qpos_index] + dq, low, high)
    raise ValueError(f"TCP start {position} is unreachable with the hand pointing down (error {np.linalg.norm(err):.3g})")
