"""Each recovery primitive in the world: its effect, its bounds, and F_max unchanged."""
from __future__ import annotations

import math

import numpy as np
import pytest

from forgeplus_control import ControlError, ForceClamp
from forgeplus_control.expert import ScriptedExpert
from forgeplus_control.impedance import ImpedanceController
from forgeplus_control.primitives import MENU, PrimitiveContext, bounded_params, run_primitive
from forgeplus_sim import World, default_config, quat_tilt_rad
from forgeplus_sim.staging import stage

F_MAX = 10.0


def _context(disturbance: str = "none", gripper: str = "franka_hand") -> tuple[PrimitiveContext, list[float]]:
    # the slip cases need a tilted grip: the hand-set tilt (the physical displacement leaves none)
    tilt = {"slip_mode": "hand_set_tilt"} if disturbance == "slip" else {}
    world = World(default_config("gear", gripper, disturbance=disturbance, **tilt))
    staging = stage(world, 0)
    ctrl = ImpedanceController(world, ForceClamp(F_MAX))
    commands: list[float] = []

    def tick() -> bool:
        ctrl.tick()
        commands.append(float(np.linalg.norm(ctrl.last_force_n)))
        return True

    ctx = PrimitiveContext(world, ctrl, tick, np.zeros(3), np.zeros(2), staging.aim_error_m)
    return ctx, commands


def test_menu_has_no_way_to_raise_the_ceiling() -> None:
    assert MENU == ("retract_and_reapproach", "wiggle_search", "rotate_align", "regrasp", "abort")
    assert not any("ceiling" in a or "increase" in a or "press" in a for a in MENU)
    with pytest.raises(ControlError, match="the menu is"):
        bounded_params("increase_ceiling")


def test_parameters_are_clamped_to_their_bounds() -> None:
    assert bounded_params("retract_and_reapproach", {"lift_m": 5.0}) == {"lift_m": 0.03}
    assert bounded_params("wiggle_search", {"radius_m": -1, "duration_s": float("nan")}) == {
        "radius_m": 0.0002, "duration_s": 1.0}
    assert bounded_params("rotate_align", {"max_tilt_deg": 90, "shift_m": "far"})["max_tilt_deg"] == 5.0


def test_retract_and_reapproach_lifts_by_its_bounded_amount() -> None:
    ctx, commands = _context()
    z0 = ctx.world.tcp_pose()[0][2]
    result = run_primitive(ctx, "retract_and_reapproach", {"lift_m": 0.5})
    assert result.params == {"lift_m": 0.03} and result.completed and not result.ends_episode
    assert ctx.world.tcp_pose()[0][2] - z0 == pytest.approx(0.03, abs=0.003)
    assert max(commands) <= F_MAX + 1e-9 and ctx.controller.clamp.f_max_n == F_MAX


def test_wiggle_search_stays_within_its_radius() -> None:
    ctx, commands = _context()
    x0 = ctx.world.tcp_pose()[0]
    xs = []
    ctx.world.tick_observers.append(lambda w: xs.append(w.tcp_pose()[0]))
    run_primitive(ctx, "wiggle_search", {"radius_m": 0.001, "duration_s": 1.0})
    lateral = max(float(np.linalg.norm((x - x0)[:2])) for x in xs)
    assert 0.0005 < lateral < 0.0025
    assert max(commands) <= F_MAX + 1e-9


def test_rotate_align_corrects_at_most_its_bound() -> None:
    ctx, commands = _context("slip")
    tilt0 = math.degrees(quat_tilt_rad(ctx.world.truth().part_up))
    ctx.lateral_bias_n = np.array([1.0, 0.0])
    result = run_primitive(ctx, "rotate_align", {"max_tilt_deg": 5.0, "shift_m": 0.01})
    tilt1 = math.degrees(quat_tilt_rad(ctx.world.truth().part_up))
    assert tilt0 > 7.0
    assert 0.0 < tilt0 - tilt1 <= 5.0 + 0.8  # levelled by at most the bound (plus tracking)
    assert np.allclose(ctx.aim_correction_m, [0.01, 0.0, 0.0])
    assert result.completed and max(commands) <= F_MAX + 1e-9


@pytest.mark.parametrize("gripper", ["franka_hand", "robotiq_2f140"])
def test_regrasp_restores_the_grip(gripper: str) -> None:
    ctx, _ = _context("slip", gripper)
    assert math.degrees(quat_tilt_rad(ctx.world.truth().part_up)) > 7.0
    peaks: list[float] = []
    ctx.world.tick_observers.append(lambda w: peaks.append(w.last_contact.peak_env_normal_n))
    result = run_primitive(ctx, "regrasp")
    assert result.completed
    assert math.degrees(quat_tilt_rad(ctx.world.truth().part_up)) < 1.0
    assert ctx.world.part_held()
    assert max(peaks) < 20.0  # placing and re-picking never press the part hard
    assert ctx.controller.clamp.f_max_n == F_MAX


def test_abort_ends_the_episode_and_backs_off() -> None:
    ctx, _ = _context()
    z0 = ctx.world.tcp_pose()[0][2]
    result = run_primitive(ctx, "abort")
    assert result.ends_episode and ctx.world.tcp_pose()[0][2] > z0 + 0.02


def test_fmax_cannot_change_during_recovery() -> None:
    ctx, _ = _context()
    clamp = ctx.controller.clamp
    with pytest.raises(ControlError, match="immutable"):
        clamp._f_max = 50.0  # noqa: SLF001
    for action in ("retract_and_reapproach", "wiggle_search"):
        run_primitive(ctx, action, {"lift_m": 0.01})
        assert clamp.f_max_n == F_MAX
    # the expert keeps the budget it was given; nothing in the loop can raise it
    assert ScriptedExpert(ctx.world, ctx.controller, clamp.f_max_n).f_max_n == F_MAX
