"""Inverse kinematics of the TCP by damped least squares on a scratch copy of the state."""
from __future__ import annotations

import mujoco
import numpy as np

from .errors import StagingError
from .models.panda import HOME_QPOS, JOINT_LIMITS_RAD

__all__ = ["levelling_rotvec", "rotation_error", "solve_tcp_ik", "tcp_down_rot"]


def tcp_down_rot(yaw_rad: float = 0.0) -> np.ndarray:
    """TCP rotation pointing straight down with the pinch axis (TCP y) along world y, yawed."""
    base = np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    yaw = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return yaw @ base


def levelling_rotvec(up: np.ndarray, max_rad: float) -> np.ndarray:
    """Rotation vector [rad] (world) turning ``up`` toward world z, by at most ``max_rad``."""
    axis = np.cross(up, np.array([0.0, 0.0, 1.0]))
    s = float(np.linalg.norm(axis))
    if s < 1e-9:
        return np.zeros(3)
    return axis / s * min(float(np.arctan2(s, float(up[2]))), max_rad)


def rotation_error(r_goal: np.ndarray, r_now: np.ndarray) -> np.ndarray:
    """Rotation vector (world frame) [rad] that turns ``r_now`` into ``r_goal``."""
    r_err = np.empty((3, 3))
    mujoco.mju_mulMatMatT(r_err, np.ascontiguousarray(r_goal), np.ascontiguousarray(r_now))
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, r_err.reshape(-1))
    v = np.empty(3)
    mujoco.mju_quat2Vel(v, q, 1.0)
    return v


def solve_tcp_ik(
    model: mujoco.MjModel,
    qpos_template: np.ndarray,
    arm_qpos_adr: np.ndarray,
    arm_dof_adr: np.ndarray,
    site_id: int,
    pos_m: np.ndarray,
    rot: np.ndarray,
    q_init: np.ndarray,
    *,
    posture: np.ndarray | None = None,
    tol_m: float = 1e-5,
    tol_rad: float = 1e-4,
    max_iters: int = 200,
) -> np.ndarray:
    """Arm joint angles [rad] that put the TCP site at (``pos_m``, ``rot``).

    A damped least-squares iteration with a small null-space pull toward ``posture``
    (home by default), within the joint limits. Raises :class:`StagingError` if the
    pose is not reached.
    """
    data = mujoco.MjData(model)
    data.qpos[:] = qpos_template
    q = np.array(q_init, dtype=float)
    lo = np.array([a for a, _ in JOINT_LIMITS_RAD]) + 1e-3
    hi = np.array([b for _, b in JOINT_LIMITS_RAD]) - 1e-3
    q_post = np.array(HOME_QPOS if posture is None else posture)
    jacp = np.zeros((3, model.nv))
    jacr = np.zeros((3, model.nv))
    err_p = err_r = np.inf
    for _ in range(max_iters):
        data.qpos[arm_qpos_adr] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        x = data.site_xpos[site_id]
        r = data.site_xmat[site_id].reshape(3, 3)
        e = np.concatenate([pos_m - x, rotation_error(rot, r)])
        err_p, err_r = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
        if err_p < tol_m and err_r < tol_rad:
            return q
        mujoco.mj_jacSite(model, data, jacp, jacr, site_id)
        jac = np.vstack([jacp[:, arm_dof_adr], jacr[:, arm_dof_adr]])
        lam = 1e-4
        jjt = jac @ jac.T + lam * np.eye(6)
        dq = jac.T @ np.linalg.solve(jjt, e)
        null = np.eye(7) - np.linalg.pinv(jac) @ jac  # exact null space: no leak into the task
        dq += null @ (0.1 * (q_post - q))
        step = float(np.max(np.abs(dq)))
        if step > 0.2:
            dq *= 0.2 / step
        q = np.clip(q + dq, lo, hi)
    raise StagingError(
        f"IK did not reach the TCP pose {np.round(pos_m, 4).tolist()} "
        f"(residual {err_p * 1000:.2f} mm, {np.degrees(err_r):.2f} deg)"
    )
