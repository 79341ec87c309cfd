"""Scripted staging on stiff joint drives: the pinned-grip flow and the physical table pick.

Transport between known poses runs on joint drives, not on a task-space law (the
paper's finding: an operational-space law walks the wrist sideways during settles and
traverses). The paper's safety rules are kept: drives engage only in confirmed free
space (< 0.5 N contact on the tool), every engage compensates droop (the reference is
corrected by the residual joint error until the pose holds), and a place descent gates
on the realised part height, not on the arm pose.

Its length (about 470 lines) is the two flows with the moves they share and the points
where the faults strike: splitting the flows apart would leave their shared moves
(engage, carry, place) in a third module that only they read.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import mujoco
import numpy as np

from .disturbances import ArmedSlip, SlipEvent, apply_grip_tilt, apply_slip, draw_aim_error, grip_tilt_rad
from .drive import DRIVE_KD, DRIVE_KP, joint_drive_torque
from .errors import StagingError
from .faults import FaultDraw, draw_fault, fault_record, place_burr
from .kinematics import levelling_rotvec, rotation_error, solve_tcp_ik, tcp_down_rot
from .models.panda import HOME_QPOS
from .world import Observation, World

__all__ = [
    "DRIVE_KP",
    "DRIVE_KD",
    "FREE_SPACE_N",
    "JointDrive",
    "PANDA_JOINT_SPEED_LIMIT_RAD_S",
    "Pace",
    "StagingResult",
    "nominal_grip",
    "handoff_tcp_pose",
    "carry_to_handoff",
    "descend",
    "pick_from_table",
    "place_on_table",
    "stage",
]

FREE_SPACE_N = 0.5  # drives engage only below this contact force on the tool [N]
PREWINDOW_M = 0.03  # the pinned flow's carry starts this far above the hand-off pose
CARRY_SPEED_M_S = 0.15  # mean TCP speed of the table-pick carry (a gentle swing of the part)
LIFT_M = 0.12  # lift height of a pick above the grasp pose
PLACE_DROP_M = 0.0008  # a placed part is let go this far above the table
TOUCH_GRIP_N = 4.0  # the grip closes with this force until both pads touch the part
TOUCH_ZONE_M = 0.006  # ...from this far outside the part's width on
GRIP_RAMP_S = 0.15  # then ramps to the configured grip force over this time
OPENING_STILL_M = 2e-5  # the gripper opening moved less than this in a tick: still (closing or opening)
# The Panda's published joint speed limits [rad/s] (Franka Emika, "Robot and interface
# specifications": 2.175 for joints 1-4, 2.61 for joints 5-7). The sim enforces torque
# limits only, so a paced move keeps its own peak under a share of these.
PANDA_JOINT_SPEED_LIMIT_RAD_S = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
MIN_JERK_PEAK = 1.875  # a minimum-jerk move's peak speed over its mean speed


@dataclass(frozen=True)
class Pace:
    """Moves timed by how far they go instead of by fixed durations, and holds that end
    on convergence (a drive's option; the recovery primitives' regrasp uses it, staging
    does not).

    A paced move never outruns ``joint_speed_share`` of the Panda's joint speed limits
    (which may lengthen it); otherwise it lasts what its TCP distance needs at
    ``tcp_speed_m_s`` peak, but no less than ``min_move_s`` and no more than its fixed
    duration. The floor is the joint drive's tracking: a 30 mm move in 0.4 s ends 4 mrad
    behind its goal and the droop-compensating hold then rings for 44 ticks, in 0.6 s it
    ends 1.6 mrad behind and converges in 11 (at 0.8 s: 0.8 mrad, 3 ticks). A hold ends
    once every joint is within ``settle_tol_rad`` of its goal and slower than
    ``still_rad_s`` for ``still_ticks`` ticks (at most its fixed length); the wait after
    opening ends once no pad touches the part and the opening is still for ``still_ticks``
    ticks (at most its fixed length).
    """

    joint_speed_share: float = 0.7
    tcp_speed_m_s: float = 0.3  # the fixed-duration carry's own peak (0.15 m/s mean)
    min_move_s: float = 0.6
    settle_tol_rad: float = 1e-3
    still_rad_s: float = 0.02
    still_ticks: int = 3

    def move_s(self, dq_rad: np.ndarray, tcp_distance_m: float, fixed_s: float) -> float:
        """The paced duration of a move of ``dq_rad`` (reference) and ``tcp_distance_m``
        whose fixed duration is ``fixed_s``."""
        joints = MIN_JERK_PEAK * float(np.max(np.abs(dq_rad) / (self.joint_speed_share * PANDA_JOINT_SPEED_LIMIT_RAD_S)))
        by_distance = max(self.min_move_s, MIN_JERK_PEAK * tcp_distance_m / self.tcp_speed_m_s)
        return max(joints, min(fixed_s, by_distance))

    def converged(self, error_rad: np.ndarray, speed_rad_s: np.ndarray) -> bool:
        return float(np.max(np.abs(error_rad))) < self.settle_tol_rad and float(np.max(np.abs(speed_rad_s))) < self.still_rad_s


@dataclass
class JointDrive:
    """A stiff joint PD drive with model gravity/Coriolis compensation around ``q_ref``."""

    world: World
    q_ref: np.ndarray = field(default_factory=lambda: np.zeros(7))
    pace: Pace | None = None  # None: the fixed durations and holds staging has always used

    def law(self, world: World) -> np.ndarray:
        return joint_drive_torque(world, self.q_ref)

    def engage(self) -> None:
        """Take over at the current joint angles; refuses while the tool is in contact."""
        c = self.world.last_contact.tool_env_normal_n
        if c >= FREE_SPACE_N:
            raise StagingError(f"joint drives refuse to engage in contact ({c:.2f} N >= {FREE_SPACE_N} N)")
        self.q_ref = self.world.arm_q()

    def tick(self) -> Observation:
        return self.world.step_drive(self.q_ref)


@dataclass(frozen=True)
class StagingResult:
    """Where staging left the part: the hand-off pose and how the part sits in the grip."""

    flow: str
    handoff_tcp_pos_m: np.ndarray
    grip_pos_error_m: float  # part origin vs the nominal grip, in the TCP frame
    grip_angle_error_rad: float  # part orientation vs the nominal grip
    aim_error_m: np.ndarray  # the observed-target offset (zero unless aim_error)
    slip: SlipEvent | None  # the slip of the carry (slip_during "carry")
    ticks: int
    observation: Observation
    drive_q_ref: np.ndarray  # the joint drive's reference at hand-off (to keep holding)
    # slip_during "skill": the slip the world will apply itself during the skill (its
    # ``event`` is set when it has struck); it is one of ``world.tick_observers``
    armed_slip: ArmedSlip | None = None
    # the fault of the episode: {"family": the disturbance, its drawn magnitudes and what
    # staging measured of it} (forgeplus_sim.faults.fault_record), plain JSON-able values
    fault: dict[str, object] = field(default_factory=dict)


def nominal_grip(world: World) -> tuple[np.ndarray, np.ndarray]:
    """The part origin (3,) and frame (3, 3) in the TCP frame for a canonical grip."""
    pos = np.array([0.0, 0.0, world.task.grip_height_m])
    rot = np.diag([-1.0, 1.0, -1.0])  # part up = -TCP z; TCP points down onto the part
    return pos, rot


def handoff_tcp_pose(world: World, xy_offset_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """TCP pose holding the part with its bottom ``handoff_clearance_m`` above the entrance."""
    t = world.truth().target_pos_m
    z_part = t[2] + world.task.entrance_height_m + world.task.handoff_clearance_m
    pos = np.array([t[0] + xy_offset_m[0], t[1] + xy_offset_m[1], z_part + world.task.grip_height_m])
    return pos, tcp_down_rot()


def _ik(world: World, pos: np.ndarray, rot: np.ndarray, q_init: np.ndarray) -> np.ndarray:
    """IK from ``q_init``; on failure (a joint stuck at its limit) once more from home."""
    args = (world.model, world.data.qpos, world.arm_qpos_adr, world.arm_dof_adr, world.tcp_site_id, pos, rot)
    try:
        return solve_tcp_ik(*args, q_init, scratch=world.scratch)
    except StagingError:
        return solve_tcp_ik(*args, np.array(HOME_QPOS), max_iters=400, scratch=world.scratch)


def _min_jerk(s: float) -> float:
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


def _move(
    drive: JointDrive,
    pos: np.ndarray,
    rot: np.ndarray,
    duration_s: float,
    *,
    settle_s: float = 0.15,
    on_tick: Callable[[int, int], None] | None = None,
    stop_if: Callable[[World], bool] | None = None,
) -> int:
    """Joint-interpolated move of the TCP to (pos, rot), then a droop-compensating settle.

    Returns the number of control ticks used. ``stop_if`` ends the move early (a gate).
    """
    world = drive.world
    q0 = drive.q_ref.copy()
    q_goal = _ik(world, pos, rot, world.arm_q())
    if drive.pace is not None:
        duration_s = drive.pace.move_s(q_goal - q0, float(np.linalg.norm(pos - world.truth().tcp_pos_m)), duration_s)
    n = max(1, round(duration_s / world.config.ctrl_dt_s))
    ticks = 0
    for k in range(1, n + 1):
        drive.q_ref = q0 + (q_goal - q0) * _min_jerk(k / n)
        drive.tick()
        ticks += 1
        if on_tick is not None:
            on_tick(k, n)
        if stop_if is not None and stop_if(world):
            return ticks
    ticks += _settle(drive, q_goal, settle_s)
    return ticks


def _settle(drive: JointDrive, q_goal: np.ndarray, settle_s: float) -> int:
    """Hold ``q_goal``, shifting the reference by the residual error (droop compensation);
    a paced drive stops holding once the joints have converged."""
    world = drive.world
    n = max(1, round(settle_s / world.config.ctrl_dt_s))
    bias = drive.q_ref - q_goal
    still = 0
    for k in range(1, n + 1):
        bias += 0.3 * (q_goal - world.arm_q())
        drive.q_ref = q_goal + bias
        drive.tick()
        if drive.pace is not None:
            still = still + 1 if drive.pace.converged(q_goal - world.arm_q(), world.arm_qd()) else 0
            if still >= drive.pace.still_ticks:
                return k
    return n


def _grip_until_closed(
    world: World, drive: JointDrive, max_s: float = 1.5, pin: Callable[[], None] | None = None
) -> int:
    """Close the grip and wait until both pads touch and the opening is still.

    ``pin`` (pinned flow only) restores the part's pose before every tick until both
    pads touch it; from then on friction alone holds it. The table flow passes none.
    """
    # Close softly until both pads touch (a light first touch does not shove or drag
    # the part), then ramp the squeeze up to the configured grip force.
    full = world.config.grip_force_n
    approach_until = world.task.grip_width_m + TOUCH_ZONE_M  # close briskly down to here
    n_max = round(max_s / world.config.ctrl_dt_s)
    ramp = max(1, round(GRIP_RAMP_S / world.config.ctrl_dt_s))
    last = world.gripper_opening_m()
    stable = touched = 0
    for k in range(1, n_max + 1):
        if pin is not None and world.last_contact.pads_touching < 2:
            pin()
        if touched:
            world.set_grip(closed=True, force_n=min(full, TOUCH_GRIP_N + (full - TOUCH_GRIP_N) * touched / ramp))
        elif world.gripper_opening_m() > approach_until:
            world.set_grip(closed=True, force_n=full)
        else:
            world.set_grip(closed=True, force_n=min(TOUCH_GRIP_N, full))
        drive.tick()
        both = world.last_contact.pads_touching >= 2
        touched = touched + 1 if (both or touched) else 0
        now = world.gripper_opening_m()
        stable = stable + 1 if abs(now - last) < OPENING_STILL_M and both and touched >= ramp else 0
        last = now
        if stable >= 6:
            return k
    raise StagingError(f"the grip did not close on the part within {max_s} s (opening {last * 1000:.1f} mm)")


def _grip_errors(world: World) -> tuple[float, float]:
    truth = world.truth()
    pos, rot = nominal_grip(world)
    dp = float(np.linalg.norm(truth.part_in_tcp_pos_m - pos))
    da = float(np.linalg.norm(rotation_error(rot, truth.part_in_tcp_rot)))
    return dp, da


def _handoff_offsets(world: World, rng: np.random.Generator, fault: FaultDraw) -> tuple[np.ndarray, np.ndarray]:
    cfg = world.config
    r = cfg.handoff_xy_noise_m * np.sqrt(rng.random())
    a = rng.uniform(0.0, 2 * np.pi)
    xy = np.array([r * np.cos(a), r * np.sin(a), 0.0])
    # the bottle's aim_error draws on the staging stream (as it always has); the other aim
    # faults (gear aim_error, rim_wedge) were drawn on the fault stream
    aim = draw_aim_error(world, rng) if cfg.task == "bottle" and cfg.disturbance == "aim_error" else fault.aim_m.copy()
    world.set_target_offset(aim)
    return xy + aim, aim


def _carry_with_slip(
    world: World, drive: JointDrive, rng: np.random.Generator, pos: np.ndarray, rot: np.ndarray, duration_s: float,
    tilt_rad: float | None = None,
) -> tuple[int, SlipEvent | None]:
    """A carry in which the slip, or the hand-set grip tilt ``tilt_rad`` (the gear's tilt
    fault), strikes half way."""
    slip: list[SlipEvent] = []
    tilted: list[bool] = []

    def on_tick(k: int, n: int) -> None:
        cfg = world.config
        if cfg.has_slip and cfg.slip_during == "carry" and not slip and k >= n // 2:
            slip.append(apply_slip(world, rng))
        if tilt_rad is not None and not tilted and k >= n // 2:
            apply_grip_tilt(world, tilt_rad)
            tilted.append(True)

    ticks = _move(drive, pos, rot, duration_s, on_tick=on_tick)
    return ticks, (slip[0] if slip else None)


HANDOFF_TILT_SETTLE_S = 0.15  # the drives hold the hand-off this long after the bottle's hand-set tilt


def _carry_tilt(fault: FaultDraw) -> float | None:
    """The hand-set grip tilt that strikes mid-carry (the gear's tilt fault), if any."""
    return fault.tilt_rad if fault.family == "tilt" else None


def _at_handoff(world: World, drive: JointDrive, fault: FaultDraw) -> int:
    """The bottle's hand-set tilt strikes at the hand-off; the drives then hold a moment."""
    if fault.family != "bottle_tilt":
        return 0
    apply_grip_tilt(world, fault.tilt_rad)
    n = round(HANDOFF_TILT_SETTLE_S / world.config.ctrl_dt_s)
    for _ in range(n):
        drive.tick()
    return n


def _stage_pinned(world: World, seed: int, fault: FaultDraw) -> StagingResult:
    """The part starts in the closed grip just above the seat window and is carried in."""
    rng = np.random.default_rng([seed, 1])
    world.reset(seed)
    offset, aim = _handoff_offsets(world, rng, fault)
    handoff_pos, rot = handoff_tcp_pose(world, offset)
    if fault.grasp_offset_m:  # the TCP rides that much higher on the part: the part's bottom at the usual clearance
        handoff_pos = handoff_pos + np.array([0.0, 0.0, fault.grasp_offset_m])
    pre_pos = handoff_pos + np.array([0.0, 0.0, PREWINDOW_M])
    q_pre = _ik(world, pre_pos, rot, np.array(HOME_QPOS))
    world.reset(seed, arm_qpos=q_pre)
    world.set_target_offset(aim)
    place_burr(world, fault)
    # The part is pinned in the grip window: held at the nominal grip (its pose restored
    # every tick) only while the fingers close on it; then physics alone holds it. The
    # grasp_offset fault pins it with the pads that far up (+) or down (-) the part.
    gpos, grot = nominal_grip(world)
    if fault.grasp_offset_m:
        gpos = gpos + np.array([0.0, 0.0, fault.grasp_offset_m])
    truth = world.truth()
    part_pos = truth.tcp_pos_m + truth.tcp_rot @ gpos
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, (truth.tcp_rot @ grot).reshape(-1))

    def pin() -> None:
        world.set_part_pose(part_pos, quat)

    pin()
    mujoco.mj_forward(world.model, world.data)
    drive = JointDrive(world, q_ref=q_pre.copy())
    ticks = _grip_until_closed(world, drive, pin=pin)
    ticks += _settle(drive, q_pre, 0.15)
    world.tare_ft()
    moved, slip = _carry_with_slip(world, drive, rng, handoff_pos, rot, 0.4, _carry_tilt(fault))
    ticks += moved
    ticks += _at_handoff(world, drive, fault)
    dp, da = _grip_errors(world)
    return StagingResult("pinned", handoff_pos, dp, da, aim, slip, ticks, world.observe(), drive.q_ref.copy())


