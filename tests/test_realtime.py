"""The real-time schedule of the sim (ROS-free): deadlines, missed deadlines, overruns.

The server's clock is scripted: every call to it returns the next scripted time, so a
test says when a tick starts and when its physics ends (a tick reads the clock twice).
"""
from __future__ import annotations

import numpy as np
import pytest

from forgeplus_sim import default_config
from forgeplus_sim.physics import get_state
from forgeplus_sim.server import PhysicsServer
from forgeplus_sim.realtime import Command, RealtimeServer

PERIOD_S = 1.0 / 120.0


class ScriptedClock:
    def __init__(self) -> None:
        self.times: list[float] = [0.0]  # the first: the clock starting with the first command

    def then(self, *times_s: float) -> None:
        self.times.extend(times_s)

    def __call__(self) -> float:
        assert self.times, "the server read the clock more often than the test scripted"
        return self.times.pop(0)


@pytest.fixture(scope="module")
def server() -> PhysicsServer:
    return PhysicsServer(default_config("gear", "franka_hand"))


def _command(server: PhysicsServer, seq: int, base_tick: int) -> Command:
    d = server.world.data
    return Command(seq, base_tick, "hold", get_state(server.world.model, d), np.zeros(0))


def _realtime(server: PhysicsServer, clock: ScriptedClock) -> RealtimeServer:
    rt = RealtimeServer(server, clock=clock, latency_ticks=0)  # the serial share
    rt.command(_command(server, 1, server.ticks))
    return rt


def test_fresh_commands_keep_every_deadline(server: PhysicsServer):
    clock = ScriptedClock()
    rt = _realtime(server, clock)
    for k in range(3):
        start = k * PERIOD_S
        clock.then(start, start + 0.002)  # 2 ms of physics: the control node has the rest
        tick = rt.tick()
        assert not tick.missed and not tick.overrun
        assert tick.step_s == pytest.approx(0.002)
        clock.then(start + 0.003)
        assert rt.seconds_to_next() == pytest.approx(start + PERIOD_S - (start + 0.003))
        rt.command(_command(server, 2 + k, server.ticks))  # answered on the tick's state
    assert rt.missed_deadlines == 0 and rt.overruns == 0 and rt.behind_s == 0.0


def test_no_fresh_command_is_a_missed_deadline_and_the_controls_are_held(server: PhysicsServer):
    clock = ScriptedClock()
    rt = _realtime(server, clock)
    clock.then(0.0, 0.002)
    rt.tick()
    late = _command(server, 7, server.ticks)  # computed on this tick's state ...
    clock.then(PERIOD_S, PERIOD_S + 0.002)  # ... but not in time for the next
    assert rt.tick().missed
    rt.command(late)
    clock.then(2 * PERIOD_S, 2 * PERIOD_S + 0.002)
    assert rt.tick().missed
    rt.command(_command(server, 8, server.ticks))
    clock.then(3 * PERIOD_S, 3 * PERIOD_S + 0.002)
    assert not rt.tick().missed
    assert rt.missed_deadlines == 2 and rt.overruns == 0


def test_an_overrun_waits_for_the_control_share_and_is_not_a_missed_deadline(server: PhysicsServer):
    clock = ScriptedClock()
    rt = _realtime(server, clock)
    share_s = rt.control_share_s
    clock.then(0.0, 0.010)  # physics longer than a period
    tick = rt.tick()
    assert tick.overrun and not tick.missed
    clock.then(0.010)
    assert rt.seconds_to_next() == pytest.approx(share_s)  # the next tick waits for the control node
    assert rt.behind_s == pytest.approx(0.010 + share_s - PERIOD_S)
    rt.command(_command(server, 2, server.ticks))
    clock.then(0.010 + share_s, 0.012 + share_s)
    tick = rt.tick()
    assert not tick.missed and not tick.overrun
    assert tick.period_s == pytest.approx(0.010 + share_s)
    assert rt.missed_deadlines == 0 and rt.overruns == 1


def test_a_late_start_moves_the_schedule_instead_of_ticking_back_to_back(server: PhysicsServer):
    clock = ScriptedClock()
    rt = _realtime(server, clock)
    clock.then(0.005, 0.006)  # the host ran the sim 5 ms late
    rt.tick()
    clock.then(0.006)
    assert rt.seconds_to_next() == pytest.approx(0.005 + PERIOD_S - 0.006)
    assert rt.behind_s == pytest.approx(0.005)


def test_the_control_share_is_a_fraction_of_the_period(server: PhysicsServer):
    with pytest.raises(ValueError, match=r"fraction of the period in \[0, 1\)"):
        RealtimeServer(server, control_share=1.0, latency_ticks=0)


