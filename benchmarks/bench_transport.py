"""The hand-written transport against rclpy's own, per message and per tick, side by side.

    .venv/bin/python benchmarks/bench_transport.py

- **Serialization**: each per-tick message built as a message object and serialized by
  ``rclpy.serialization`` against the writers of ``forgeplus_sim.transport.cdr`` and
  ``lockstep_cdr`` (the same bytes: tests/test_cdr.py), and the lockstep reply read back
  (``deserialize_message`` and the arrays out of it, against ``read_physics_reply``).
- **Spin**: one subscription taking a stream of messages through
  ``SingleThreadedExecutor.spin_once`` against :class:`LeanSpin` on a node that has the
  usual parameter services, per message (DDS confined to shared memory, its own domain).

A tick of the split graph sends the sim's five topics, the control node's command and one
lockstep request and reply; the per-tick line adds those up.
"""
from __future__ import annotations

import os
import time
from collections.abc import Callable

import numpy as np

from forgeplus_bringup import confined_env, domain_id_for_run

os.environ.update(confined_env(domain_id_for_run()))  # before rclpy: DDS on this machine only

import rclpy  # noqa: E402
from geometry_msgs.msg import PoseStamped, WrenchStamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from forgeplus_interfaces.msg import ClampedCommand, ContactReport, PhysicsReply, PhysicsRequest  # noqa: E402
from forgeplus_sim import World, default_config  # noqa: E402
from forgeplus_sim.models.panda import JOINT_NAMES  # noqa: E402
from forgeplus_sim.physics import get_state  # noqa: E402
from forgeplus_sim.sensing import ContactReport as SimContactReport  # noqa: E402
from forgeplus_sim.transport import cdr, lockstep_cdr  # noqa: E402
from forgeplus_sim.transport.lean_spin import LeanSpin  # noqa: E402


def per_call_us(fn: Callable[[], object], n: int = 3000) -> float:
    for _ in range(200):
        fn()
    best = np.inf
    for _ in range(5):  # the best of 5 rounds: the machine's noise on top, not in
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return float(best * 1e6)


def serialization_rows() -> list[tuple[str, float, float]]:
    world = World(default_config("gear", "franka_hand"))
    state = get_state(world.model, world.data)
    sensors = world.data.sensordata.copy()
    q, v7, v3, quat = np.linspace(0, 1, 7), np.linspace(1, 2, 7).tolist(), [0.1, 0.2, 0.3], [1.0, 0.0, 0.0, 0.0]
    sec, nsec = 12, 345678
    report = SimContactReport(3.2, 2.1, 1.5, 2.0, 30.0, 2, ("shaft", "base"), 0.0)

    def clock_msg() -> bytes:
        m = Clock()
        m.clock.sec, m.clock.nanosec = sec, nsec
        return serialize_message(m)

    def wrench_msg() -> bytes:
        m = WrenchStamped()
        m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = sec, nsec, "world"
        m.wrench.force.x, m.wrench.force.y, m.wrench.force.z = v3
        m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z = v3
        return serialize_message(m)

    def pose_msg() -> bytes:
        m = PoseStamped()
        m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = sec, nsec, "world"
        m.pose.position.x, m.pose.position.y, m.pose.position.z = v3
        m.pose.orientation.w, m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z = quat
        return serialize_message(m)

    def joints_msg() -> bytes:
        m = JointState(name=list(JOINT_NAMES), position=q.tolist(), velocity=v7)
        m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
        return serialize_message(m)

    def contact_msg() -> bytes:
        m = ContactReport(tick=7, peak_env_normal_n=3.2, mean_env_normal_n=2.1, peak_single_env_normal_n=1.5,
                          final_env_normal_n=2.0, grip_normal_n=30.0, pads_touching=2, touching=["shaft", "base"],
                          tool_env_normal_n=0.0)
        m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
        return serialize_message(m)

    def command_msg() -> bytes:
        m = ClampedCommand(tick=7, joint_torque_nm=v7, grip_closed=True, grip_force_n=0.0, f_max_n=10.0,
                           saturated=False, phase="learned", attempt=0)
        m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
        m.force_asked_n.x, m.force_asked_n.y, m.force_asked_n.z = v3
        m.force_applied_n.x, m.force_applied_n.y, m.force_applied_n.z = v3
        return serialize_message(m)

    def request_msg() -> bytes:
        return serialize_message(PhysicsRequest(seq=9, base_tick=8, kind="hold", substep=0, substeps=8,
                                                state=state.tolist(), params=[]))

    def reply_msg() -> bytes:
        m = PhysicsReply(seq=9, pre_state=state.tolist(), post_state=state.tolist(), sensordata=sensors.tolist(),
                         tick_done=True)
        m.report.tick, m.report.peak_env_normal_n, m.report.touching = 7, 3.2, ["shaft", "base"]
        return serialize_message(m)

    reply_bytes = reply_msg()

    def reply_read_rclpy() -> object:
        m = deserialize_message(reply_bytes, PhysicsReply)
        return np.asarray(m.pre_state), np.asarray(m.post_state), np.asarray(m.sensordata), m.report.tick

    rows = [
        ("/clock", per_call_us(clock_msg), per_call_us(lambda: cdr.clock(sec, nsec))),
        ("wrench", per_call_us(wrench_msg), per_call_us(lambda: cdr.wrench_stamped(sec, nsec, "world", v3, v3))),
        ("part pose", per_call_us(pose_msg), per_call_us(lambda: cdr.pose_stamped(sec, nsec, "world", v3, quat))),
        ("joint states", per_call_us(joints_msg),
         per_call_us(lambda: cdr.joint_state(sec, nsec, "", JOINT_NAMES, q.tolist(), v7))),
        ("contact", per_call_us(contact_msg),
         per_call_us(lambda: cdr.contact_report(sec, nsec, "", 7, 3.2, 2.1, 1.5, 2.0, 30.0, 2, ("shaft", "base"), 0.0))),
        ("command", per_call_us(command_msg),
         per_call_us(lambda: cdr.clamped_command(sec, nsec, "", 7, v7, True, 0.0, v3, v3, 10.0, False, "learned", 0))),
        ("lockstep request", per_call_us(request_msg),
         per_call_us(lambda: lockstep_cdr.physics_request(9, 8, "hold", 0, 8, state, np.zeros(0)))),
        ("lockstep reply", per_call_us(reply_msg),
         per_call_us(lambda: lockstep_cdr.physics_reply(9, state, state, sensors, report, 7))),
        ("lockstep reply, read", per_call_us(reply_read_rclpy),
         per_call_us(lambda: lockstep_cdr.read_physics_reply(reply_bytes))),
    ]
    return rows


