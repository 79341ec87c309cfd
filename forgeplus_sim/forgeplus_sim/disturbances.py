"""Seeded disturbances: the gear's in-grip slip, a hand-set grip tilt and the bottle's base-aim error."""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from .sensing import GEOM_GRIPPER, GEOM_PAD, GEOM_PART
from .world import World, quat_tilt_rad

__all__ = ["ArmedSlip", "SlipEvent", "apply_grip_tilt", "apply_slip", "draw_aim_error", "grip_tilt_rad"]


def grip_tilt_rad(world: World) -> float:
    """The part's tilt in the grip [rad]: its up axis against the tool axis (truth)."""
    truth = world.truth()
    return quat_tilt_rad(truth.part_up, -truth.tcp_rot[:, 2])


@dataclass(frozen=True)
class SlipEvent:
    """What an injected slip did, and the tilt in the grip measured around it (truth).

    ``tilt_before_rad`` and ``tilt_rad`` are measured, not drawn: the grip tilt just
    before the slip and right after it (before the next physics substep). Only the
    ``hand_set_tilt`` mode rotates the part itself, by ``hand_set_tilt_rad``.
    """

    time_s: float
    mode: str  # WorldConfig.slip_mode that ran
    during: str  # WorldConfig.slip_during: "carry" (staging) or "skill"
    slide_m: float  # along the approach axis (TCP z), out of the palm
    tilt_before_rad: float
    tilt_rad: float
    hand_set_tilt_rad: float | None = None  # signed, about the TCP y (pinch) axis; hand_set_tilt only


def apply_slip(world: World, rng: np.random.Generator) -> SlipEvent:
    """Displace the held part in the pinch by ``slip_m`` along the approach axis.

    The part's free joint is moved relative to the fingers, out of the palm, keeping
    its velocity (it moves on with the grip): no rotation is set. Whatever the pads do
    with it then is physics (measured by benchmarks/probes/probe_slip.py: with these pads and
    noslip the displacement stays and the part does not tilt, under 0.25 deg).

    ``slip_mode="hand_set_tilt"`` (a labelled, non-physical option) also rotates the
    part about the pinch axis through the grip point by a tilt drawn from
    ``slip_tilt_range_rad`` (random sign), which the pad friction then holds.
    """
    cfg = world.config
    # the kinematics of the current state (after mj_step they lag it by one substep)
    mujoco.mj_forward(world.model, world.data)
    truth = world.truth()
    before = grip_tilt_rad(world)
    tcp_pos, tcp_rot = truth.tcp_pos_m, truth.tcp_rot
    slide = cfg.slip_m * tcp_rot[:, 2]
    hand_set: float | None = None
    if cfg.slip_mode == "hand_set_tilt":
        lo, hi = cfg.slip_tilt_range_rad
        hand_set = float(rng.uniform(lo, hi)) * (1.0 if rng.random() < 0.5 else -1.0)
        # rotate about the grip point (the TCP), then slide along the approach axis
        new_pos, new_quat = _tilted_about_grip(truth.part_pos_m, truth.part_quat, tcp_pos, tcp_rot, hand_set)
        new_pos = new_pos + slide
    else:
        new_pos, new_quat = truth.part_pos_m + slide, truth.part_quat
    world.set_part_pose(new_pos, new_quat, keep_velocity=True)
    mujoco.mj_forward(world.model, world.data)
    return SlipEvent(time_s=float(world.data.time), mode=cfg.slip_mode, during=cfg.slip_during,
                     slide_m=cfg.slip_m, tilt_before_rad=before, tilt_rad=grip_tilt_rad(world),
                     hand_set_tilt_rad=hand_set)


