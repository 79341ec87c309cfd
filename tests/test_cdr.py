"""The per-tick messages' CDR writers give rclpy's messages, for many values: the same
length, and rclpy reads back the message that was meant; the lockstep messages' readers
read rclpy's bytes and ours alike (rclpy leaves its alignment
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

from forgeplus_interfaces.msg import ClampedCommand, ContactReport, PhysicsReply, PhysicsRequest  # noqa: E402
from forgeplus_sim.transport import cdr, lockstep_cdr  # noqa: E402
from forgeplus_sim.sensing import ContactReport as SimContactReport  # noqa: E402

FRAMES = ("", "world", "ft", "a_frame_of_odd_length")


def _reads_as(data: bytes, msg: object) -> bool:
    """rclpy reads ``data`` back as ``msg`` (its own bytes may be longer: it sizes an empty
    float64 sequence as if aligned to 8, writes it unaligned, and leaves the rest over)."""
    return data[:4] == b"\x00\x01\x00\x00" and deserialize_message(data, type(msg)) == msg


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


def _report(rng: np.random.Generator, case: int) -> SimContactReport:
    v = rng.normal(0, 30, 6)
    return SimContactReport(abs(float(v[0])), float(v[1]), float(v[2]), float(v[3]), float(v[4]), case % 3 - 1,
                            tuple(["gear_base", "table", "x"][: case % 4]), float(v[5]))


@pytest.mark.parametrize("case", range(12))
def test_the_lockstep_messages_read_and_write_as_rclpy_does(case: int):
    rng = np.random.default_rng(100 + case)
    n = (0, 1, 7, 32, 33)[case % 5]
    state, params = rng.normal(0, 5, n), rng.normal(0, 1, case % 3 * 4)
    kind = ("hold", "drive", "substep", "idle")[case % 4]
    seq, base = int(rng.integers(0, 2**63)), int(rng.integers(0, 2**40))
    req = PhysicsRequest(seq=seq, base_tick=base, kind=kind, substep=case % 8, substeps=8,
                         state=state.tolist(), params=params.tolist())
    data = lockstep_cdr.physics_request(seq, base, kind, case % 8, 8, state, params)
    assert _reads_as(data, req)
    back = lockstep_cdr.read_physics_request(serialize_message(req))
    assert (back.seq, back.base_tick, back.kind, back.substep, back.substeps) == (seq, base, kind, case % 8, 8)
    assert np.array_equal(back.state, state) and np.array_equal(back.params, params)

    pre, post, sensors = rng.normal(0, 5, n), rng.normal(0, 5, n), rng.normal(0, 5, 10 + case)
    done = case % 4 != 3
    report = _report(rng, case) if done else None
    tick, missed, overruns, placements = case * 977, case * 3, case % 5, case % 2 * 15
    behind_s, period_s, step_s = float(rng.random()), float(rng.random()), float(rng.random())
    msg = PhysicsReply(seq=seq, pre_state=pre.tolist(), post_state=post.tolist(), sensordata=sensors.tolist(),
                       tick_done=done, missed_deadlines=missed, overruns=overruns, behind_s=behind_s,
                       placements=placements, period_s=period_s, step_s=step_s)
    if report is not None:
        for field in ("peak_env_normal_n", "mean_env_normal_n", "peak_single_env_normal_n", "final_env_normal_n",
                      "grip_normal_n", "pads_touching", "tool_env_normal_n"):
            setattr(msg.report, field, getattr(report, field))
        msg.report.touching, msg.report.tick = list(report.touching), tick
    data = lockstep_cdr.physics_reply(seq, pre, post, sensors, report, tick, missed, overruns, behind_s, placements,
                                      period_s, step_s)
    assert _reads_as(data, msg)
    for wire in (data, serialize_message(msg)):
        r = lockstep_cdr.read_physics_reply(wire)
        assert (r.seq, r.tick_done, r.report, r.tick if done else 0) == (seq, done, report, tick if done else 0)
        assert (r.missed_deadlines, r.overruns, r.behind_s, r.placements, r.period_s, r.step_s) == (
            missed, overruns, behind_s, placements, period_s, step_s)
        assert all(np.array_equal(a, b) for a, b in ((r.pre_state, pre), (r.post_state, post), (r.sensordata, sensors)))
    with pytest.raises(ValueError, match="not little-endian CDR"):
        lockstep_cdr.read_physics_reply(b"\x00\x00\x00\x00" + data[4:])