def spin_rows(n: int = 2000) -> list[tuple[str, float, float]]:
    """Per message through a subscription: the executor's spin_once against LeanSpin."""
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        pub_node = rclpy.create_node("bench_pub", context=context)
        sub_node = rclpy.create_node("bench_sub", context=context)
        got: list[int] = []
        sub = sub_node.create_subscription(Clock, "/bench/clock", lambda m: got.append(1), 10)
        pub = pub_node.create_publisher(Clock, "/bench/clock", 10)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(sub_node)
        deadline = time.monotonic() + 10.0
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        lean = LeanSpin(sub_node, [sub], housekeeping_s=0.02)
        msg = Clock()

        def through(spin: Callable[[], object]) -> float:
            got.clear()
            t0 = time.perf_counter()
            for _ in range(n):
                before = len(got)
                pub.publish(msg)
                while len(got) == before:
                    spin()
            return (time.perf_counter() - t0) / n * 1e6

        through(lambda: executor.spin_once(timeout_sec=0.05))  # warm up both paths
        through(lambda: lean.spin_once(executor, timeout_s=0.05))
        rclpy_us = min(through(lambda: executor.spin_once(timeout_sec=0.05)) for _ in range(3))
        lean_us = min(through(lambda: lean.spin_once(executor, timeout_s=0.05)) for _ in range(3))
        lean.destroy()
        executor.shutdown()
        return [("publish + take one message", rclpy_us, lean_us)]
    finally:
        rclpy.try_shutdown(context=context)


def main() -> None:
    rows = serialization_rows()
    print("serialization [us per message]     rclpy   forgeplus   ratio")
    for name, a, b in rows:
        print(f"  {name:<30} {a:8.1f} {b:10.1f} {a / b:7.1f}x")
    sent = [r for r in rows if r[0] != "lockstep reply, read"]
    tick_a, tick_b = sum(r[1] for r in sent) + rows[-1][1], sum(r[2] for r in sent) + rows[-1][2]
    print(f"  {'a split-graph tick (all of it)':<30} {tick_a:8.1f} {tick_b:10.1f} {tick_a / tick_b:7.1f}x")
    print("spin [us per message]               rclpy   LeanSpin   ratio")
    for name, a, b in spin_rows():
        print(f"  {name:<30} {a:8.1f} {b:10.1f} {a / b:7.1f}x")


if __name__ == "__main__":
    main()
