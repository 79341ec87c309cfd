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
    rot: np.ndarray = yaw @ base
    return rot


def levelling_rotvec(up: np.ndarray, max_rad: float) -> np.ndarray:
    """Rotation vector [rad] (world) turning ``up`` toward world z, by at most ``max_rad``."""
    axis = np.cross(up, np.array([0.0, 0.0, 1.0]))
    s = float(np.linalg.norm(axis))
    if s < 1e-9:
        return np.zeros(3)
    return axis / s * min(float(np.arctan2(s, float(up[2]))), max_rad)


def rotation_error(r_goal: np.ndarray, r_now: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Rotation vector (world frame) [rad] that turns ``r_now`` into ``r_goal``, into
    ``out`` (a contiguous 3-vector) if given."""
    r_err = np.empty((3, 3))
    mujoco.mju_mulMatMatT(r_err, np.ascontiguousarray(r_goal), np.ascontiguousarray(r_now))
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, r_err.reshape(-1))
    v = np.empty(3) if out is None else out
    mujoco.mju_quat2Vel(v, q, 1.0)
    return v


_Q_LO = np.array([a for a, _ in JOINT_LIMITS_RAD]) + 1e-3  # the IK's joint range [rad], a little inside
_Q_HI = np.array([b for _, b in JOINT_LIMITS_RAD]) - 1e-3


def _dls_step(jac: np.ndarray, e: np.ndarray, to_posture: np.ndarray, a_damped: np.ndarray, a_exact: np.ndarray,
              y: np.ndarray) -> np.ndarray:
    """One damped least-squares step [rad] toward the pose error ``e``, plus a pull toward
    the posture (``to_posture``: posture minus q) in the task's exact null space; at most
    0.2 rad on any joint. ``a_damped``, ``a_exact``, ``y``: scratch of the 6x6 systems."""
    np.matmul(jac, jac.T, out=a_exact)
    a_damped[:] = a_exact
    a_damped.flat[::7] += 1e-4  # damping of the task step
    mujoco.mju_cholFactor(a_damped, 0.0)
    mujoco.mju_cholSolve(y, a_damped, e)
    dq: np.ndarray = jac.T @ y
    # The posture pull projected onto the exact null space (I - J^T (J J^T)^-1 J):
    # no leak into the task. mindiag keeps the factor finite at a singularity.
    v = 0.1 * to_posture
    mujoco.mju_cholFactor(a_exact, 1e-12)
    mujoco.mju_cholSolve(y, a_exact, jac @ v)
    dq += v - jac.T @ y
    step = max(map(abs, dq.tolist()))
    if step > 0.2:
        dq *= 0.2 / step
    return dq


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
    scratch: mujoco.MjData | None = None,
) -> np.ndarray:
    """Arm joint angles [rad] that put the TCP site at (``pos_m``, ``rot``).

    A damped least-squares iteration with a small null-space pull toward ``posture``
    (home by default), within the joint limits. ``scratch`` (an ``MjData`` of ``model``
    whose state may be overwritten) saves allocating one per call (~1 ms). Raises
    :class:`StagingError` if the pose is not reached.

    The 6x6 systems are solved with MuJoCo's dense Cholesky helpers (a few us each,
    where a numpy ``solve``/``pinv`` of this size costs 30-80 us): a solve runs inside a
    control tick in real time, at the start of every joint-space move.
    """
    from .world import compact_index  # (world does not import this module)

    data = mujoco.MjData(model) if scratch is None else scratch
    data.qpos[:] = qpos_template
    qpos, dofs = compact_index(arm_qpos_adr), compact_index(arm_dof_adr)  # views where contiguous
    q = np.array(q_init, dtype=float)
    q_post = np.array(HOME_QPOS if posture is None else posture)
    pos_goal = np.ascontiguousarray(pos_m, dtype=float)
    rot_goal = np.ascontiguousarray(rot, dtype=float)
    site_pos, site_mat = data.site_xpos[site_id], data.site_xmat[site_id].reshape(3, 3)
    jacp = np.zeros((3, model.nv))
    jacr = np.zeros((3, model.nv))
    jac = np.zeros((6, 7))
    e = np.zeros(6)
    e_pos, e_rot = e[:3], e[3:]
    a_damped = np.zeros((6, 6))
    a_exact = np.zeros((6, 6))
    y = np.zeros(6)
    err_p = err_r = np.inf
    for _ in range(max_iters):
        data.qpos[qpos] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mju_sub3(e_pos, pos_goal, site_pos)
        rotation_error(rot_goal, site_mat, out=e_rot)
        err_p, err_r = mujoco.mju_norm3(e_pos), mujoco.mju_norm3(e_rot)
        if err_p < tol_m and err_r < tol_rad:
            return q
        mujoco.mj_jacSite(model, data, jacp, jacr, site_id)
        jac[:3], jac[3:] = jacp[:, dofs], jacr[:, dofs]
        q = np.clip(q + _dls_step(jac, e, q_post - q, a_damped, a_exact, y), _Q_LO, _Q_HI)
    raise StagingError(
        f"IK did not reach the TCP pose {np.round(pos_m, 4).tolist()} "
        f"(residual {err_p * 1000:.2f} mm, {np.degrees(err_r):.2f} deg)"
    )
