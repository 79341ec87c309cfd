"""Real time: the physics server ticks on the wall clock with the latest command.

In lockstep the sim steps when the control node's request arrives. In real time it
steps every control period of wall time, as a robot does, whatever the controller
managed: with the latest command if it came in time (computed on the state of the last
tick: then the tick is exactly the lockstep one), else the previous controls held on its
own state, and that tick is a *missed deadline*. A command that comes late (computed on
an older state) gives its controls only.

The period is shared: the sim's physics, then the control node's answer to it. The
control node is owed at least ``control_share`` of a period after each tick's answer;
a tick whose physics leaves it less (a contact-heavy tick on a loaded host) is an
*overrun*: the next tick waits until the control node has had its share, so the sim
falls behind the wall clock instead of charging its own slowness to the controller.
Overruns and the time lost to them are counted apart from missed deadlines; a missed
deadline is then always the control node's (or its host's) lateness. A tick that starts
late for any other reason (the host did not run the sim in time) re-anchors the schedule
in the same way. The clock starts with the first command of an episode and stops at
``idle``; while stopped, the first command's state is taken whole (the control node's
reset and staging placements travel with it).

A *placement* (the control node set its world's state outside physics: a reset, a staged
part, the injected slip) is a command whose state differs from the sim's own state of
the tick it was computed on (time, qpos, qvel, act; the sim keeps its recent ticks'
states to compare). A placement is taken whole however late it comes, and even when a
newer command came before the sim used it: else a late answer on a loaded host would
silently drop the episode's disturbance. Taken late, it sets the sim back to the control
node's placed state (the ticks since are stepped again from there, the wall clock going
on), and is still counted as a missed deadline.

``latency_ticks`` (default 1) lets a command be that many ticks old, as a robot's
controller whose command takes effect a cycle after the measurement it was computed
on: a command on the current state is still taken whole (the lockstep tick), one up to
``latency_ticks`` older gives its controls to the tick and is no missed deadline. The
control node then computes while the sim steps, on the other core, and is owed no share
of the period (an overrun is then physics longer than the period). With 0, physics and
control share each period serially (ros2_control's read, update, write in one cycle):
on this VM that missed 2-200 deadlines per 10,000 ticks (the control node's answer takes
1.6 ms at p50 but 3.5-5 ms at times, against its 4.2 ms share; and more when the
hypervisor takes the vCPU); one tick of latency missed none in the quiet runs, a few
(most just after the hypervisor took the vCPU) in the others.
"""
from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from .physics import get_state, set_state
from .server import PhysicsServer
from .sensing import ContactReport

__all__ = ["CONTROL_SHARE", "HISTORY_TICKS", "LATE_S", "Command", "RealtimeTick", "RealtimeServer"]

LATE_S = 0.0005  # a tick that starts this much after its deadline re-anchors the schedule
HISTORY_TICKS = 240  # the sim's own states kept to recognise a placement [ticks: 2 s at 120 Hz]
CONTROL_SHARE = 0.5  # of a period: the control node's time at least, from a tick's answer to the next tick


@dataclass(frozen=True)
class Command:
    seq: int
    base_tick: int  # the tick whose state the command's state was computed from
    kind: str  # hold or drive
    state: np.ndarray
    params: np.ndarray


@dataclass(frozen=True)
class RealtimeTick:
    command: Command  # the command whose controls this tick held
    pre: np.ndarray
    post: np.ndarray
    sensors: np.ndarray  # the sensor readings of its last physics step
    report: ContactReport
    period_s: float  # wall time since the previous tick started (0 for the first)
    step_s: float  # wall time of this tick's physics
    missed: bool  # the command in hand was computed on a state more than latency_ticks ticks old
    overrun: bool  # its physics left the control node less than its share: the next tick waits


