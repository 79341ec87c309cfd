"""The lockstep link: a world's physics stepped by the sim node.

:class:`RosPhysicsLink` is the control side of :class:`~forgeplus_sim.physics.RemotePhysics`
over ROS 2: it publishes a ``PhysicsRequest`` and waits for the ``PhysicsReply`` with the
same sequence number (one round trip per control tick). :class:`SharedWorldLink` is the
link when the sim node lives in the control node's process (composed): one world, shared
by the two nodes as composed C++ nodes share memory, the sim node publishing its topics
after every tick. The request and the reply travel as CDR bytes written and read
directly (:mod:`.lockstep_cdr`).
"""
from __future__ import annotations

import array
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from forgeplus_interfaces.msg import PhysicsReply, PhysicsRequest

from .lean_spin import LeanSpin
from .lockstep_cdr import Reply, physics_request, read_physics_reply
from .matching import wait_until
from .names import SIM_REPLY, SIM_REQUEST
from .qos import LOCKSTEP_QOS

if TYPE_CHECKING:
    from ..config import WorldConfig
    from ..physics import Answer
    from ..world import World

__all__ = ["REQUEST_TOPIC", "REPLY_TOPIC", "LocalSim", "PhysicsLink", "RosPhysicsLink", "SharedWorldLink",
           "doubles"]

REQUEST_TOPIC, REPLY_TOPIC = SIM_REQUEST, SIM_REPLY
_RESEND_S = 1.0
def doubles(values: np.ndarray) -> array.array:
    """A float64[] field's value from an array, without a Python list in between."""
    return array.array("d", np.ascontiguousarray(values, dtype=float).tobytes())


def realtime_summary(periods_s: list[float], steps_s: list[float], compute_s: list[float], missed_deadlines: int,
                     missed_at: list[int], overruns: int = 0, behind_s: float = 0.0, placements: int = 0,
                     missed_at_s: list[float] | None = None) -> dict[str, Any]:
    """Tick period p50/p99/max [ms], missed deadlines (and the episode ticks after which
    they were found, and when: ``time.monotonic()`` of the control node), overruns and
    how far they set the sim behind the wall clock [ms], the placements the sim took
    (:mod:`.realtime`), and per tick: the period, the physics time and the control node's
    time from the answer to its next command, of a real-time episode ({} in lockstep)."""
    if not periods_s:
        return {}
    p = np.asarray(periods_s) * 1e3
    return {"ticks": len(p) + 1, "period_p50_ms": float(np.percentile(p, 50)),
            "period_p99_ms": float(np.percentile(p, 99)), "period_max_ms": float(p.max()),
            "missed_deadlines": int(missed_deadlines), "missed_at_tick": list(missed_at),
            "missed_at_monotonic_s": [round(float(t), 6) for t in (missed_at_s or [])],
            "overruns": int(overruns), "behind_ms": round(behind_s * 1e3, 3),
            "placements": int(placements), "periods_ms": [round(float(v), 3) for v in p],
            "physics_ms": [round(float(v) * 1e3, 3) for v in steps_s],
            "control_ms": [round(float(v) * 1e3, 3) for v in compute_s]}


class PhysicsLink(Protocol):
    """What the control node needs of a link: a world for each episode whose physics the
    sim node runs, the sim's last tick number, and an executor over the control node's
    I/O node (for its service clients)."""

    executor: SingleThreadedExecutor

    @property
    def last_tick(self) -> int: ...

    def after_request(self, send: Callable[[], None]) -> None:
        """Run ``send`` (a publish off the control loop's critical path) once the next
        request has gone out, while the sim steps; at once where there is no round trip."""

    def begin_episode(self) -> None: ...

    def end_episode(self) -> dict[str, Any]: ...

    def make_world(self, config: WorldConfig) -> World: ...

    def wait_for_sim(self, timeout_s: float = 30.0) -> None: ...

    def close(self) -> None: ...


