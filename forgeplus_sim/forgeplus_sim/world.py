"""The world: one compiled scene, stepped per 120 Hz control tick over physics substeps.

The world knows physics and sensing only. Controllers hand it an arm torque law and a
grip command; the world evaluates the law at every physics substep (joint drives of
staging, 960 Hz) or once per tick with its torques held (the 120 Hz impedance
controller). It never reads breaking forces.

Its length (about 350 lines) is the one class every other part shares: the model, the
indices into it, stepping, sensing and observing. Its parts are elsewhere (the physics
of a tick, :mod:`.physics`; contacts, :mod:`.sensing`; staging, :mod:`.staging`).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from .config import WorldConfig
from .errors import ConfigError
from .physics import LocalPhysics, Physics
from .models.panda import HOME_QPOS, JOINT_NAMES, TORQUE_LIMITS_NM
from .registry import gripper_model, task_model, world_xml
from .scene import FT_SITE
from .sensing import (
    GEOM_ARM,
    GEOM_ENV,
    GEOM_GRIPPER,
    GEOM_OTHER,
    GEOM_PAD,
    GEOM_PART,
    ContactAccumulator,
    ContactReport,
    FtCompensator,
)

__all__ = ["ArmTorqueLaw", "Observation", "Truth", "World", "compact_index", "quat_tilt_rad"]

# Called with the world (per substep, or once per tick with hold); returns 7 joint torques [N m].
ArmTorqueLaw = Callable[["World"], np.ndarray]


@dataclass(frozen=True)
class Observation:
    """What the fast loop may see at one tick (with the configured noise)."""

    time_s: float
    q_rad: np.ndarray  # (7,)
    qd_rad_s: np.ndarray  # (7,)
    ee_pos_m: np.ndarray  # (3,) TCP position, world
    ee_quat: np.ndarray  # (4,) TCP orientation (w, x, y, z), world
    ft_force_n: np.ndarray  # (3,) external force on the tool, world, compensated
    ft_torque_nm: np.ndarray  # (3,) external torque about the F/T site, world, compensated
    part_pos_m: np.ndarray  # (3,) part origin (bottom centre), world
    part_quat: np.ndarray  # (4,)
    part_up: np.ndarray  # (3,) unit up axis of the part, world
    target_pos_m: np.ndarray  # (3,) target pose of the part origin
    target_quat: np.ndarray  # (4,)
    gripper_opening_m: float


@dataclass(frozen=True)
class Truth:
    """Privileged, noise-free state for the evaluator and the scripted expert."""

    part_pos_m: np.ndarray
    part_quat: np.ndarray
    part_up: np.ndarray
    target_pos_m: np.ndarray
    tcp_pos_m: np.ndarray
    tcp_rot: np.ndarray  # (3, 3)
    part_in_tcp_pos_m: np.ndarray  # part origin in the TCP frame
    part_in_tcp_rot: np.ndarray  # (3, 3) part frame in the TCP frame


def quat_tilt_rad(up: np.ndarray, reference: np.ndarray | None = None) -> float:
    """Angle [rad] between an up axis and ``reference`` (world z by default)."""
    ref = np.array([0.0, 0.0, 1.0]) if reference is None else reference
    c = float(np.dot(up, ref) / (np.linalg.norm(up) * np.linalg.norm(ref)))
    return float(np.arccos(np.clip(c, -1.0, 1.0)))



def compact_index(ids: np.ndarray) -> slice | np.ndarray:
    """``ids`` as a slice when they are contiguous (views instead of copies, and cheaper)."""
    ids = np.asarray(ids)
    if ids.size and bool(np.all(np.diff(ids) == 1)):
        return slice(int(ids[0]), int(ids[-1]) + 1)
    return ids

class World:
    """A MuJoCo world of one task x gripper x object class.

    ``model_xml`` replaces the generated scene (for custom scenes); its timestep must
    match ``config.physics_dt_s`` exactly, or a :class:`ConfigError` says so.
    """

    def __init__(self, config: WorldConfig, *, model_xml: str | None = None, physics: Physics | None = None) -> None:
        self.config = config
        # where the physics integrates: here, or a physics server the world mirrors
        self.physics: Physics = LocalPhysics() if physics is None else physics
        self.task = task_model(config)
        self.gripper = gripper_model(config.gripper)
        xml = world_xml(config) if model_xml is None else model_xml
        self.model = mujoco.MjModel.from_xml_string(xml)
        if abs(self.model.opt.timestep - config.physics_dt_s) > 1e-12:
            raise ConfigError(
                f"config physics_dt_s {config.physics_dt_s:.9g} s disagrees with the model timestep "
                f"{self.model.opt.timestep:.9g} s; set one to match the other"
            )
        self.data = mujoco.MjData(self.model)
        self.scratch = mujoco.MjData(self.model)  # for computations off the state (IK)
        self._resolve_ids()
        self.rng = np.random.default_rng(0)
        self._grip_ctrl = self.gripper.open_ctrl
        self._target_offset = np.zeros(3)
        self._contacts = ContactAccumulator(self.model, self._geom_cat, self.pad_geom_ids)
        self._ft = FtCompensator(self.model, self.ft_body_id, self.ft_site_id, self._ft_force_adr, self._ft_torque_adr)
        self.last_contact: ContactReport = self._contacts.report()
        # Called after every control tick (staging, skills and primitives alike), e.g. by
        # an episode runner that must see every tick's contact report.
        self.tick_observers: list[Callable[[World], None]] = []

    # ---- setup ---------------------------------------------------------------------
    def _resolve_ids(self) -> None:
        m = self.model
        obj = mujoco.mjtObj
        self.arm_joint_ids = np.array([mujoco.mj_name2id(m, obj.mjOBJ_JOINT, n) for n in JOINT_NAMES])
        self.arm_qpos_adr = m.jnt_qposadr[self.arm_joint_ids].copy()
        self.arm_dof_adr = m.jnt_dofadr[self.arm_joint_ids].copy()
        self.arm_act_ids = np.array([mujoco.mj_name2id(m, obj.mjOBJ_ACTUATOR, n) for n in JOINT_NAMES])
        self.grip_act_id = mujoco.mj_name2id(m, obj.mjOBJ_ACTUATOR, "grip")
        self.part_body_id = mujoco.mj_name2id(m, obj.mjOBJ_BODY, "part")
        part_joint = mujoco.mj_name2id(m, obj.mjOBJ_JOINT, "part_free")
        self.part_qpos_adr = int(m.jnt_qposadr[part_joint])
        self.part_dof_adr = int(m.jnt_dofadr[part_joint])
        self.tcp_site_id = mujoco.mj_name2id(m, obj.mjOBJ_SITE, self.gripper.tcp_site)
        self.target_site_id = mujoco.mj_name2id(m, obj.mjOBJ_SITE, "target")
        self.pad_site_ids = tuple(mujoco.mj_name2id(m, obj.mjOBJ_SITE, n) for n in self.gripper.pad_sites)
        self.pad_geom_ids = np.array([mujoco.mj_name2id(m, obj.mjOBJ_GEOM, n) for n in self.gripper.pad_geoms])
        self.ft_site_id = mujoco.mj_name2id(m, obj.mjOBJ_SITE, FT_SITE)
        self.ft_body_id = int(m.site_bodyid[self.ft_site_id])
        self._ft_force_adr = int(m.sensor_adr[mujoco.mj_name2id(m, obj.mjOBJ_SENSOR, "ft_force")])
        self._ft_torque_adr = int(m.sensor_adr[mujoco.mj_name2id(m, obj.mjOBJ_SENSOR, "ft_torque")])
        if min(self.arm_joint_ids) < 0 or -1 in (self.grip_act_id, self.part_body_id, self.tcp_site_id, self.target_site_id):
            raise ConfigError("the model lacks a required element (arm joints, grip actuator, part, tcp or target)")
        gripper_root = mujoco.mj_name2id(m, obj.mjOBJ_BODY, "gripper_base")
        arm_bodies = {mujoco.mj_name2id(m, obj.mjOBJ_BODY, f"link{i}") for i in range(8)}
        cat = np.full(m.ngeom, GEOM_OTHER, dtype=np.int64)
        for g in range(m.ngeom):
            b = int(m.geom_bodyid[g])
            if b == self.part_body_id:
                cat[g] = GEOM_PART
            elif self._is_descendant(b, gripper_root):
                cat[g] = GEOM_GRIPPER
            elif b in arm_bodies:
                cat[g] = GEOM_ARM
            elif int(m.body_weldid[b]) == 0 or int(m.body_mocapid[b]) >= 0:  # static, or placed (the burr)
                cat[g] = GEOM_ENV
        cat[self.pad_geom_ids] = GEOM_PAD
        self._geom_cat = cat
        self._torque_limits = np.array(TORQUE_LIMITS_NM)
        self._arm_ctrl = compact_index(self.arm_act_ids)
        self._open_qpos = [
            (int(m.jnt_qposadr[mujoco.mj_name2id(m, obj.mjOBJ_JOINT, j)]), v) for j, v in self.gripper.open_qpos
        ]

    def _is_descendant(self, body: int, root: int) -> bool:
        while body > 0:
            if body == root:
                return True
            body = int(self.model.body_parentid[body])
        return False

    # ---- state ---------------------------------------------------------------------
    def reset(self, seed: int, arm_qpos: np.ndarray | None = None) -> Observation:
        """Reset physics: arm at ``arm_qpos`` (home by default), gripper open, part on the table."""
        self.rng = np.random.default_rng(seed)
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.arm_qpos_adr] = HOME_QPOS if arm_qpos is None else arm_qpos
        for adr, value in self._open_qpos:
            self.data.qpos[adr] = value
        px, py = self.task.pick_xy_m
        self.set_part_pose(np.array([px, py, 0.0]), np.array([1.0, 0.0, 0.0, 0.0]))
        self._grip_ctrl = self.gripper.open_ctrl
        self._target_offset = np.zeros(3)
        self._ft.clear_tare()
        mujoco.mj_forward(self.model, self.data)
        self._contacts.reset()
        self.last_contact = self._contacts.report()
        return self.observe()

    def set_part_pose(self, pos_m: np.ndarray, quat: np.ndarray, *, keep_velocity: bool = False) -> None:
        """Place the part's free joint (at rest unless ``keep_velocity``).

        Staging uses it only in the pinned flow; the slip disturbance moves the part
        relative to the fingers and keeps its velocity (it moves with the grip).
        """
        a = self.part_qpos_adr
        self.data.qpos[a : a + 3] = pos_m
        self.data.qpos[a + 3 : a + 7] = quat / np.linalg.norm(quat)
        if not keep_velocity:
            self.data.qvel[self.part_dof_adr : self.part_dof_adr + 6] = 0.0

    def set_target_offset(self, offset_m: np.ndarray) -> None:
        """Offset the target the fast loop observes (a base-aim error); the truth is unchanged."""
        self._target_offset = np.asarray(offset_m, dtype=float).copy()

    @property
    def target_offset_m(self) -> np.ndarray:
        return self._target_offset.copy()

    @property
    def grip_closed(self) -> bool:
        return self._grip_ctrl != self.gripper.open_ctrl

    def set_grip(self, *, closed: bool, force_n: float | None = None) -> None:
        """Squeeze with ``force_n`` per pad (the config's grip force by default), or open."""
        if closed:
            self._grip_ctrl = self.gripper.grip_ctrl(self.config.grip_force_n if force_n is None else force_n)
        else:
            self._grip_ctrl = self.gripper.open_ctrl

    def tare_ft(self) -> None:
        """Zero the wrist F/T on the current payload (call in free space, at rest)."""
        self._ft.tare(self.data)

    def clear_tare_ft(self) -> None:
        """Forget the payload (after letting go of the part)."""
        self._ft.clear_tare()

    # ---- stepping ------------------------------------------------------------------
    def step(self, torque_law: ArmTorqueLaw, *, hold: bool = False) -> Observation:
        """Advance one control tick over the physics substeps.

        By default ``torque_law`` is evaluated at every substep (the joint drives of
        staging). With ``hold=True`` it is evaluated once, on the kinematics of the
        current state, and its torques are held over the tick (zero-order hold): a
        120 Hz torque controller, whose Python cost does not grow with the substeps.
        """
        self.data.ctrl[self.grip_act_id] = self._grip_ctrl
        self.last_contact = self.physics.tick(self, torque_law, hold)
        return self._ticked()

    def step_drive(self, q_ref: np.ndarray) -> Observation:
        """Advance one control tick on the joint drives pulling to ``q_ref`` [rad]
        (:func:`~forgeplus_sim.drive.joint_drive_torque` at every substep)."""
        self.data.ctrl[self.grip_act_id] = self._grip_ctrl
        self.last_contact = self.physics.drive_tick(self, np.asarray(q_ref, dtype=float))
        return self._ticked()

    def _ticked(self) -> Observation:
        for observer in self.tick_observers:
            observer(self)
        return self.observe()

    @property
    def contacts(self) -> ContactAccumulator:
        """The contact accumulator the physics feeds at every substep."""
        return self._contacts

    def apply_torque(self, torque_law: ArmTorqueLaw) -> None:
        """Evaluate ``torque_law`` now and write its torques, within the limits, to the arm."""
        tau = np.asarray(torque_law(self), dtype=float)
        if tau.shape != (7,) or not np.all(np.isfinite(tau)):
            raise ConfigError(f"arm torque law returned {tau!r}; expected 7 finite values [N m]")
        self.data.ctrl[self._arm_ctrl] = np.clip(tau, -self._torque_limits, self._torque_limits)

    # ---- sensing -------------------------------------------------------------------
    def arm_q(self) -> np.ndarray:
        q: np.ndarray = self.data.qpos[self.arm_qpos_adr].copy()
        return q

    def arm_qd(self) -> np.ndarray:
        qd: np.ndarray = self.data.qvel[self.arm_dof_adr].copy()
        return qd

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """TCP position [m] and rotation matrix (3, 3), world, noise-free."""
        d = self.data
        return d.site_xpos[self.tcp_site_id].copy(), d.site_xmat[self.tcp_site_id].reshape(3, 3).copy()

    def gripper_opening_m(self) -> float:
        a, b = self.pad_site_ids
        return math.dist(self.data.site_xpos[a].tolist(), self.data.site_xpos[b].tolist())

    def ft_external(self) -> tuple[np.ndarray, np.ndarray]:
        """Compensated external wrench on the tool (noise-free), world frame."""
        return self._ft.external(self.data)

    def payload_wrench(self) -> tuple[np.ndarray, np.ndarray]:
        """The tared payload's gravity wrench on the tool (world frame, about the F/T site)."""
        return self._ft.payload(self.data)

    def truth(self) -> Truth:
        d = self.data
        part_pos = d.xpos[self.part_body_id].copy()
        part_rot = d.xmat[self.part_body_id].reshape(3, 3).copy()
        tcp_pos, tcp_rot = self.tcp_pose()
        return Truth(
            part_pos_m=part_pos,
            part_quat=d.xquat[self.part_body_id].copy(),
            part_up=part_rot[:, 2].copy(),
            target_pos_m=d.site_xpos[self.target_site_id].copy(),
            tcp_pos_m=tcp_pos,
            tcp_rot=tcp_rot,
            part_in_tcp_pos_m=tcp_rot.T @ (part_pos - tcp_pos),
            part_in_tcp_rot=tcp_rot.T @ part_rot,
        )

    def part_held(self) -> bool:
        """Both pads touch the part and nothing but the gripper carries it."""
        c = self.last_contact
        return c.pads_touching >= 2 and c.final_env_normal_n < 1e-6

    def observe(self) -> Observation:
        """The noisy observation of the fast loop at the current state."""
        cfg, d, rng = self.config, self.data, self.rng
        f, t = self._ft.external(d)
        # noise in a fixed order (F/T, part position, part rotation, target): reproducible
        f = f + rng.normal(0.0, cfg.ft_force_noise_n, 3) if cfg.ft_force_noise_n > 0 else f
        t = t + rng.normal(0.0, cfg.ft_torque_noise_nm, 3) if cfg.ft_torque_noise_nm > 0 else t
        part_pos = d.xpos[self.part_body_id] + rng.normal(0.0, cfg.part_pos_noise_m, 3)
        part_quat = _perturb_quat(d.xquat[self.part_body_id], rng.normal(0.0, cfg.part_rot_noise_rad, 3))
        part_up = np.empty(3)
        mujoco.mju_rotVecQuat(part_up, _Z_AXIS, part_quat)
        target = d.site_xpos[self.target_site_id] + self._target_offset + rng.normal(0.0, cfg.target_pos_noise_m, 3)
        tcp_quat = np.empty(4)
        mujoco.mju_mat2Quat(tcp_quat, d.site_xmat[self.tcp_site_id])
        return Observation(
            time_s=float(d.time),
            q_rad=d.qpos[self.arm_qpos_adr],  # fancy indexing: copies
            qd_rad_s=d.qvel[self.arm_dof_adr],
            ee_pos_m=d.site_xpos[self.tcp_site_id].copy(),
            ee_quat=tcp_quat,
            ft_force_n=f,
            ft_torque_nm=t,
            part_pos_m=part_pos,
            part_quat=part_quat,
            part_up=part_up,
            target_pos_m=target,
            target_quat=np.array([1.0, 0.0, 0.0, 0.0]),
            gripper_opening_m=self.gripper_opening_m(),
        )


_Z_AXIS = np.array([0.0, 0.0, 1.0])


def _perturb_quat(quat: np.ndarray, rotvec: np.ndarray) -> np.ndarray:
    dq = np.empty(4)
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-12:
        return quat.copy()
    mujoco.mju_axisAngle2Quat(dq, rotvec / angle, angle)
    out = np.empty(4)
    mujoco.mju_mulQuat(out, dq, quat)
    return out
