"""The impedance target's stretch from the TCP is bounded below and beside it, free above it."""
from __future__ import annotations

import numpy as np

from forgeplus_control.clamp import ForceClamp
from forgeplus_control.episode import stage
from forgeplus_control.impedance import ImpedanceController
from forgeplus_sim import World, default_config


def _staged_controller() -> tuple[World, ImpedanceController]:
    world = World(default_config("gear", "franka_hand"))
    stage(world, 3)
    return world, ImpedanceController(world, ForceClamp(10.0))


def test_a_target_driven_down_and_sideways_against_a_stuck_tcp_stays_within_the_bounds():
    world, ctrl = _staged_controller()
    g = ctrl.gains
    for _ in range(60):  # 2 mm a tick down and sideways, far more than the arm can follow
        ctrl.command(np.array([0.0014, 0.0014, -0.002]), np.zeros(3), np.zeros(3))
        ctrl.tick()
        stretch = ctrl.target_pos_m - world.tcp_pose()[0]
        # the bound holds at the command; the TCP moves a little within the tick after it
        assert -stretch[2] <= g.max_stretch_down_m + 0.002
        assert np.hypot(stretch[0], stretch[1]) <= g.max_stretch_lateral_m + 0.002
    ctrl.command(np.zeros(3), np.zeros(3), np.zeros(3))
    stretch = ctrl.target_pos_m - world.tcp_pose()[0]
    assert -stretch[2] <= g.max_stretch_down_m + 1e-12 and np.hypot(*stretch[:2]) <= g.max_stretch_lateral_m + 1e-12
    assert -stretch[2] > 0.9 * g.max_stretch_down_m  # it was driven to the bound, not held short of it


def test_upward_the_target_is_free_and_a_small_stretch_is_untouched():
    world, ctrl = _staged_controller()
    start = ctrl.target_pos_m.copy()
    ctrl.command(np.array([0.0005, -0.0003, -0.001]), np.zeros(3), np.zeros(3))
    assert np.array_equal(ctrl.target_pos_m, start + (0.0005, -0.0003, -0.001))  # within the bounds: as commanded
    for _ in range(20):  # 2 cm up without a tick: the retracts lead the arm upward
        ctrl.command(np.array([0.0, 0.0, 0.001]), np.zeros(3), np.zeros(3))
    assert ctrl.target_pos_m[2] - world.tcp_pose()[0][2] > 0.018