class RosPhysicsLink:
    """Request/answer over the lockstep topics, spinning ``node`` while it waits.

    ``realtime``: the sim ticks on the wall clock, so the answer to a request is the next
    tick the sim completes, whichever command it held (a tick that missed its deadline
    held the previous one): the mirror always takes the sim's newest state."""

    def __init__(self, node: Node, timeout_s: float = 10.0, realtime: bool = False) -> None:
        self.node = node
        self.timeout_s = timeout_s
        self.realtime = realtime
        self._pub = node.create_publisher(PhysicsRequest, REQUEST_TOPIC, LOCKSTEP_QOS)
        self._sub = node.create_subscription(PhysicsReply, REPLY_TOPIC, self._on_reply, LOCKSTEP_QOS, raw=True)
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)
        self._lean = LeanSpin(node, [self._sub])
        self._seq = time.time_ns()  # unique per link: the sim caches its last answer by sequence number
        self._reply: Reply | None = None
        self._newest: Reply | None = None  # real time: the newest tick the sim completed
        self.last_tick = 0  # the sim's number of the last completed tick
        self.periods_s: list[float] = []  # real time: the wall period of each tick of the episode
        self.missed_deadlines = 0
        self.overruns = 0  # real time: ticks whose physics left this side less than its share
        self.behind_s = 0.0
        self.placements = 0  # real time: commands the sim took whole as placements
        self.missed_at: list[int] = []  # the episode ticks after which a deadline was found missed
        self.missed_at_s: list[float] = []  # and when (time.monotonic(), as the answer came)
        self._first_tick = 0
        self.steps_s: list[float] = []  # real time: the wall time of each tick's physics
        self.compute_s: list[float] = []  # real time: this side's time from a tick's answer to the next request
        self._answered_at: float | None = None
        self._after_request: list[Callable[[], None]] = []

    def after_request(self, send: Callable[[], None]) -> None:
        self._after_request.append(send)

    def _send_deferred(self) -> None:
        sends, self._after_request = self._after_request, []
        for send in sends:
            send()

    def begin_episode(self) -> None:
        self.periods_s, self.steps_s, self.compute_s, self.missed_deadlines, self.missed_at = [], [], [], 0, []
        self.overruns, self.behind_s, self.placements = 0, 0.0, 0
        self.missed_at_s = []
        self._answered_at = None
        self._first_tick = self.last_tick  # the episode's ticks count from here

    def end_episode(self) -> dict[str, Any]:
        """Stop a real-time sim's clock; the episode's tick periods and missed deadlines."""
        self._send_deferred()
        if self.periods_s:
            self._request("idle", np.zeros(0), 0, 0, np.zeros(0))
        self._answered_at = None
        return realtime_summary(self.periods_s, self.steps_s, self.compute_s, self.missed_deadlines, self.missed_at,
                                self.overruns, self.behind_s, self.placements, self.missed_at_s)

    def wait_for_sim(self, timeout_s: float = 30.0) -> None:
        """Block until the sim node is subscribed and its answers reach us."""
        if not wait_until(lambda: self._pub.get_subscription_count() > 0 and self._sub.get_publisher_count() > 0,
                          timeout_s, lambda: self.executor.spin_once(timeout_sec=0.05)):
            raise TimeoutError(f"no sim node on {REQUEST_TOPIC} within {timeout_s:g} s")

    def make_world(self, config: WorldConfig) -> World:
        """A mirror world whose every tick is stepped by the sim node."""
        from ..physics import RemotePhysics
        from ..world import World

        return World(config, physics=RemotePhysics(self))

    def _on_reply(self, data: bytes) -> None:
        msg = read_physics_reply(data)
        if self.realtime and msg.tick_done:
            if self._newest is None or msg.tick > self._newest.tick:
                self._newest = msg  # whenever it came (also while the control node computed)
        elif msg.seq == self._seq:
            self._reply = msg  # lockstep, or the acknowledgement of an idle request

    def __call__(self, request: tuple[Any, ...]) -> Answer:
        if self._answered_at is not None and request[0] != "substep":
            self.compute_s.append(time.monotonic() - self._answered_at)
        r = self._request(*request)
        self._answered_at = time.monotonic() if r.period_s > 0.0 else None
        if r.tick_done:
            self.last_tick = r.tick
            if r.period_s > 0.0:
                self.periods_s.append(float(r.period_s))
                self.steps_s.append(float(r.step_s))
            if r.missed_deadlines > self.missed_deadlines:
                self.missed_at.append(self.last_tick - self._first_tick)
                self.missed_at_s.append(self._answered_at or time.monotonic())
            self.missed_deadlines = int(r.missed_deadlines)
            self.overruns, self.behind_s, self.placements = r.overruns, r.behind_s, r.placements
        return r.pre_state, r.post_state, r.sensordata, r.report

    def _request(self, kind: str, state: np.ndarray, substep: int, substeps: int, params: np.ndarray) -> Reply:
        self._seq += 1
        self._reply = None
        msg = physics_request(self._seq, self.last_tick, kind, int(substep), int(substeps), state, params)
        self._pub.publish(msg)
        # while the sim steps: the deferred publishes, then the executor's other work if due
        # (after the answer it would delay the next request)
        self._send_deferred()
        self._lean.housekeep(self.executor)
        start = time.monotonic()
        resend = start + _RESEND_S
        next_tick = self.realtime and kind != "idle"  # real time answers with the sim's next tick
        while (self._newer_tick() if next_tick else self._reply) is None:
            now = time.monotonic()
            if now > start + self.timeout_s:
                raise TimeoutError(f"the sim node did not answer step {self._seq} within {self.timeout_s:g} s")
            if now > resend:  # a request published before DDS matched the sim's reader is lost
                self._pub.publish(msg)  # the sim answers a repeated sequence number from its cache
                resend = now + _RESEND_S
            self._lean.spin_once(self.executor, timeout_s=0.01)
        answer = self._newer_tick() if next_tick else self._reply
        assert answer is not None
        return answer

    def _newer_tick(self) -> Reply | None:
        n = self._newest
        return n if n is not None and n.tick > self.last_tick else None

    def close(self) -> None:
        self._lean.destroy()
        self.executor.remove_node(self.node)
        self.executor.shutdown()



class LocalSim(Protocol):
    """What a link needs of a sim node in its own process (:class:`~forgeplus_sim.sim_node.SimNode`)."""

    @property
    def ticks(self) -> int: ...

    def adopt(self, world: World) -> World: ...


class SharedWorldLink:
    """The link to a sim node in this process: the control node's world is the sim node's
    (integrated here, no round trip), and the sim node publishes its topics after every tick."""

    def __init__(self, node: Node, sim: LocalSim) -> None:
        self.node, self.sim = node, sim
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)

    @property
    def last_tick(self) -> int:
        return self.sim.ticks

    def after_request(self, send: Callable[[], None]) -> None:
        send()  # no round trip to hide it behind

    def make_world(self, config: WorldConfig) -> World:
        from ..world import World

        return self.sim.adopt(World(config))

    def begin_episode(self) -> None:
        pass

    def end_episode(self) -> dict[str, Any]:
        return {}

    def wait_for_sim(self, timeout_s: float = 30.0) -> None:
        del timeout_s  # the sim is here

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.executor.shutdown()
