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

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from forgeplus_interfaces.msg import ContactReport as ContactReportMsg
from forgeplus_interfaces.msg import PhysicsReply, PhysicsRequest

from .config import default_config
from .errors import ForgeplusError
from .lockstep import LOCKSTEP_QOS, REPLY_TOPIC, REQUEST_TOPIC, report_to_msg
from .models.panda import JOINT_NAMES
from .node_main import run_node
from .physics import PhysicsServer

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
        self.ticks = 0
        self._last: PhysicsReply | None = None
        self._reply_pub = self.create_publisher(PhysicsReply, REPLY_TOPIC, LOCKSTEP_QOS)
        self.create_subscription(PhysicsRequest, REQUEST_TOPIC, self._on_request, LOCKSTEP_QOS)
        self._wrench = self.create_publisher(WrenchStamped, "/forgeplus/wrench", 10)
        self._contact = self.create_publisher(ContactReportMsg, "/forgeplus/contact", 10)
        self._joints = self.create_publisher(JointState, "/forgeplus/joint_states", 10)
        self._pose = self.create_publisher(PoseStamped, "/forgeplus/part_pose", 10)
        self._clock = self.create_publisher(Clock, "/clock", 10)
        self.get_logger().info(f"sim up: {config.task} x {config.gripper} ({config.object_class}, {config.flow})")

    def _on_request(self, msg: PhysicsRequest) -> None:
        if self._last is not None and self._last.seq == msg.seq:
            self._reply_pub.publish(self._last)  # a repeated request: the same answer, no second step
            return
        pre, post, report = self.server.handle((msg.kind, msg.state, msg.substep, msg.substeps))
        reply = PhysicsReply(seq=msg.seq, tick_done=report is not None)
        reply.pre_state = pre.tolist()
        reply.post_state = post.tolist()
        if report is not None:
            report_to_msg(report, reply.report)
            self.ticks += 1
            reply.report.tick = self.ticks
        self._reply_pub.publish(reply)
        self._last = reply
        if report is not None:
            self._publish_tick(reply.report)

    def _publish_tick(self, contact: ContactReportMsg) -> None:
        world = self.server.world
        d = world.data
        t = float(d.time)
        stamp = Time(sec=int(t), nanosec=int(round((t - int(t)) * 1e9)) % 1_000_000_000)
        self._clock.publish(Clock(clock=stamp))
        contact.header.stamp = stamp
        self._contact.publish(contact)
        force, torque = world.ft_external()
        w = WrenchStamped()
        w.header.stamp, w.header.frame_id = stamp, "world"
        w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = (float(v) for v in force)
        w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z = (float(v) for v in torque)
        self._wrench.publish(w)
        js = JointState(name=list(JOINT_NAMES))
        js.header.stamp = stamp
        js.position = [float(v) for v in d.qpos[world.arm_qpos_adr]]
        js.velocity = [float(v) for v in d.qvel[world.arm_dof_adr]]
        self._joints.publish(js)
        pose = PoseStamped()
        pose.header.stamp, pose.header.frame_id = stamp, "world"
        x, y, z = (float(v) for v in d.xpos[world.part_body_id])
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = x, y, z
        qw, qx, qy, qz = (float(v) for v in d.xquat[world.part_body_id])
        pose.pose.orientation.w, pose.pose.orientation.x, pose.pose.orientation.y, pose.pose.orientation.z = qw, qx, qy, qz
        self._pose.publish(pose)


def main(argv: list[str] | None = None) -> int:
    return run_node(SimNode, argv, refused=(ForgeplusError,))


if __name__ == "__main__":
    sys.exit(main())
