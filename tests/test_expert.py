"""The training-only scripted expert: its press follows the commanded ceiling and never exceeds it."""
from __future__ import annotations

import pytest

from forgeplus_control.clamp import ForceClamp
from forgeplus_control.episode import EpisodeSettings, run_episode
from forgeplus_control.expert import ScriptedExpert
from forgeplus_control.impedance import ImpedanceController
from forgeplus_sim import World, default_config


@pytest.mark.parametrize("f_cmd, guided, searching", [(4.0, 2.0, 2.0), (10.0, 5.0, 3.0), (60.0, 30.0, 3.0),
                                                      (120.0, 60.0, 3.0)])
def test_the_press_is_half_the_ceiling_once_guided_and_a_light_touch_before(f_cmd, guided, searching):
    world = World(default_config("gear", "franka_hand"))
    expert = ScriptedExpert(world, ImpedanceController(world, ForceClamp(f_cmd)), f_cmd)
    assert expert.press_target_n(engaged=True) == pytest.approx(guided)
    assert expert.press_target_n(engaged=False) == pytest.approx(searching)
    presses = [expert._press_n(engaged=True) for _ in range(100)]
    assert presses[0] == pytest.approx(min(1.0, guided))  # at most 1 N more per tick
    assert max(abs(b - a) for a, b in zip(presses, presses[1:])) <= 1.0 + 1e-12
    assert presses[-1] == pytest.approx(guided) and max(presses) <= f_cmd


def test_a_higher_ceiling_is_a_harder_press_within_the_ceiling():
    world = World(default_config("gear", "franka_hand"))
    peaks = {}
    for f_cmd in (5.0, 20.0):
        result = run_episode(world, 3, f_cmd, None, EpisodeSettings(k_max=0, step_cap_s=12.0))
        assert result.seated and result.peak_command_n <= f_cmd + 1e-9
        peaks[f_cmd] = result.peak_command_n
    assert peaks[20.0] > 8.0 > peaks[5.0]  # the old expert pressed at most 4 N (plus its spring) at any ceiling