def _tilted_about_grip(part_pos: np.ndarray, part_quat: np.ndarray, tcp_pos: np.ndarray, tcp_rot: np.ndarray,
                       tilt_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """The part pose rotated by ``tilt_rad`` about the TCP y (pinch) axis through the TCP."""
    rot = np.empty(9)
    q_tilt = np.empty(4)
    mujoco.mju_axisAngle2Quat(q_tilt, tcp_rot[:, 1], tilt_rad)
    mujoco.mju_quat2Mat(rot, q_tilt)
    new_pos = tcp_pos + rot.reshape(3, 3) @ (part_pos - tcp_pos)
    new_quat = np.empty(4)
    mujoco.mju_mulQuat(new_quat, q_tilt, part_quat)
    return new_pos, new_quat


def apply_grip_tilt(world: World, tilt_rad: float) -> tuple[float, float]:
    """Rotate the held part by ``tilt_rad`` (signed) about the pinch axis through the grip
    point, keeping its velocity: the hand-set tilt of :func:`apply_slip` without the slide
    (a labelled, non-physical fault: this world's pads do not make the tilt). Returns the
    grip tilt [rad] measured just before and right after (truth)."""
    mujoco.mj_forward(world.model, world.data)
    truth = world.truth()
    before = grip_tilt_rad(world)
    pos, quat = _tilted_about_grip(truth.part_pos_m, truth.part_quat, truth.tcp_pos_m, truth.tcp_rot, tilt_rad)
    world.set_part_pose(pos, quat, keep_velocity=True)
    mujoco.mj_forward(world.model, world.data)
    return before, grip_tilt_rad(world)


PENETRATION_LIMIT_M = 0.0002  # a skill slip may not push the part deeper than this into the fixture


def part_fixture_penetration_m(world: World) -> float:
    """The deepest penetration [m] of the part into anything but the gripper (0 if none)."""
    d = world.data
    cat = world._geom_cat  # noqa: SLF001 (the world's geom categories, same package)
    deepest = 0.0
    for c in d.contact[: d.ncon]:
        a, b = int(c.geom1), int(c.geom2)
        if (cat[a] == GEOM_PART) == (cat[b] == GEOM_PART):
            continue
        other = b if cat[a] == GEOM_PART else a
        if cat[other] in (GEOM_PAD, GEOM_GRIPPER):
            continue
        deepest = max(deepest, -float(c.dist))
    return deepest


class ArmedSlip:
    """A slip the world applies itself at a given tick after arming (``slip_during="skill"``).

    Staging arms it at the hand-off by appending it to ``world.tick_observers``: it
    counts the world's ticks from then on and, at the end of tick ``at_tick``, applies
    :func:`apply_slip` (the observation of that tick and all later ones see it), without
    the control code's help. A slip that would push the part into the fixture (deeper
    than ``PENETRATION_LIMIT_M``: a teleport, not a slip, with kilonewton contact
    forces) is undone and tried again at the next tick; ``struck_tick`` says when it
    struck. It fires once; a world reset (time going back) disarms it.
    """

    def __init__(self, world: World, at_tick: int, rng: np.random.Generator) -> None:
        self.at_tick = at_tick
        self.ticks = 0
        self.event: SlipEvent | None = None
        self.struck_tick: int | None = None
        self.blocked_ticks = 0  # ticks at which the slip would have pushed into the fixture
        self.disarmed = False
        self._rng = rng
        self._armed_time_s = float(world.data.time)

    @property
    def done(self) -> bool:
        return self.event is not None or self.disarmed

    def __call__(self, world: World) -> None:
        if self.done:
            return
        if float(world.data.time) < self._armed_time_s:
            self.disarmed = True  # the world was reset: this slip belonged to another episode
            return
        self.ticks += 1
        if self.ticks < self.at_tick:
            return
        m, d = world.model, world.data
        qpos, qvel = d.qpos.copy(), d.qvel.copy()
        before = part_fixture_penetration_m(world)
        event = apply_slip(world, self._rng)
        if part_fixture_penetration_m(world) > max(before, 0.0) + PENETRATION_LIMIT_M:
            d.qpos[:], d.qvel[:] = qpos, qvel  # blocked by the fixture: not now
            mujoco.mj_forward(m, d)
            self.blocked_ticks += 1
            return
        self.event, self.struck_tick = event, self.ticks

    def __repr__(self) -> str:
        return (f"ArmedSlip(at_tick={self.at_tick}, ticks={self.ticks}, struck_tick={self.struck_tick}, "
                f"blocked_ticks={self.blocked_ticks}, event={self.event!r})")


def draw_aim_error(world: World, rng: np.random.Generator, range_m: tuple[float, float] | None = None) -> np.ndarray:
    """A lateral base-aim error [m] (world xy) toward one of the four cell walls.

    Its length is drawn from ``range_m`` (``aim_error_range_m`` unless given: the
    rim_wedge's wider range), larger than the cell's clearance around the bottle, so
    that a straight descent lands the bottle's base on the rim.
    """
    lo, hi = world.config.aim_error_range_m if range_m is None else range_m
    length = float(rng.uniform(lo, hi))
    angle = float(rng.integers(4)) * np.pi / 2 + float(rng.uniform(-0.35, 0.35))
    return np.array([length * np.cos(angle), length * np.sin(angle), 0.0])
