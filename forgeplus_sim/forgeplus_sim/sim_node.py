"""``sim_node``: the MuJoCo world's physics as a ROS 2 node.

A thin node over :class:`~forgeplus_sim.server.PhysicsServer`. In ``lockstep`` (the
default) it steps one control tick whenever a ``PhysicsRequest`` arrives and answers
with a ``PhysicsReply``; in ``realtime`` it steps every control period of wall time with
the latest command (:mod:`.realtime`), each reply counting the missed deadlines. After
every tick it publishes the wrist wrench, the contact report, the joint states, the
part's pose and ``/clock`` (sim time). With ``recorders`` (default 0) > 0, it answers
no request before every one of those topics has matched that many subscriptions (the
evaluator's; the topics are transient-local, so a later match would still deliver the
first ticks, but as one burst). On its own (not composed), a tick's topics are
written at the tick and sent when nothing else waits: a request that comes meanwhile is
answered first (its round trip is the control loop's critical path; a DDS publish to
another process costs 0.2 ms here), so the topics of a tick may go out after the next
tick's answer, each topic still in tick order. Parameters: ``task``, ``gripper``,
``object_class`` (empty: the task's fragile class), ``flow``, ``disturbance``, ``clock``.

    .venv/bin/python -m forgeplus_sim.sim_node --ros-args -p task:=gear -p gripper:=franka_hand
"""
from __future__ import annotations

import sys
import time
from collections import deque
from typing import Literal

import numpy as np
from pydantic import Field
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from forgeplus_interfaces.msg import ContactReport as ContactReportMsg
from forgeplus_interfaces.msg import PhysicsReply, PhysicsRequest

from .errors import ForgeplusError
from .transport import cdr
from .transport.intra import IntraProcessBus, publish
from .transport.lean_spin import LeanSpin
from .config import CLOCKS, default_config
from .transport.lockstep import REPLY_TOPIC, REQUEST_TOPIC
from .transport.qos import LOCKSTEP_QOS, RECORDED_QOS
from .transport.lockstep_cdr import Request, physics_reply, read_physics_request
from .models.panda import JOINT_NAMES
from .transport.matching import wait_until
from .transport.names import CLOCK, CONTACT, JOINT_STATES, PART_POSE, WRENCH
from .transport.params import CellParameters, declare_parameters
from .transport.node_main import HighRate, OwnLoop, pause_gc, resume_gc, run_node
from .server import PhysicsServer
from .realtime import Command, RealtimeServer
from .sensing import ContactReport
from .world import World

__all__ = ["SimNode", "main"]

_SEND_MARGIN_S = 0.001  # real time: a queued topic is sent only this long or more before the next tick
_RECORDERS_WAIT_S = 30.0  # at most, for the recorders' subscriptions to match
_BACKLOG_MAX = 50  # lockstep: queued topics (ten ticks' worth) beyond which one is sent before a request


class SimParameters(CellParameters):
    """The sim node's parameters (their names, defaults and valid values)."""

    clock: Literal[CLOCKS] = "lockstep"  # type: ignore[valid-type]
    realtime_latency_ticks: int = Field(default=1, ge=0)  # real time: how many ticks old a command may be
    recorders: int = Field(default=0, ge=0)  # recorders to wait for before the first tick


