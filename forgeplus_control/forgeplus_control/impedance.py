"""Task-space impedance control of the TCP at 120 Hz, behind the ForceClamp.

The commanded Cartesian force is the spring-damper toward the target plus the skill's
force command ``F_cmd``; the clamp saturates that whole force to ``F_max`` (and 120 N)
and the resulting torques are held over the tick's physics steps. Diagonal Cartesian stiffness (about 300/300/1500 N/m and
30 N m/rad inserted the held gear cleanly when this world was first measured); a
mass-matrix-weighted law coupled the push sideways, so this law is J^T-based with
gravity and Coriolis compensation from the model and a null-space posture term.
The skill moves the target by bounded deltas per control tick, and the target's stretch
from the TCP is bounded too (as Factory/FORGE clamp the impedance target to within a
threshold of the fingertip, Isaac Lab ``factory_env``'s ``pos_threshold``): at most
``max_stretch_lateral_m`` sideways and ``max_stretch_down_m`` below the TCP. Without it
the target integrated a skill's deltas while the part was stuck (a learned skill, which
does not see the target, ran it 10-23 mm below and 20 mm beside a wedged gear; the
release of the wedge then dropped the arm onto the seat at 35 N under a 10 N ceiling,
docs/findings-skill.md). The bounds sit above everything the scripted expert asks
(measured: at most 8.9 mm sideways and 5.8 mm down over the gear and bottle tasks), and
upward (away from contact, the retracts) the target is free.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from forgeplus_sim.kinematics import rotation_error
from forgeplus_sim.world import Observation, World, compact_index

from .clamp import ForceClamp
from .errors import ControlError

__all__ = ["ImpedanceGains", "ImpedanceController", "default_gains"]


@dataclass(frozen=True)
class ImpedanceGains:
    """Gains and bounds. Stiffness [N/m], [N m/rad]; damping [N s/m], [N m s/rad]."""

    kp_pos: tuple[float, float, float] = (300.0, 300.0, 1500.0)
    kp_rot: float = 30.0
    damping_mass_kg: float = 2.0  # damping = 2 sqrt(k m): about critical for this mass
    damping_inertia_kgm2: float = 0.04
    max_step_pos_m: float = 0.002  # bounded motion of the target per control tick
    max_step_rot_rad: float = 0.02
    max_stretch_lateral_m: float = 0.010  # the target at most this far beside the TCP (3 N at 300 N/m)
    max_stretch_down_m: float = 0.006  # and at most this far below it (9 N at 1500 N/m); upward: free
    max_moment_nm: float = 5.0
    kp_null: float = 10.0  # posture [N m/rad] in the null space
    kd_null: float = 2.0

    def __post_init__(self) -> None:
        vals = (*self.kp_pos, self.kp_rot, self.damping_mass_kg, self.max_step_pos_m, self.max_step_rot_rad,
                self.max_stretch_lateral_m, self.max_stretch_down_m)
        if not all(np.isfinite(v) and v > 0 for v in vals):
            raise ControlError(f"impedance gains must be finite and positive, got {self}")


def default_gains() -> ImpedanceGains:
    """A fresh default set of gains."""
    return ImpedanceGains()


def _finite3(v: np.ndarray) -> tuple[float, float, float]:
    """The three components of ``v`` as floats, NaN and inf replaced by 0 (no motion from undefined input)."""
    x, y, z = np.asarray(v, dtype=float).reshape(3).tolist()
    return (x if math.isfinite(x) else 0.0, y if math.isfinite(y) else 0.0, z if math.isfinite(z) else 0.0)


class ImpedanceController:
    """TCP impedance around a target pose; :meth:`tick` steps the world one control tick."""

    def __init__(self, world: World, clamp: ForceClamp, gains: ImpedanceGains | None = None) -> None:
        self.world = world
        self.clamp = clamp
        self.gains = default_gains() if gains is None else gains
        g = self.gains
        self._kp = np.array(g.kp_pos)
        self._kd = 2.0 * np.sqrt(self._kp * g.damping_mass_kg)
        self._kp_f = tuple(self._kp.tolist())
        self._kd_f = tuple(self._kd.tolist())
        self._kr = g.kp_rot
        self._dr = 2.0 * np.sqrt(g.kp_rot * g.damping_inertia_kgm2)
        self._jac6 = np.zeros((6, world.model.nv))  # TCP Jacobian; rows: translational, rotational
        self._jft6 = np.zeros((6, world.model.nv))  # at the F/T site (payload compensation)
        self._y6 = np.zeros(6)
        self._w6 = np.zeros(6)
        self._p6 = np.zeros(6)
        self._dofs = compact_index(world.arm_dof_adr)  # views instead of copies
        self.target_pos_m, self.target_rot = world.tcp_pose()
        self.posture_q = world.arm_q()
        self.f_cmd_n = np.zeros(3)
        self.last_force_n = np.zeros(3)  # the clamped force of the last tick
        self.last_asked_n = (0.0, 0.0, 0.0)  # what the law asked for in it, before the clamp
        self.law_ticks = 0  # ticks this law drove

    def anchor(self) -> None:
        """Take the current TCP pose and joint angles as target and posture (no jump)."""
        self.target_pos_m, self.target_rot = self.world.tcp_pose()
        self.posture_q = self.world.arm_q()

    def command(self, dpos_m: np.ndarray, drot_rad: np.ndarray, f_cmd_n: np.ndarray) -> None:
        """Move the target by bounded deltas (world frame), keep it within the stretch
        bounds of the TCP, and set the force command."""
        g = self.gains
        px, py, pz = _finite3(dpos_m)
        n = math.hypot(px, py, pz)
        if n > g.max_step_pos_m:
            k = g.max_step_pos_m / n
            px, py, pz = px * k, py * k, pz * k
        self.target_pos_m = self._stretch_bounded(self.target_pos_m + (px, py, pz))
        rx, ry, rz = _finite3(drot_rad)
        a = math.hypot(rx, ry, rz)
        if a > 0:
            q = np.empty(4)
            mujoco.mju_axisAngle2Quat(q, np.array((rx / a, ry / a, rz / a)), min(a, g.max_step_rot_rad))
            r = np.empty(9)
            mujoco.mju_quat2Mat(r, q)
            self.target_rot = r.reshape(3, 3) @ self.target_rot
        self.f_cmd_n = np.array(f_cmd_n, dtype=float).reshape(3)  # the clamp handles non-finite values

    def _stretch_bounded(self, target: np.ndarray) -> np.ndarray:
        """``target`` moved (if need be) to within the stretch bounds of the current TCP."""
        g = self.gains
        tcp = self.world.data.site_xpos[self.world.tcp_site_id]
        dx, dy = float(target[0] - tcp[0]), float(target[1] - tcp[1])
        side = math.hypot(dx, dy)
        below = float(tcp[2] - target[2])
        if side <= g.max_stretch_lateral_m and below <= g.max_stretch_down_m:
            return target
        out = np.array(target, dtype=float)
        if side > g.max_stretch_lateral_m:
            k = g.max_stretch_lateral_m / side
            out[0], out[1] = tcp[0] + dx * k, tcp[1] + dy * k
        if below > g.max_stretch_down_m:
            out[2] = tcp[2] - g.max_stretch_down_m
        return out

    def law(self, world: World) -> np.ndarray:
        """Joint torques [N m] for this control tick.

        The world evaluates it once per tick on fresh kinematics and holds the torques
        over the substeps (``World.step(law, hold=True)``; :meth:`tick` does that), so
        the clamped force is the force of every physics step of the tick.
        """
        m, d = world.model, world.data
        dofs = self._dofs
        site = world.tcp_site_id
        mujoco.mj_jacSite(m, d, self._jac6[:3], self._jac6[3:], site)
        jac = self._jac6[:, dofs]  # (6, 7)
        qd = d.qvel[dofs]
        # 3-vectors in plain floats (numpy's per-call cost dominates at this size)
        v = (jac @ qd).tolist()
        (kx, ky, kz), (cx, cy, cz) = self._kp_f, self._kd_f
        (tx, ty, tz), (x0, x1, x2) = self.target_pos_m.tolist(), d.site_xpos[site].tolist()
        f0, f1, f2 = self.f_cmd_n.tolist()
        asked = (kx * (tx - x0) - cx * v[0] + f0, ky * (ty - x1) - cy * v[1] + f1, kz * (tz - x2) - cz * v[2] + f2)
        force = self.clamp.clamp(np.array(asked))
        self.last_force_n, self.last_asked_n = force, asked
        self.law_ticks += 1
        e0, e1, e2 = rotation_error(self.target_rot, d.site_xmat[site].reshape(3, 3)).tolist()
        kr, dr = self._kr, self._dr
        m0, m1, m2 = kr * e0 - dr * v[3], kr * e1 - dr * v[4], kr * e2 - dr * v[5]
        mn = math.hypot(m0, m1, m2)
        if mn > self.gains.max_moment_nm:
            k = self.gains.max_moment_nm / mn
            m0, m1, m2 = m0 * k, m1 * k, m2 * k
        posture = self.gains.kp_null * (self.posture_q - d.qpos[world.arm_qpos_adr]) - self.gains.kd_null * qd
        # Posture torque projected into the null space of the TCP Jacobian,
        # (I - J^T (J J^T)^-1 J) posture, with MuJoCo's Cholesky (6 x 6, a tiny damping).
        jjt = jac @ jac.T
        jjt.flat[::7] += 1e-9
        mujoco.mju_cholFactor(jjt, 0.0)
        mujoco.mju_cholSolve(self._y6, jjt, jac @ posture)
        # Load compensation of the tared payload (gravity, like qfrc_bias): outside the
        # clamp, which bounds what the arm pushes on the world, not what it holds.
        f_pay, t_pay = world.payload_wrench()
        mujoco.mj_jacSite(m, d, self._jft6[:3], self._jft6[3:], world.ft_site_id)
        self._w6[:] = (*force.tolist(), m0, m1, m2)
        self._p6[:3] = f_pay
        self._p6[3:] = t_pay
        tau: np.ndarray = jac.T @ (self._w6 - self._y6) + posture + d.qfrc_bias[dofs] - self._jft6[:, dofs].T @ self._p6
        return tau

    def tick(self) -> Observation:
        """One control tick of the world on this law (torques held over the substeps)."""
        return self.world.step(self.law, hold=True)