def pick_from_table(drive: JointDrive) -> int:
    """Descend open onto the resting part, close a friction grip, lift it and tare the F/T.

    Starts from any free-space pose above the part; returns the ticks used.
    """
    world = drive.world
    task = world.task
    part0 = world.truth().part_pos_m
    rot = tcp_down_rot()
    grasp_pos = part0 + np.array([0.0, 0.0, task.grip_height_m])
    world.set_grip(closed=False)
    drive.engage()
    ticks = _move(drive, grasp_pos + np.array([0.0, 0.0, 0.10]), rot, 0.8, settle_s=0.2)
    ticks += _move(drive, grasp_pos, rot, 0.8, settle_s=0.2)
    if world.last_contact.tool_env_normal_n > 5.0:
        raise StagingError(f"the open gripper hit something on the way down ({world.last_contact.tool_env_normal_n:.1f} N)")
    ticks += _grip_until_closed(world, drive)
    ticks += _move(drive, grasp_pos + np.array([0.0, 0.0, LIFT_M]), rot, 0.8, settle_s=0.2)
    if world.truth().part_pos_m[2] < part0[2] + 0.08 or not world.part_held():
        raise StagingError("the part did not come up with the grip")
    world.tare_ft()
    return ticks


def carry_to_handoff(
    drive: JointDrive, xy_offset_m: np.ndarray, rng: np.random.Generator | None = None,
    tilt_rad: float | None = None,
) -> tuple[int, SlipEvent | None]:
    """Carry the held part high over to the hand-off pose and lower it there.

    The slip disturbance (if configured and ``rng`` is given) strikes mid-carry, and so
    does a hand-set grip tilt ``tilt_rad`` (the gear's tilt fault; with ``rng`` too). The
    final descent is gated on the realised part height, not on the arm pose.
    """
    world = drive.world
    task = world.task
    rot = tcp_down_rot()
    handoff_pos, _ = handoff_tcp_pose(world, xy_offset_m)
    high_pos = handoff_pos.copy()
    start = world.truth().tcp_pos_m
    high_pos[2] = max(start[2], handoff_pos[2] + PREWINDOW_M)
    carry_s = max(1.0, float(np.linalg.norm(high_pos - start)) / CARRY_SPEED_M_S)
    if rng is not None:
        ticks, slip = _carry_with_slip(world, drive, rng, high_pos, rot, carry_s, tilt_rad)
    else:
        ticks, slip = _move(drive, high_pos, rot, carry_s), None
    truth = world.truth()
    goal = handoff_pos.copy()
    goal[2] = handoff_pos[2] - task.grip_height_m - (truth.part_pos_m[2] - truth.tcp_pos_m[2])
    ticks += _move(drive, goal, rot, 0.5, settle_s=0.25)
    return ticks, slip


