"""``sim_node``: the MuJoCo world's physics as a ROS 2 node (lockstep with the control node).

A thin node over :class:`~forgeplus_sim.physics.PhysicsServer`: it steps one control
tick (or one substep) whenever a ``PhysicsRequest`` arrives and answers with a
``PhysicsReply``; after every tick it publishes the wrist wrench, the contact report,
the joint states, the part's pose and ``/clock`` (sim time). Parameters: ``task``,
``gripper``, ``object_class`` (empty: the task's fragile class), ``flow``, ``disturbance``.

    .venv/bin/python -m forgeplus_sim.sim_node --ros-args -p task:=gear -p gripper:=franka_hand
"""
from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from forgeplus_interfaces.msg import ContactReport as ContactReportMsg
from forgeplus_interfaces.msg import PhysicsReply, PhysicsRequest

from .config import default_config
from .errors import ForgeplusError
from .lockstep import LOCKSTEP_QOS, REPLY_TOPIC, REQUEST_TOPIC, doubles, report_to_msg
from .models.panda import JOINT_NAMES
from .node_main import run_node
from .physics import PhysicsServer
from .sensing import ContactReport
from .world import World

__all__ = ["SimNode", "main"]


class SimNode(Node):
    def __init__(self) -> None:
        super().__init__("sim")
        p = {name: str(self.declare_parameter(name, default).value) for name, default in (
            ("task", "gear"), ("gripper", "franka_hand"), ("object_class", ""), ("flow", "pinned"),
            ("disturbance", "none"))}
        config = default_config(p["task"], p["gripper"], p["object_class"] or None, flow=p["flow"],
                                disturbance=p["disturbance"])
        self.server = PhysicsServer(config)
        self.world = self.server.world  # the world whose topics it publishes
        self.ticks = 0
        self._last: PhysicsReply | None = None
        self._reply_pub = self.create_publisher(PhysicsReply, REPLY_TOPIC, LOCKSTEP_QOS)
        self.high_rate_subscriptions = [
            self.create_subscription(PhysicsRequest, REQUEST_TOPIC, self._on_request, LOCKSTEP_QOS)]
        self._wrench = self.create_publisher(WrenchStamped, "/forgeplus/wrench", 10)
        self._contact = self.create_publisher(ContactReportMsg, "/forgeplus/contact", 10)
        self._joints = self.create_publisher(JointState, "/forgeplus/joint_states", 10)
        self._pose = self.create_publisher(PoseStamped, "/forgeplus/part_pose", 10)
        self._clock = self.create_publisher(Clock, "/clock", 10)
        self._msgs = _TickMessages()
        self.get_logger().info(f"sim up: {config.task} x {config.gripper} ({config.object_class}, {config.flow})")

    def adopt(self, world: World, after_tick: Callable[[], None]) -> World:
        """Publish ``world``'s topics after each of its ticks, then call ``after_tick``
        (a composed process: the control node steps this world itself)."""

        def on_tick(w: World) -> None:
            self.ticks += 1
            msg = report_to_msg(w.last_contact)
            msg.tick = self.ticks
            self.publish_tick(msg)
            after_tick()

        self.world = world
        world.tick_observers.append(on_tick)
        return world

    def serve(self, request: tuple[Any, ...]) -> tuple[np.ndarray, np.ndarray, ContactReport | None]:
        """One lockstep request (see :meth:`PhysicsServer.handle`); counts the ticks."""
        pre, post, report = self.server.handle(request)
        if report is not None:
            self.ticks += 1
        return pre, post, report

    def _on_request(self, msg: PhysicsRequest) -> None:
        if self._last is not None and self._last.seq == msg.seq:
            self._reply_pub.publish(self._last)  # a repeated request: the same answer, no second step
            return
        pre, post, report = self.serve((msg.kind, np.frombuffer(msg.state), msg.substep, msg.substeps,
                                        np.frombuffer(msg.params)))
        reply = PhysicsReply(seq=msg.seq, tick_done=report is not None)
        reply.pre_state = doubles(pre)
        reply.post_state = doubles(post)
        if report is not None:
            report_to_msg(report, reply.report)
            reply.report.tick = self.ticks
        self._reply_pub.publish(reply)  # the control node goes on while the topics go out
        self._last = reply
        if report is not None:
            self.publish_tick(reply.report)

    def publish_tick(self, contact: ContactReportMsg) -> None:
        """The tick's topics: /clock, contact (``contact``, its tick set), wrench, joints, pose.

        The messages are built once and refilled (publishing serializes them at once)."""
        world, d, m = self.world, self.world.data, self._msgs
        t = float(d.time)
        stamp = Time(sec=int(t), nanosec=int(round((t - int(t)) * 1e9)) % 1_000_000_000)
        m.clock.clock = stamp
        self._clock.publish(m.clock)
        contact.header.stamp = stamp
        self._contact.publish(contact)
        force, torque = world.ft_external()
        w = m.wrench
        w.header.stamp = stamp
        f, tq = w.wrench.force, w.wrench.torque
        f.x, f.y, f.z = force.tolist()
        tq.x, tq.y, tq.z = torque.tolist()
        self._wrench.publish(w)
        js = m.joints
        js.header.stamp = stamp
        js.position = doubles(d.qpos[world.arm_qpos_adr])
        js.velocity = doubles(d.qvel[world.arm_dof_adr])
        self._joints.publish(js)
        pose = m.pose
        pose.header.stamp = stamp
        p, q = pose.pose.position, pose.pose.orientation
        p.x, p.y, p.z = d.xpos[world.part_body_id].tolist()
        q.w, q.x, q.y, q.z = d.xquat[world.part_body_id].tolist()
        self._pose.publish(pose)


class _TickMessages:
    """The per-tick messages of the sim node, built once."""

    def __init__(self) -> None:
        self.clock = Clock()
        self.wrench = WrenchStamped()
        self.wrench.header.frame_id = "world"
        self.joints = JointState(name=list(JOINT_NAMES))
        self.pose = PoseStamped()
        self.pose.header.frame_id = "world"

def main(argv: list[str] | None = None) -> int:
    return run_node(SimNode, argv, refused=(ForgeplusError,))


if __name__ == "__main__":
    sys.exit(main())
