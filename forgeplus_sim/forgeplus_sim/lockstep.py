"""The lockstep link: a world's physics stepped by the sim node.

:class:`RosPhysicsLink` is the control side of :class:`~forgeplus_sim.physics.RemotePhysics`
over ROS 2: it publishes a ``PhysicsRequest`` and waits for the ``PhysicsReply`` with the
same sequence number (one round trip per control tick). :class:`SharedWorldLink` is the
link when the sim node lives in the control node's process (composed): one world, shared
by the two nodes as composed C++ nodes share memory, the sim node publishing its topics
after every tick. :func:`report_to_msg` and :func:`report_from_msg` convert
contact reports both ways.
"""
from __future__ import annotations

import array
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from forgeplus_interfaces.msg import ContactReport as ContactReportMsg
from forgeplus_interfaces.msg import PhysicsReply, PhysicsRequest

from .lean_spin import LeanSpin
from .sensing import ContactReport

if TYPE_CHECKING:
    from .config import WorldConfig
    from .sim_node import SimNode
    from .world import World

__all__ = ["REQUEST_TOPIC", "REPLY_TOPIC", "LOCKSTEP_QOS", "PhysicsLink", "RosPhysicsLink", "SharedWorldLink",
           "doubles", "report_to_msg", "report_from_msg"]

REQUEST_TOPIC = "/forgeplus/sim/request"
REPLY_TOPIC = "/forgeplus/sim/reply"
_RESEND_S = 1.0
LOCKSTEP_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)


def doubles(values: np.ndarray) -> array.array:
    """A float64[] field's value from an array, without a Python list in between."""
    return array.array("d", np.ascontiguousarray(values, dtype=float).tobytes())


def report_to_msg(report: ContactReport, msg: ContactReportMsg | None = None) -> ContactReportMsg:
    out = ContactReportMsg() if msg is None else msg
    out.peak_env_normal_n = report.peak_env_normal_n
    out.mean_env_normal_n = report.mean_env_normal_n
    out.peak_single_env_normal_n = report.peak_single_env_normal_n
    out.final_env_normal_n = report.final_env_normal_n
    out.grip_normal_n = report.grip_normal_n
    out.pads_touching = report.pads_touching
    out.touching = list(report.touching)
    out.tool_env_normal_n = report.tool_env_normal_n
    return out


def report_from_msg(msg: ContactReportMsg) -> ContactReport:
    return ContactReport(msg.peak_env_normal_n, msg.mean_env_normal_n, msg.peak_single_env_normal_n,
                         msg.final_env_normal_n, msg.grip_normal_n, int(msg.pads_touching), tuple(msg.touching),
                         msg.tool_env_normal_n)


class PhysicsLink(Protocol):
    """What the control node needs of a link: a world for each episode whose physics the
    sim node runs, the sim's last tick number, and an executor over the control node's
    I/O node (for its service clients)."""

    executor: SingleThreadedExecutor

    @property
    def last_tick(self) -> int: ...

    def make_world(self, config: WorldConfig) -> World: ...

    def wait_for_sim(self, timeout_s: float = 30.0) -> None: ...

    def close(self) -> None: ...


class RosPhysicsLink:
    """Request/answer over the lockstep topics, spinning ``node`` while it waits."""

    def __init__(self, node: Node, timeout_s: float = 10.0) -> None:
        self.node = node
        self.timeout_s = timeout_s
        self._pub = node.create_publisher(PhysicsRequest, REQUEST_TOPIC, LOCKSTEP_QOS)
        self._sub = node.create_subscription(PhysicsReply, REPLY_TOPIC, self._on_reply, LOCKSTEP_QOS)
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)
        self._lean = LeanSpin(node, [self._sub])
        self._seq = time.time_ns()  # unique per link: the sim caches its last answer by sequence number
        self._reply: PhysicsReply | None = None
        self.last_tick = 0  # the sim's number of the last completed tick

    def wait_for_sim(self, timeout_s: float = 30.0) -> None:
        """Block until the sim node is subscribed and its answers reach us."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self._pub.get_subscription_count() > 0 and self._sub.get_publisher_count() > 0:
                return
            self.executor.spin_once(timeout_sec=0.05)
        raise TimeoutError(f"no sim node on {REQUEST_TOPIC} within {timeout_s:g} s")

    def make_world(self, config: WorldConfig) -> World:
        """A mirror world whose every tick is stepped by the sim node."""
        from .physics import RemotePhysics
        from .world import World

        return World(config, physics=RemotePhysics(self))

    def _on_reply(self, msg: PhysicsReply) -> None:
        if msg.seq == self._seq:
            self._reply = msg

    def __call__(self, request: tuple[Any, ...]) -> tuple[np.ndarray, np.ndarray, ContactReport | None]:
        kind, state, substep, substeps, params = request
        self._seq += 1
        self._reply = None
        msg = PhysicsRequest(seq=self._seq, kind=kind, substep=int(substep), substeps=int(substeps))
        msg.state = doubles(state)
        msg.params = doubles(params)
        self._pub.publish(msg)
        start = time.monotonic()
        resend = start + _RESEND_S
        while self._reply is None:
            now = time.monotonic()
            if now > start + self.timeout_s:
                raise TimeoutError(f"the sim node did not answer step {self._seq} within {self.timeout_s:g} s")
            if now > resend:  # a request published before DDS matched the sim's reader is lost
                self._pub.publish(msg)  # the sim answers a repeated sequence number from its cache
                resend = now + _RESEND_S
            self._lean.spin_once(self.executor, timeout_s=0.01)
        r = self._reply
        report = report_from_msg(r.report) if r.tick_done else None
        if r.tick_done:
            self.last_tick = int(r.report.tick)
        return np.frombuffer(r.pre_state).copy(), np.frombuffer(r.post_state).copy(), report

    def close(self) -> None:
        self._lean.destroy()
        self.executor.remove_node(self.node)
        self.executor.shutdown()



class SharedWorldLink:
    """The link to a sim node in this process: the control node's world is the sim node's
    (integrated here, no round trip), and the sim node publishes its topics after every
    tick, then ``after_tick`` runs (the composed evaluator takes them)."""

    def __init__(self, node: Node, sim: SimNode, after_tick: Callable[[], None] = lambda: None) -> None:
        self.node, self.sim, self.after_tick = node, sim, after_tick
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)

    @property
    def last_tick(self) -> int:
        return self.sim.ticks

    def make_world(self, config: WorldConfig) -> World:
        from .world import World

        return self.sim.adopt(World(config), self.after_tick)

    def wait_for_sim(self, timeout_s: float = 30.0) -> None:
        del timeout_s  # the sim is here

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.executor.shutdown()