def place_on_table(drive: JointDrive, xy_m: tuple[float, float]) -> int:
    """Carry the held part to ``xy_m``, set it down upright on the table, open, back off.

    The place descent gates on the realised part height (the part's bottom above the
    table) and stops at first contact, so the drives never press the part down.
    """
    world = drive.world
    truth = world.truth()
    rot = _levelling_rotation(truth.part_up) @ truth.tcp_rot  # set the part down flat
    ride = truth.tcp_pos_m[2] - truth.part_pos_m[2]  # where the part really hangs in the grip
    high = np.array([xy_m[0], xy_m[1], max(truth.tcp_pos_m[2], ride + LIFT_M)])
    carry_s = max(1.0, float(np.linalg.norm(high - truth.tcp_pos_m)) / CARRY_SPEED_M_S)
    ticks = _move(drive, high, rot, carry_s)
    # Gate on the realised part height: lower until the part's bottom is just above the
    # table, then let go; the drives never press the part onto the table.
    part_z = world.truth().part_pos_m[2]
    ticks += _move(drive, high - np.array([0.0, 0.0, part_z - PLACE_DROP_M]), rot, 1.0, settle_s=0.1)
    part_z = world.truth().part_pos_m[2]
    pos, _ = world.tcp_pose()
    ticks += _move(drive, pos - np.array([0.0, 0.0, part_z - PLACE_DROP_M]), rot, 0.4, settle_s=0.1)
    world.set_grip(closed=False)
    ticks += _open_wait(drive, 0.4)
    world.clear_tare_ft()
    pos, _ = world.tcp_pose()
    ticks += _move(drive, pos + np.array([0.0, 0.0, 0.06]), rot, 0.6, settle_s=0.1)
    return ticks


