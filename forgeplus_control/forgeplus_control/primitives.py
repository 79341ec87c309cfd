"""The fixed recovery menu: scripted primitives with bounded parameters, under the same F_max.

The slow layer only *selects* one of these; the fast loop executes it. None of them
can raise the force ceiling: arm motions in contact run on the same impedance law and
ForceClamp as the skill, and the physical regrasp moves on joint drives only in
confirmed free space, with a place descent that stops at first contact.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from forgeplus_sim.errors import StagingError
from forgeplus_sim.kinematics import levelling_rotvec
from forgeplus_sim.staging import JointDrive, Pace, carry_to_handoff, pick_from_table, place_on_table
from forgeplus_sim.world import World

from .errors import ControlError
from .impedance import ImpedanceController

__all__ = ["MENU", "PARAM_BOUNDS", "PRIMITIVES", "RECOVERIES", "SAFE_ACTION", "Primitive", "PrimitiveContext",
           "PrimitiveResult", "bounded_params", "check_action", "run_primitive"]

# What a decision that is missing, late or unusable becomes: a lift and re-approach under
# the same F_max, which never adds force.
SAFE_ACTION = "retract_and_reapproach"

Bounds = dict[str, tuple[float, float, float]]  # param -> (min, max, default); lengths [m], angles [deg], times [s]


def check_action(action: str) -> None:
    """Raise a ControlError naming the menu unless ``action`` is on it."""
    if action not in PRIMITIVES:
        raise ControlError(f"unknown recovery action {action!r}; the menu is: {', '.join(PRIMITIVES)}")


def bounded_params(action: str, params: dict[str, float] | None = None) -> dict[str, float]:
    """The primitive's parameters with defaults filled in and every value clamped to its bounds."""
    check_action(action)
    out: dict[str, float] = {}
    given = params or {}
    for name, (lo, hi, default) in PRIMITIVES[action].bounds.items():
        v = given.get(name, default)
        try:
            v = float(v)
        except (TypeError, ValueError):
            v = default
        out[name] = default if not math.isfinite(v) else min(max(v, lo), hi)
    return out


@dataclass
class PrimitiveContext:
    """What a primitive may use. ``tick`` steps one control tick on the impedance law and
    returns False once the episode's step cap is reached."""

    world: World
    controller: ImpedanceController
    tick: Callable[[], bool]
    aim_correction_m: np.ndarray  # (3,) the skill's correction of its aim point (mutable)
    lateral_bias_n: np.ndarray  # (2,) mean lateral F/T of the failure window
    aim_offset_m: np.ndarray  # (3,) hand-off offset the episode was staged with


@dataclass(frozen=True)
class PrimitiveResult:
    action: str
    params: dict[str, float]
    ticks: int
    completed: bool
    ends_episode: bool


def _hold(ctx: PrimitiveContext, n: int, dpos_per_tick: np.ndarray | None = None, f_cmd: np.ndarray | None = None) -> int:
    used = 0
    for _ in range(n):
        ctx.controller.command(np.zeros(3) if dpos_per_tick is None else dpos_per_tick, np.zeros(3),
                               np.zeros(3) if f_cmd is None else f_cmd)
        used += 1
        if not ctx.tick():
            break
    return used


def _lift(ctx: PrimitiveContext, lift_m: float, ticks: int = 36) -> int:
    return _hold(ctx, ticks, np.array([0.0, 0.0, lift_m / ticks]))


def _retract_and_reapproach(ctx: PrimitiveContext, p: dict[str, float]) -> int:
    return _lift(ctx, p["lift_m"]) + _hold(ctx, 24)


def _wiggle_search(ctx: PrimitiveContext, p: dict[str, float]) -> int:
    n = max(1, round(p["duration_s"] / ctx.world.config.ctrl_dt_s))
    press = np.array([0.0, 0.0, -0.3 * ctx.controller.clamp.f_max_n])
    used, prev = 0, np.zeros(2)
    for k in range(1, n + 1):
        a = 2 * math.pi * 2.0 * k / n  # two circles
        now = p["radius_m"] * np.array([math.cos(a) - 1.0, math.sin(a)])
        ctx.controller.command(np.array([*(now - prev), 0.0]), np.zeros(3), press)
        prev = now
        used += 1
        if not ctx.tick():
            break
    return used


