"""The per-tick messages' CDR writers give rclpy's messages, for many values: the same
length, and rclpy reads back the message that was meant (rclpy leaves its alignment
padding uninitialized, so the bytes may differ there)."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy")

from builtin_interfaces.msg import Time  # noqa: E402
from geometry_msgs.msg import PoseStamped, WrenchStamped  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from forgeplus_interfaces.msg import ClampedCommand, ContactReport  # noqa: E402
from forgeplus_sim import cdr  # noqa: E402

FRAMES = ("", "world", "ft", "a_frame_of_odd_length")


def _same(data: bytes, msg: object) -> bool:
    return (data[:4] == b"\x00\x01\x00\x00" and len(data) == len(serialize_message(msg))
            and deserialize_message(data, type(msg)) == msg)


@pytest.mark.parametrize("case", range(12))
def test_the_writers_give_rclpys_messages(case: int):
    rng = np.random.default_rng(case)
    sec, nsec = int(rng.integers(0, 2**31 - 1)), int(rng.integers(0, 10**9))
    frame = FRAMES[case % len(FRAMES)]
    v = rng.normal(0, 50, 40).tolist()
    stamp = Time(sec=sec, nanosec=nsec)

    assert _same(cdr.clock(sec, nsec), Clock(clock=stamp))

    w = WrenchStamped()
    w.header.stamp, w.header.frame_id = stamp, frame
    (w.wrench.force.x, w.wrench.force.y, w.wrench.force.z, w.wrench.torque.x, w.wrench.torque.y,
     w.wrench.torque.z) = v[:6]
    assert _same(cdr.wrench_stamped(sec, nsec, frame, v[0:3], v[3:6]), w)

    p = PoseStamped()
    p.header.stamp, p.header.frame_id = stamp, frame
    p.pose.position.x, p.pose.position.y, p.pose.position.z = v[6:9]
    p.pose.orientation.w, p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z = v[9:13]
    assert _same(cdr.pose_stamped(sec, nsec, frame, v[6:9], v[9:13]), p)

    n = case % 8
    names = tuple(f"joint{i}" * (1 + i % 3) for i in range(n))
    js = JointState(name=list(names), position=v[13:13 + n], velocity=v[20:20 + n])
    js.header.stamp, js.header.frame_id = stamp, frame
    assert _same(cdr.joint_state(sec, nsec, frame, names, v[13:13 + n], v[20:20 + n]), js)

    touching = ["gear_base", "table", "x"][: case % 4]
    c = ContactReport(tick=case * 1000 + 7, peak_env_normal_n=abs(v[27]), mean_env_normal_n=v[28],
                      peak_single_env_normal_n=v[29], final_env_normal_n=v[30], grip_normal_n=v[31],
                      pads_touching=case % 3 - 1, touching=touching, tool_env_normal_n=v[32])
    c.header.stamp, c.header.frame_id = stamp, frame
    data = cdr.contact_report(sec, nsec, frame, c.tick, c.peak_env_normal_n, c.mean_env_normal_n,
                              c.peak_single_env_normal_n, c.final_env_normal_n, c.grip_normal_n, c.pads_touching,
                              touching, c.tool_env_normal_n)
    assert _same(data, c)
    assert cdr.contact_tick_and_peak(data) == (c.tick, c.peak_env_normal_n)
    assert cdr.contact_tick_and_peak(serialize_message(c)) == (c.tick, c.peak_env_normal_n)

    phase = ("expert", "await_decision", "", "learned")[case % 4]
    m = ClampedCommand(tick=case + 3, joint_torque_nm=v[33:40], grip_closed=bool(case % 2), grip_force_n=v[0],
                       f_max_n=abs(v[1]), saturated=case % 3 == 0, phase=phase, attempt=case % 5)
    m.header.stamp, m.header.frame_id = stamp, frame
    m.force_asked_n.x, m.force_asked_n.y, m.force_asked_n.z = v[2:5]
    m.force_applied_n.x, m.force_applied_n.y, m.force_applied_n.z = v[5:8]
    assert _same(cdr.clamped_command(sec, nsec, frame, m.tick, v[33:40], m.grip_closed, m.grip_force_n, v[2:5],
                                     v[5:8], m.f_max_n, m.saturated, phase, m.attempt), m)
