"""The lockstep link over ROS 2: a world's physics stepped by the sim node.

:class:`RosPhysicsLink` is the control side of :class:`~forgeplus_sim.physics.RemotePhysics`:
it publishes a ``PhysicsRequest`` and waits for the ``PhysicsReply`` with the same
sequence number (one round trip per control tick; one per substep while staging's
joint drives run). :func:`report_to_msg` and :func:`report_from_msg` convert contact
reports both ways.
"""
from __future__ import annotations

import time
from typing import Any

import numpy as np
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from forgeplus_interfaces.msg import ContactReport as ContactReportMsg
from forgeplus_interfaces.msg import PhysicsReply, PhysicsRequest

from .sensing import ContactReport

__all__ = ["REQUEST_TOPIC", "REPLY_TOPIC", "LOCKSTEP_QOS", "RosPhysicsLink", "report_to_msg", "report_from_msg"]

REQUEST_TOPIC = "/forgeplus/sim/request"
REPLY_TOPIC = "/forgeplus/sim/reply"
_RESEND_S = 1.0
LOCKSTEP_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)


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


class RosPhysicsLink:
    """Request/answer over the lockstep topics, spinning ``node`` while it waits."""

    def __init__(self, node: Node, timeout_s: float = 10.0) -> None:
        self.node = node
        self.timeout_s = timeout_s
        self._pub = node.create_publisher(PhysicsRequest, REQUEST_TOPIC, LOCKSTEP_QOS)
        self._sub = node.create_subscription(PhysicsReply, REPLY_TOPIC, self._on_reply, LOCKSTEP_QOS)
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)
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

    def _on_reply(self, msg: PhysicsReply) -> None:
        if msg.seq == self._seq:
            self._reply = msg

    def __call__(self, request: tuple[Any, ...]) -> tuple[np.ndarray, np.ndarray, ContactReport | None]:
        kind, state, substep, substeps = request
        self._seq += 1
        self._reply = None
        msg = PhysicsRequest(seq=self._seq, kind=kind, substep=int(substep), substeps=int(substeps))
        msg.state = np.asarray(state, dtype=float).tolist()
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
            self.executor.spin_once(timeout_sec=0.01)
        r = self._reply
        report = report_from_msg(r.report) if r.tick_done else None
        if r.tick_done:
            self.last_tick = int(r.report.tick)
        return np.array(r.pre_state), np.array(r.post_state), report

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.executor.shutdown()