class SimNode(Node, HighRate, OwnLoop):
    """``bus``: the intra-process bus of a composed process (topics to co-located nodes)."""

    def __init__(self, bus: IntraProcessBus | None = None) -> None:
        super().__init__("sim")
        self.bus = bus
        p = declare_parameters(self, SimParameters)
        config = default_config(p.task, p.gripper, p.object_class or None, flow=p.flow, disturbance=p.disturbance)
        self.server = PhysicsServer(config)
        self.world = self.server.world  # the world whose topics it publishes
        self._backlog: deque[tuple[Publisher, bytes]] = deque()  # ticks' topics not yet sent (not composed)
        self._recorders_to_wait_for = p.recorders  # 0 once they matched (the first request waits)
        latency = p.realtime_latency_ticks
        self.realtime = RealtimeServer(self.server, latency_ticks=latency) if p.clock == "realtime" else None
        self._last: tuple[int, bytes] | None = None  # the last reply's sequence number and bytes
        self._reply_pub = self.create_publisher(PhysicsReply, REPLY_TOPIC, LOCKSTEP_QOS)
        self.high_rate_subscriptions = [
            self.create_subscription(PhysicsRequest, REQUEST_TOPIC, self._on_request, LOCKSTEP_QOS, raw=True)]
        self.high_rate_batch_s = 0.0  # its own loop takes the requests (run)
        self._wrench = self.create_publisher(WrenchStamped, WRENCH, RECORDED_QOS)
        self._contact = self.create_publisher(ContactReportMsg, CONTACT, RECORDED_QOS)
        self._joints = self.create_publisher(JointState, JOINT_STATES, RECORDED_QOS)
        self._pose = self.create_publisher(PoseStamped, PART_POSE, RECORDED_QOS)
        self._clock = self.create_publisher(Clock, CLOCK, RECORDED_QOS)
        self.get_logger().info(f"sim up: {config.task} x {config.gripper} ({config.object_class}, {config.flow}), "
                               f"clock {p.clock}" + (f", commands up to {latency} tick(s) old"
                                                        if self.realtime is not None and latency else ""))

    @property
    def ticks(self) -> int:
        return self.server.ticks

    def adopt(self, world: World) -> World:
        """Publish ``world``'s topics after each of its ticks (a composed process: the
        control node steps this world itself)."""

        def on_tick(w: World) -> None:
            self.server.ticks += 1
            self.publish_tick(w.last_contact, self.server.ticks)

        self.world = world
        world.tick_observers.append(on_tick)
        return world

    def _wait_for_recorders(self, timeout_s: float = _RECORDERS_WAIT_S) -> None:
        """Block until every recorded topic has matched ``recorders`` subscriptions (once)."""
        n = self._recorders_to_wait_for
        topics = (self._clock, self._contact, self._wrench, self._joints, self._pose)
        if not wait_until(lambda: all(t.get_subscription_count() >= n for t in topics), timeout_s,
                          lambda: time.sleep(0.005)):  # the matches come on DDS's own threads
            missing = [t.topic_name for t in topics if t.get_subscription_count() < n]
            self.get_logger().warning(f"{', '.join(missing)} matched fewer than {n} subscription(s) "
                                      f"within {timeout_s:g} s: their first ticks may be missing from the bag")
        self._recorders_to_wait_for = 0

    def _on_request(self, data: bytes) -> None:
        if self._recorders_to_wait_for:
            self._wait_for_recorders()
        msg = read_physics_request(data)
        if self._last is not None and self._last[0] == msg.seq:
            self._reply_pub.publish(self._last[1])  # a repeated request: the same answer, no second step
            return
        if self.realtime is not None:
            self._on_realtime_request(msg)
            return
        pre, post, sensors, report = self.server.handle((msg.kind, msg.state, msg.substep, msg.substeps, msg.params))
        self._reply(msg.seq, pre, post, sensors, report)

    def _reply(self, seq: int, pre: np.ndarray, post: np.ndarray, sensors: np.ndarray, report: ContactReport | None,
               period_s: float = 0.0, step_s: float = 0.0) -> None:
        rt = self.realtime
        data = physics_reply(seq, pre, post, sensors, report, self.server.ticks,
                             *((rt.missed_deadlines, rt.overruns, rt.behind_s, rt.placements) if rt else (0, 0, 0.0, 0)),
                             period_s, step_s)
        self._reply_pub.publish(data)  # the control node goes on while the topics go out
        self._last = (seq, data)
        if report is not None:
            self.publish_tick(report, self.server.ticks)

    # ---- real time ----------------------------------------------------------------
    def _on_realtime_request(self, msg: Request) -> None:
        assert self.realtime is not None
        if msg.kind == "idle":
            was_running = self.realtime.running
            self.realtime.idle()
            self._reply(msg.seq, np.zeros(0), np.zeros(0), np.zeros(0), None)
            if was_running:  # the clock has stopped: now the garbage of the episode may go
                self.get_logger().info(f"real-time episode over: {resume_gc()} objects collected")
            return
        if not self.realtime.running:
            pause_gc()  # the clock starts with this command: no collection pauses a tick
        try:
            self.realtime.command(Command(msg.seq, msg.base_tick, msg.kind, msg.state, msg.params))
        except ValueError as err:
            self.get_logger().error(f"request {msg.seq} refused: {err}")

    def run(self, executor: Executor, lean: LeanSpin) -> None:
        """The node's loop: lockstep answers requests as they come; real time also steps
        each tick when its wall-clock deadline is due."""
        rt = self.realtime
        while self.context.ok():
            if rt is None or not rt.running:
                if self._backlog:
                    self._send_between(lean, force=len(self._backlog) > _BACKLOG_MAX)
                    continue
                lean.spin_once(executor)
                continue
            wait_s = rt.seconds_to_next()
            if self._backlog and wait_s > _SEND_MARGIN_S:  # (a tick's physics leaves ample time for them)
                self._send_between(lean)
                continue
            if wait_s > 0.0:
                if lean.wait(min(wait_s, 0.05)):
                    lean.take_ready()
                if wait_s > 0.002:  # services and timers only where they cannot delay a tick
                    lean.housekeep(executor)
                continue
            lean.take_ready()  # a command that came at the deadline still counts
            if not rt.running:  # ... and so does the episode's end (idle)
                continue
            t = rt.tick()
            self._reply(t.command.seq, t.pre, t.post, t.sensors, t.report, t.period_s, t.step_s)

    def publish_tick(self, report: ContactReport, tick: int) -> None:
        """The tick's topics: /clock, contact (``report`` as tick ``tick``), wrench, joints,
        pose; written as CDR directly (:mod:`.cdr`), no message objects. Composed: handed
        on at once; else queued for :meth:`run` to send between requests."""
        world, d = self.world, self.world.data
        sec, nsec = cdr.stamp(float(d.time))
        r = report
        force, torque = world.ft_external()
        topics = (
            (self._clock, cdr.clock(sec, nsec)),
            (self._contact, cdr.contact_report(
                sec, nsec, "", tick, r.peak_env_normal_n, r.mean_env_normal_n, r.peak_single_env_normal_n,
                r.final_env_normal_n, r.grip_normal_n, r.pads_touching, r.touching, r.tool_env_normal_n)),
            (self._wrench, cdr.wrench_stamped(sec, nsec, "world", force.tolist(), torque.tolist())),
            (self._joints, cdr.joint_state(sec, nsec, "", JOINT_NAMES, d.qpos[world.arm_qpos_adr].tolist(),
                                           d.qvel[world.arm_dof_adr].tolist())),
            (self._pose, cdr.pose_stamped(sec, nsec, "world", d.xpos[world.part_body_id].tolist(),
                                          d.xquat[world.part_body_id].tolist())))
        if self.bus is not None:
            for publisher, data in topics:
                publish(self.bus, publisher, data)
        else:
            self._backlog.extend(topics)

    def _send_between(self, lean: LeanSpin, force: bool = False) -> None:
        """A waiting request first; else (or ``force``) the next queued topic."""
        if force or not lean.take_ready():
            publisher, data = self._backlog.popleft()
            publisher.publish(data)


def main(argv: list[str] | None = None) -> int:
    return run_node(SimNode, argv, refused=(ForgeplusError,))


if __name__ == "__main__":
    sys.exit(main())