def test_with_a_tick_of_latency_a_command_one_tick_old_is_on_time_two_are_missed(server: PhysicsServer):
    clock = ScriptedClock()
    rt = RealtimeServer(server, clock=clock, latency_ticks=1)
    rt.command(_command(server, 1, server.ticks))
    assert rt.control_share_s == 0.0  # the control node computes while the sim steps
    clock.then(0.0, 0.002)
    rt.tick()
    rt.command(_command(server, 2, server.ticks - 1))  # computed on the state before the last tick
    clock.then(PERIOD_S, PERIOD_S + 0.002)
    assert not rt.tick().missed  # its controls, one tick late: allowed
    clock.then(2 * PERIOD_S, 2 * PERIOD_S + 0.002)
    assert rt.tick().missed  # the same command again: now two ticks old
    rt.command(_command(server, 3, server.ticks))  # on the current state: the lockstep tick
    clock.then(3 * PERIOD_S, 3 * PERIOD_S + 0.002)
    assert not rt.tick().missed
    clock.then(4 * PERIOD_S, 4 * PERIOD_S + 0.002)
    assert not rt.tick().missed  # held one tick: still within the latency
    assert rt.missed_deadlines == 1
    clock.then(5 * PERIOD_S, 5 * PERIOD_S + 0.010)  # physics longer than the period
    tick = rt.tick()
    assert tick.overrun and tick.missed
    clock.then(5 * PERIOD_S + 0.010)
    assert rt.seconds_to_next() == pytest.approx(0.0)  # the next tick right away: no share to wait for


PLACED_AT_M = (0.4, 0.4, 1.0)  # in free air, clear of the arm, the fixture and the table


def _placed(server: PhysicsServer, seq: int) -> Command:
    """A command on the sim's current state with the part set at rest at PLACED_AT_M: a placement."""
    w, m = server.world, server.world.model
    state = get_state(m, w.data)
    state[1 + w.part_qpos_adr:1 + w.part_qpos_adr + 3] = PLACED_AT_M  # the state's head: time, qpos, qvel
    state[1 + m.nq + w.part_dof_adr:1 + m.nq + w.part_dof_adr + 6] = 0.0
    return Command(seq, server.ticks, "hold", state, np.zeros(0))


def _part_z_m(server: PhysicsServer) -> float:
    return float(server.world.data.qpos[server.world.part_qpos_adr + 2])


def test_a_late_placement_is_still_taken_whole(server: PhysicsServer):
    clock = ScriptedClock()
    rt = _realtime(server, clock)
    clock.then(0.0, 0.002)
    rt.tick()
    placement = _placed(server, 2)  # computed on this tick: comes a tick late
    clock.then(PERIOD_S, PERIOD_S + 0.002)
    assert rt.tick().missed  # no answer in time: the controls held
    rt.command(placement)
    clock.then(2 * PERIOD_S, 2 * PERIOD_S + 0.002)
    tick = rt.tick()
    assert tick.missed  # late, and counted so
    assert tick.command.seq == 2 and rt.placements == 1
    assert _part_z_m(server) == pytest.approx(PLACED_AT_M[2], abs=0.001)  # where it was placed, a tick of fall on


def test_a_placement_is_taken_even_when_a_newer_command_came_before_the_tick(server: PhysicsServer):
    clock = ScriptedClock()
    rt = _realtime(server, clock)
    clock.then(0.0, 0.002)
    rt.tick()
    placement = _placed(server, 2)
    clock.then(PERIOD_S, PERIOD_S + 0.002)
    rt.tick()  # missed: the placement had not come
    rt.command(placement)
    rt.command(_command(server, 3, server.ticks))  # the answer to the tick the placement missed, on its state
    clock.then(2 * PERIOD_S, 2 * PERIOD_S + 0.002)
    assert rt.tick().command.seq == 2  # the placement first ...
    assert _part_z_m(server) == pytest.approx(PLACED_AT_M[2], abs=0.001)
    clock.then(3 * PERIOD_S, 3 * PERIOD_S + 0.002)
    tick = rt.tick()
    assert tick.command.seq == 3 and rt.placements == 1  # ... then the newer command's controls
    assert _part_z_m(server) == pytest.approx(PLACED_AT_M[2], abs=0.002)  # on the placed state: not undone


def test_a_late_command_on_the_sims_own_state_is_no_placement(server: PhysicsServer):
    clock = ScriptedClock()
    rt = _realtime(server, clock)
    clock.then(0.0, 0.002)
    rt.tick()
    late = _command(server, 2, server.ticks)
    clock.then(PERIOD_S, PERIOD_S + 0.002)
    rt.tick()
    after_s = float(server.world.data.time)
    rt.command(late)
    clock.then(2 * PERIOD_S, 2 * PERIOD_S + 0.002)
    assert rt.tick().missed and rt.placements == 0
    assert float(server.world.data.time) > after_s  # its controls on the sim's state: no step back