def _open_wait(drive: JointDrive, wait_s: float) -> int:
    """Hold while the grip opens: ``wait_s``, or for a paced drive until no pad touches the
    part and the opening is still."""
    world = drive.world
    still, last = 0, world.gripper_opening_m()
    for k in range(1, round(wait_s / world.config.ctrl_dt_s) + 1):
        drive.tick()
        if drive.pace is not None:
            now = world.gripper_opening_m()
            moving = abs(now - last) >= OPENING_STILL_M or world.last_contact.pads_touching > 0
            still, last = (0 if moving else still + 1), now
            if still >= drive.pace.still_ticks:
                return k
    return round(wait_s / world.config.ctrl_dt_s)


def _levelling_rotation(up: np.ndarray, max_rad: float = np.radians(20.0)) -> np.ndarray:
    """The rotation (3, 3) that turns the part's ``up`` axis to world z (bounded)."""
    rotvec = levelling_rotvec(up, max_rad)
    angle = float(np.linalg.norm(rotvec))
    if angle == 0.0:
        return np.eye(3)
    q = np.empty(4)
    mujoco.mju_axisAngle2Quat(q, rotvec / angle, angle)
    r = np.empty(9)
    mujoco.mju_quat2Mat(r, q)
    return r.reshape(3, 3)


