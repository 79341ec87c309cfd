"""The scripted expert: training data only, never an evaluation policy.

It reads privileged state (true part and target poses; the base-aim error of the bottle
task is the robot's belief about the target, so the expert aims where the robot thinks
the cell is) and drives the impedance target: alignment over the target, descent,
a force-guided spiral funnel search when contact stalls, seating under ``F_cmd``, then
the release and a retract. A part tilted in the grip (the slip) is refused: it hovers
above the shaft instead of forcing a bore that cannot thread. A part wedged on the
chamfer off the axis (engaged, stalled, more than 0.15 mm off) is lifted back and
realigned: the states a learner reaches in DAgger have their way out labelled.

Its force is conditioned on the commanded ceiling ``F_cmd`` (``f_max_n``) the way a
FORGE-style skill's is, so that the conditioning is something to learn. The law: until
the hub is guided it touches with ``min(search_press_n, press_fraction x F_cmd)`` (3 N
at most); once the part is ``guided_depth_m`` (10 mm) below the entrance, and while
seating, it presses ``press_fraction x F_cmd`` (half of the ceiling) downward, whatever
the ceiling, changing by at most ``press_rate_n_per_tick`` (1 N, 120 N/s: a step of tens
of newtons in one tick threw the gear against the shaft). (Measured: a full press from the entrance on pins the lateral search by
friction or wedges the hub 1 mm in, and the gear never seats above about 30 N; see
docs/findings-skill.md.) The impedance spring's pre-load (at most
``kp_z x max_lead_m``, 3 N) adds to it; the ForceClamp saturates the sum at ``F_cmd``.
It uses its budget and never exceeds it: a higher ceiling is a harder press, and what
the contact does with it is physics.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from forgeplus_sim.world import Observation, World, quat_tilt_rad

from .impedance import ImpedanceController
from .skill import SkillAction

__all__ = ["ExpertParams", "ExpertPhase", "ScriptedExpert"]


class ExpertPhase(enum.Enum):
    ALIGN = "align"
    INSERT = "insert"
    SEAT = "seat"
    RELEASE = "release"
    RETRACT = "retract"
    DONE = "done"


@dataclass(frozen=True)
class ExpertParams:
    align_gain: float = 0.2  # fraction of the target's distance to its goal moved per tick
    align_integral: float = 0.03  # plus this share of the part's lateral error (no steady offset)
    # aligned within this share of the task's lateral tolerance (0.5 mm on the gear); the lateral
    # servo goes on over the approach gap. It was 0.15 (0.15 mm): below the learner's per-tick
    # part-position noise (0.25 mm), so "aligned: descend" and "not yet: hold" were labels the
    # learner could not tell apart, and it hovered aligned at the approach height. The expert
    # seats as before with 0.5 (8 episodes per gripper, class and flow, docs/findings-skill.md).
    align_tol_fraction: float = 0.5
    approach_gap_m: float = 0.002  # part bottom this far above the entrance before inserting
    descend_m_per_tick: float = 0.00015
    slow_zone_m: float = 0.004  # within this of the seat (or the entrance), descend slowly
    slow_descend_m_per_tick: float = 0.00005
    max_lead_m: float = 0.002  # target at most this far below the TCP (bounds the spring)
    press_fraction: float = 0.5  # engaged: downward press = this share of the commanded ceiling F_cmd
    search_press_n: float = 3.0  # until the bore is guided, at most this (a hard press pins or wedges it)
    guided_depth_m: float = 0.010  # this far into the bore, the hub is guided: the full press
    press_rate_n_per_tick: float = 1.0  # the press changes by at most this per tick (120 N/s)
    refuse_tilt_rad: float = math.radians(3.0)
    engaged_depth_m: float = 0.001  # below the entrance by this much, the part is engaged
    stall_ticks: int = 30  # contact without descent this long starts the spiral
    # engaged, stalled this long and this far off the axis: a wedge on the chamfer (the radial
    # clearance is 0.2 mm): lift back to the approach height and realign. The expert alone
    # never gets there; a learner does, and DAgger needs the way out labelled. At 0.15 mm (as
    # first tried) "lift" and "press on" were labels of states the learner cannot tell apart
    # (its part-position noise is 0.25 mm a tick), and the 2F-140's learner stopped at the
    # entrance between them; 0.5 mm is the scale of the alignment tolerance above.
    wedge_lateral_m: float = 0.0005
    spiral_step_m: float = 0.00005  # spiral radius growth per tick
    spiral_max_m: float = 0.0015
    seat_ticks: int = 12
    release_ticks: int = 48
    retract_m: float = 0.06
    retract_ticks: int = 60


class ScriptedExpert:
    """A per-tick expert for the gear and bottle tasks (both grippers)."""

    def __init__(
        self, world: World, controller: ImpedanceController, f_max_n: float, params: ExpertParams | None = None
    ) -> None:
        self.world = world
        self.controller = controller
        self.f_max_n = f_max_n
        self.p = ExpertParams() if params is None else params
        self.aim_correction_m = np.zeros(3)  # moved by recovery primitives (rotate_align)
        self.reset()

    def reset(self) -> None:
        """Start the skill over from the alignment (the aim correction is kept)."""
        self.phase = ExpertPhase.ALIGN
        self._ticks_in_phase = 0
        self._best_z = math.inf
        self._stall = 0
        self._spiral_t = 0
        self._press = 0.0  # the press of the last tick [N] (rate-limited)

    @property
    def done(self) -> bool:
        return self.phase is ExpertPhase.DONE

    def detects(self, phase: str) -> bool:
        """The failure detector watches the alignment and the insertion."""
        return phase in (ExpertPhase.ALIGN.value, ExpertPhase.INSERT.value)

    def _set(self, phase: ExpertPhase) -> None:
        self.phase = phase
        self._ticks_in_phase = 0

    def _aim(self) -> np.ndarray:
        truth = self.world.truth()
        aim: np.ndarray = truth.target_pos_m + self.world.target_offset_m + self.aim_correction_m
        return aim

    def act(self, obs: Observation | None = None) -> SkillAction:
        """The next action, from privileged state (``obs`` is not read)."""
        w, p = self.world, self.p
        truth = w.truth()
        part, tcp = truth.part_pos_m, truth.tcp_pos_m
        aim = self._aim()
        task = w.task
        self._ticks_in_phase += 1
        lateral = aim[:2] - part[:2]
        seat_z = aim[2]
        entrance_z = seat_z + task.entrance_height_m
        dpos = np.zeros(3)
        f_cmd = np.zeros(3)
        release = False
        tilted = quat_tilt_rad(truth.part_up) > p.refuse_tilt_rad
        target = self.controller.target_pos_m
        # Where the TCP must be for the part to sit over the aim point; the target is
        # steered toward it proportionally, plus a small integral share of the part's
        # lateral error that removes a steady offset (a grip or tare bias).
        goal_xy = tcp[:2] + lateral
        if self.phase is ExpertPhase.ALIGN:
            self._align(dpos, part, tcp, target, goal_xy, lateral, entrance_z, tilted)
        elif self.phase is ExpertPhase.INSERT:
            self._insert(dpos, f_cmd, part, tcp, target, goal_xy, lateral, seat_z, entrance_z, tilted)
        elif self.phase is ExpertPhase.SEAT:
            f_cmd[2] = -self._press_n(engaged=True)
            if self._ticks_in_phase >= p.seat_ticks:
                self._set(ExpertPhase.RELEASE)
        elif self.phase is ExpertPhase.RELEASE:
            release = True
            if self._ticks_in_phase >= p.release_ticks:
                self._set(ExpertPhase.RETRACT)
        elif self.phase is ExpertPhase.RETRACT:
            release = True
            dpos[2] = p.retract_m / p.retract_ticks
            if self._ticks_in_phase >= p.retract_ticks:
                self._set(ExpertPhase.DONE)
        else:
            release = True
        return SkillAction(dpos_m=dpos, drot_rad=np.zeros(3), f_cmd_n=f_cmd, release=release, phase=self.phase.value)

    def _align(self, dpos: np.ndarray, part: np.ndarray, tcp: np.ndarray, target: np.ndarray, goal_xy: np.ndarray,
               lateral: np.ndarray, entrance_z: float, tilted: bool) -> None:
        """Over the aim point, down to the approach height; then INSERT (``dpos`` set in place)."""
        p, task = self.p, self.world.task
        dpos[:2] = p.align_gain * (goal_xy - target[:2]) + p.align_integral * lateral
        # Down to the approach height; below it (a learner's early descent, what a primitive
        # hands back) the part is held where it is, lifted only if it is nearly on the
        # entrance. (It used to be lifted back to the approach height, and from the very state
        # where an INSERT descends: "up" and "down" for one observation, whose average, a
        # target above the TCP against a press, held a learner hovering over the entrance.)
        approach_z = entrance_z + p.approach_gap_m
        goal_part_z = approach_z if part[2] >= approach_z else max(part[2], entrance_z + 0.5 * p.approach_gap_m)
        want_z = tcp[2] + (goal_part_z - part[2])
        # bounded approach speed, slower near the approach height (no overshoot onto a rim)
        gap = part[2] - approach_z
        vmax = p.descend_m_per_tick if abs(gap) > p.slow_zone_m else p.slow_descend_m_per_tick
        dpos[2] = np.clip(p.align_gain * (want_z - target[2]), -vmax, vmax)
        aligned = np.linalg.norm(lateral) < p.align_tol_fraction * task.lateral_tolerance_m
        if aligned and part[2] - approach_z < 0.0005 and not tilted:
            self._set(ExpertPhase.INSERT)

    def _insert(self, dpos: np.ndarray, f_cmd: np.ndarray, part: np.ndarray, tcp: np.ndarray, target: np.ndarray,
                goal_xy: np.ndarray, lateral: np.ndarray, seat_z: float, entrance_z: float, tilted: bool) -> None:
        """Down the bore under the press; back to ALIGN from a tilt or a wedge, on to SEAT at
        the seat (``dpos`` and ``f_cmd`` set in place)."""
        p, task, w = self.p, self.world.task, self.world
        engaged = part[2] <= entrance_z - p.engaged_depth_m
        wedged = engaged and self._stall >= p.stall_ticks and float(np.linalg.norm(lateral)) > p.wedge_lateral_m
        if tilted or wedged:  # refuse a bore that cannot thread, or back out of a wedge and realign
            self._set(ExpertPhase.ALIGN)
            self._best_z, self._stall, self._spiral_t = math.inf, 0, 0
        else:
            if part[2] > entrance_z - p.engaged_depth_m:
                dpos[:2] = p.align_gain * (goal_xy - target[:2]) + p.align_integral * lateral + self._spiral()
            # once the bore has engaged, the fixture guides it: no lateral push (a
            # lateral servo on an engaged part wedges it)
            if tcp[2] - target[2] < p.max_lead_m:  # bound the spring's pre-load
                near = part[2] - seat_z < p.slow_zone_m or abs(part[2] - entrance_z) < p.slow_zone_m * 0.5
                dpos[2] = -(p.slow_descend_m_per_tick if near else p.descend_m_per_tick)
            f_cmd[2] = -self._press_n(engaged=part[2] <= entrance_z - p.guided_depth_m)
            self._track_stall(part[2], w.last_contact.final_env_normal_n > 0.5)
            if part[2] - seat_z < task.seat_tolerance_m * 0.8:
                self._set(ExpertPhase.SEAT)

    def press_target_n(self, engaged: bool) -> float:
        """The press the law asks for [N], before its rate limit."""
        full = self.p.press_fraction * self.f_max_n
        return full if engaged else min(full, self.p.search_press_n)

    def _press_n(self, engaged: bool) -> float:
        """The force law (module docstring): a fixed share of the commanded ceiling once
        the bore has engaged; a light touch, never more than that share, before."""
        want = self.press_target_n(engaged)
        step = self.p.press_rate_n_per_tick
        self._press = min(max(want, self._press - step), self._press + step)
        return self._press

    def _track_stall(self, part_z: float, in_contact: bool) -> None:
        if part_z < self._best_z - 0.0001:
            self._best_z = part_z
            self._stall = 0
        elif in_contact:
            self._stall += 1

    def _spiral(self) -> np.ndarray:
        """Lateral offset increments of an Archimedean spiral once contact has stalled."""
        if self._stall < self.p.stall_ticks:
            return np.zeros(2)
        self._spiral_t += 1
        t = self._spiral_t
        r = min(self.p.spiral_step_m * t, self.p.spiral_max_m)
        a = 0.35 * t
        r_prev = min(self.p.spiral_step_m * (t - 1), self.p.spiral_max_m)
        a_prev = 0.35 * (t - 1)
        return np.array([r * math.cos(a) - r_prev * math.cos(a_prev), r * math.sin(a) - r_prev * math.sin(a_prev)])