class RealtimeServer:
    """Decides what each wall-clock tick steps; the caller owns the waiting."""

    KINDS = ("hold", "drive")

    def __init__(self, server: PhysicsServer, clock: Callable[[], float] = time.monotonic,
                 control_share: float = CONTROL_SHARE, latency_ticks: int = 1) -> None:
        if not 0.0 <= control_share < 1.0:
            raise ValueError(f"control_share is a fraction of the period in [0, 1), not {control_share!r}")
        if latency_ticks < 0:
            raise ValueError(f"latency_ticks is a number of ticks >= 0, not {latency_ticks!r}")
        self.server = server
        self.period_s = server.world.config.ctrl_dt_s
        self.latency_ticks = latency_ticks
        self.control_share_s = control_share * self.period_s if latency_ticks == 0 else 0.0
        self._now = clock
        self.latest: Command | None = None
        self.running = False
        self.missed_deadlines = 0  # since the clock last started
        self.overruns = 0  # since the clock last started
        self.behind_s = 0.0  # how far overruns and late starts set the sim behind the wall clock
        self._used_seq: int | None = None
        self._next_s = 0.0
        self._last_start_s: float | None = None
        self._whole_state = True
        self._scratch = mujoco.MjData(server.world.model)
        m = server.world.model
        self._physics_len = 1 + m.nq + m.nv + m.na  # time, qpos, qvel, act: the head of an integration state
        self._history: OrderedDict[int, np.ndarray] = OrderedDict()  # tick -> its post state's head
        self._placement: Command | None = None  # a placement not yet used
        self.placements = 0  # since the clock last started: placements taken

    def command(self, command: Command) -> None:
        if command.kind not in self.KINDS:
            raise ValueError(f"real time steps {', '.join(self.KINDS)} commands, not {command.kind!r}")
        if not self.running:
            self.running, self._whole_state, self._placement = True, True, None
            self._next_s, self._last_start_s = self._now(), None
            self.missed_deadlines, self.overruns, self.behind_s, self.placements = 0, 0, 0.0, 0
        elif self._is_placement(command):
            self._placement = command  # kept until a tick takes it, newer commands or not
        self.latest = command

    def _is_placement(self, command: Command) -> bool:
        """The command's state is not the sim's own of the tick it was computed on. A
        command older than the history is taken for the controller's own (not a placement)."""
        own = self._history.get(command.base_tick)
        return own is not None and not np.array_equal(command.state[:self._physics_len], own)

    def idle(self) -> None:
        """Stop the clock (the episode is over); the next command starts it again."""
        self.running, self.latest = False, None

    def seconds_to_next(self) -> float:
        return self._next_s - self._now()

    def tick(self) -> RealtimeTick:
        """Step the tick that is due (call when :meth:`seconds_to_next` <= 0)."""
        cmd = self.latest if self._placement is None else self._placement
        assert cmd is not None and self.running, "the clock runs only with a command"
        start = self._now()
        fresh = cmd.seq != self._used_seq
        placed = cmd is self._placement
        lockstep = fresh and (self._whole_state or cmd.base_tick == self.server.ticks)  # the lockstep tick
        whole = lockstep or placed
        self._placement = None
        self.placements += placed
        m, d = self.server.world.model, self.server.world.data
        if whole:
            state = cmd.state
        else:
            if fresh:  # computed on an older state: its controls on ours
                set_state(m, self._scratch, cmd.state)
                d.ctrl[:] = self._scratch.ctrl
            state = get_state(m, d)  # else the controls last applied stay held
        on_time = lockstep or cmd.base_tick >= self.server.ticks - self.latency_ticks  # at most latency_ticks old
        if not on_time:
            self.missed_deadlines += 1
        pre, post, sensors, report = self.server.handle((cmd.kind, state, 0, self.server.world.config.substeps, cmd.params))
        assert report is not None
        self._history[self.server.ticks] = post[:self._physics_len].copy()
        while len(self._history) > HISTORY_TICKS:
            self._history.popitem(last=False)
        end = self._now()
        period = 0.0 if self._last_start_s is None else start - self._last_start_s
        self._last_start_s, self._used_seq, self._whole_state = start, cmd.seq, False
        # The next deadline is a period after this one; a tick that started late moves
        # the schedule instead: ticks back to back to catch up would each come before
        # the control node could answer. So does an overrun, to give the control node
        # its share after this tick's answer.
        late = start - self._next_s
        if late > LATE_S:
            self.behind_s += late
            self._next_s = start
        self._next_s += self.period_s
        overrun = end + self.control_share_s > self._next_s
        if overrun:
            self.overruns += 1
            self.behind_s += end + self.control_share_s - self._next_s
            self._next_s = end + self.control_share_s
        return RealtimeTick(cmd, pre, post, sensors, report, period, end - start, not on_time, overrun)