def _rotate_align(ctx: PrimitiveContext, p: dict[str, float]) -> int:
    """Lift clear, level the part by a bounded wrist rotation, shift away from the bias."""
    used = _lift(ctx, 0.01)
    obs = ctx.world.observe()
    steps = 24
    drot = levelling_rotvec(obs.part_up, math.radians(p["max_tilt_deg"])) / steps
    bias = ctx.lateral_bias_n
    bn = float(np.linalg.norm(bias))
    shift = np.zeros(3)
    if bn > 0.3:  # the fixture pushes the part away from the wall it sits on
        shift[:2] = bias / bn * p["shift_m"]
    ctx.aim_correction_m += shift
    for _ in range(steps):
        ctx.controller.command(shift / steps, drot, np.zeros(3))
        used += 1
        if not ctx.tick():
            break
    return used + _hold(ctx, 12)


# The regrasp's moves are timed by distance under the Panda's joint speed limits and a TCP
# speed no higher than the fixed-duration carry's own peak, and its holds end on convergence
# (staging.Pace), so that it never outruns the joint speed limits; what that costs and saves is
# measured in docs/findings-recovery.md, sections 2 and 2b.
REGRASP_PACE = Pace()


def _regrasp(ctx: PrimitiveContext, p: dict[str, float]) -> int:
    """Fully physical: lift clear, place the part on the table, re-pick it upright, carry back."""
    del p
    world = ctx.world
    used = _lift(ctx, 0.02)
    drive = JointDrive(world, q_ref=world.arm_q(), pace=REGRASP_PACE)
    drive.engage()  # refuses unless the tool is in free space
    place_on_table(drive, world.task.pick_xy_m)
    pick_from_table(drive)
    carry_to_handoff(drive, ctx.aim_offset_m)
    ctx.controller.anchor()
    return used


def _abort(ctx: PrimitiveContext, p: dict[str, float]) -> int:
    del p
    return _lift(ctx, 0.03) + _hold(ctx, 24)


@dataclass(frozen=True)
class Primitive:
    """One menu action: its name, its parameters' bounds, what runs it, and what it does."""

    name: str
    bounds: Bounds
    run: Callable[[PrimitiveContext, dict[str, float]], int]
    description: str


# The menu, in its order: the one list from which MENU, PARAM_BOUNDS, the reply schema's enum
# and the recovery prompt's menu text derive.
PRIMITIVES: dict[str, Primitive] = {p.name: p for p in (
    Primitive("retract_and_reapproach", {"lift_m": (0.005, 0.03, 0.015)}, _retract_and_reapproach,
              "lift by lift_m and hand back to the skill, which approaches again"),
    Primitive("wiggle_search", {"radius_m": (0.0002, 0.002, 0.0008), "duration_s": (0.5, 2.0, 1.0)}, _wiggle_search,
              "two circles of radius_m over duration_s, pressing at 0.3 x F_max"),
    Primitive("rotate_align", {"max_tilt_deg": (0.0, 5.0, 5.0), "shift_m": (0.0, 0.03, 0.02)}, _rotate_align,
              "lift 10 mm, level the part by at most max_tilt_deg, shift shift_m away from the lateral bias"),
    Primitive("regrasp", {}, _regrasp, "lift 20 mm, place the part on the table, pick it again, carry it back to the hand-off"),
    Primitive("abort", {}, _abort, "lift 30 mm and end the episode"),
)}
MENU: tuple[str, ...] = tuple(PRIMITIVES)
PARAM_BOUNDS: dict[str, Bounds] = {name: p.bounds for name, p in PRIMITIVES.items()}
# what a control node may be told to recover with: the supervisor's decision, none, or one menu action
RECOVERIES: tuple[str, ...] = ("supervisor", "none", *MENU)


def run_primitive(ctx: PrimitiveContext, action: str, params: dict[str, float] | None = None) -> PrimitiveResult:
    """Execute one menu action with bounded parameters; F_max is the controller's, unchanged."""
    p = bounded_params(action, params)
    f_max_before = ctx.controller.clamp.f_max_n
    t0 = ctx.world.data.time
    try:
        PRIMITIVES[action].run(ctx, p)
        completed = True
    except StagingError:
        completed = False
    used = round((ctx.world.data.time - t0) / ctx.world.config.ctrl_dt_s)
    if ctx.controller.clamp.f_max_n != f_max_before:  # cannot happen: the clamp is immutable
        raise ControlError("F_max changed during a recovery primitive")
    return PrimitiveResult(action, p, used, completed, ends_episode=(action == "abort" or not completed))