def _stage_table_pick(world: World, seed: int, fault: FaultDraw) -> StagingResult:
    """Fully physical: descend open, close a friction grip, lift, carry, hand off."""
    rng = np.random.default_rng([seed, 2])
    world.reset(seed)
    part0 = world.truth().part_pos_m
    above_pos = part0 + np.array([0.0, 0.0, world.task.grip_height_m + 0.10])
    q_above = _ik(world, above_pos, tcp_down_rot(), np.array(HOME_QPOS))
    world.reset(seed, arm_qpos=q_above)
    place_burr(world, fault)
    offset, aim = _handoff_offsets(world, rng, fault)
    drive = JointDrive(world, q_ref=q_above.copy())
    ticks = _settle(drive, q_above, 0.3)  # part settles on the table, arm holds open
    ticks += pick_from_table(drive)
    moved, slip = carry_to_handoff(drive, offset, rng, _carry_tilt(fault))
    ticks += moved
    ticks += _at_handoff(world, drive, fault)
    dp, da = _grip_errors(world)
    handoff_pos, _ = handoff_tcp_pose(world, offset)
    return StagingResult("table_pick", handoff_pos, dp, da, aim, slip, ticks, world.observe(), drive.q_ref.copy())


def descend(drive: JointDrive, depth_m: float, duration_s: float, stop_contact_n: float) -> int:
    """Lower the TCP straight down by ``depth_m`` on the drives, stopping at first contact.

    The stop is a gate on the part's contact force (``stop_contact_n``) so that a
    scripted descent never presses on a fixture. Returns the ticks used.
    """
    world = drive.world
    pos, rot = world.tcp_pose()
    goal = pos - np.array([0.0, 0.0, depth_m])
    stopped = []

    def gate(w: World) -> bool:
        if w.last_contact.peak_env_normal_n > stop_contact_n:
            stopped.append(True)
            return True
        return False

    ticks = _move(drive, goal, rot, duration_s, settle_s=0.05, stop_if=gate)
    if stopped:
        drive.q_ref = world.arm_q()  # stop pushing: hold where the contact was met
    return ticks


def stage(world: World, seed: int) -> StagingResult:
    """Reset ``world`` with ``seed`` and run its configured staging flow to the hand-off.

    With the slip disturbance and ``slip_during="skill"``, the carry has no slip; the
    result's ``armed_slip`` (added to ``world.tick_observers``) strikes at a seeded tick
    within ``slip_skill_window_s`` after the hand-off, whatever then ticks the world.
    The other fault families are drawn first (:func:`~forgeplus_sim.faults.draw_fault`, a
    stream of their own) and strike where they belong; ``fault`` names the disturbance,
    what was drawn and what staging measured.
    """
    world.tick_observers[:] = [o for o in world.tick_observers if not isinstance(o, ArmedSlip)]
    cfg = world.config
    fault = draw_fault(world, seed)
    flow = _stage_pinned if cfg.flow == "pinned" else _stage_table_pick
    result = flow(world, seed, fault)
    armed: ArmedSlip | None = None
    if cfg.has_slip and cfg.slip_during == "skill":
        rng = np.random.default_rng([seed, 3])
        at_tick = int(rng.integers(1, max(1, round(cfg.slip_skill_window_s / cfg.ctrl_dt_s)) + 1))
        armed = ArmedSlip(world, at_tick, rng)
        world.tick_observers.append(armed)
    record = fault_record(cfg, fault, aim_m=result.aim_error_m, slip=result.slip,
                          slip_at_tick=None if armed is None else armed.at_tick, grip_tilt_end_rad=grip_tilt_rad(world))
    return replace(result, armed_slip=armed, fault=record)
