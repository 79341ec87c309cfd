"""CDR bytes of the per-tick messages, written directly from plain values.

Building a message object field by field and having rclpy serialize it costs the sim
and control nodes a sixth of a composed tick (py-spy, 15 Dec). These writers give the
same messages (plain little-endian CDR as Fast DDS sends a ROS 2 message: the 4-byte
encapsulation header, then each field aligned to its size from the start of the payload;
a float64 sequence is aligned to 8 after its count even when empty), which
``Publisher.publish`` sends as they are and a recorder writes as they are.
``tests/test_cdr.py`` checks each against ``rclpy.serialization`` for many values.
"""
from __future__ import annotations

import functools
import struct
from collections.abc import Sequence

__all__ = ["clamped_command", "clock", "contact_report", "contact_tick_and_peak", "joint_state", "pose_stamped",
           "stamp", "wrench_stamped"]

_ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR, little endian
_U32 = struct.Struct("<I")
_I32 = struct.Struct("<i")
_TIME = struct.Struct("<iI")
_D = struct.Struct("<d")


def stamp(time_s: float) -> tuple[int, int]:
    """A time [s] (the sim's) as a stamp's ``sec`` and ``nanosec``."""
    return int(time_s), int(round((time_s - int(time_s)) * 1e9)) % 1_000_000_000


def _pad(buf: bytearray, n: int) -> None:
    pad = -(len(buf) - 4) % n
    if pad:
        buf += b"\x00" * pad


def _string(buf: bytearray, s: str) -> None:
    data = s.encode()
    _pad(buf, 4)
    buf += _U32.pack(len(data) + 1)
    buf += data
    buf.append(0)


def _doubles(buf: bytearray, values: Sequence[float]) -> None:
    _pad(buf, 8)
    buf += struct.pack(f"<{len(values)}d", *values)


def _double_seq(buf: bytearray, values: Sequence[float]) -> None:
    _pad(buf, 4)
    buf += _U32.pack(len(values))
    _doubles(buf, values)


def _header(sec: int, nanosec: int, frame_id: str) -> bytearray:
    buf = bytearray(_ENCAPSULATION)
    buf += _TIME.pack(sec, nanosec)
    _string(buf, frame_id)
    return buf


def clock(sec: int, nanosec: int) -> bytes:
    """``rosgraph_msgs/Clock``."""
    return _ENCAPSULATION + _TIME.pack(sec, nanosec)


def wrench_stamped(sec: int, nanosec: int, frame_id: str, force: Sequence[float], torque: Sequence[float]) -> bytes:
    """``geometry_msgs/WrenchStamped``."""
    buf = _header(sec, nanosec, frame_id)
    _doubles(buf, (*force, *torque))
    return bytes(buf)


def pose_stamped(sec: int, nanosec: int, frame_id: str, position: Sequence[float], quat_wxyz: Sequence[float]) -> bytes:
    """``geometry_msgs/PoseStamped`` (the quaternion given w first, written x, y, z, w)."""
    buf = _header(sec, nanosec, frame_id)
    qw, qx, qy, qz = quat_wxyz
    _doubles(buf, (*position, qx, qy, qz, qw))
    return bytes(buf)


@functools.lru_cache(maxsize=16)
def _names_block(frame_id: str, names: tuple[str, ...]) -> bytes:
    """What follows the stamp of a JointState up to its positions: frame_id and names."""
    buf = _header(0, 0, frame_id)
    _pad(buf, 4)
    buf += _U32.pack(len(names))
    for name in names:
        _string(buf, name)
    return bytes(buf[12:])


def joint_state(sec: int, nanosec: int, frame_id: str, names: tuple[str, ...], position: Sequence[float],
                velocity: Sequence[float], effort: Sequence[float] = ()) -> bytes:
    """``sensor_msgs/JointState``."""
    buf = bytearray(_ENCAPSULATION)
    buf += _TIME.pack(sec, nanosec)
    buf += _names_block(frame_id, names)
    _double_seq(buf, position)
    _double_seq(buf, velocity)
    _double_seq(buf, effort)
    return bytes(buf)


def contact_report(sec: int, nanosec: int, frame_id: str, tick: int, peak_env_normal_n: float,
                   mean_env_normal_n: float, peak_single_env_normal_n: float, final_env_normal_n: float,
                   grip_normal_n: float, pads_touching: int, touching: Sequence[str], tool_env_normal_n: float) -> bytes:
    """``forgeplus_interfaces/ContactReport``."""
    buf = _header(sec, nanosec, frame_id)
    _pad(buf, 4)
    buf += _U32.pack(tick)
    _doubles(buf, (peak_env_normal_n, mean_env_normal_n, peak_single_env_normal_n, final_env_normal_n,
                   grip_normal_n))
    buf += _I32.pack(pads_touching)  # after five doubles: aligned
    buf += _U32.pack(len(touching))
    for name in touching:
        _string(buf, name)
    _doubles(buf, (tool_env_normal_n,))
    return bytes(buf)


def stamp_ns(data: bytes) -> int:
    """The time [ns] a stamped message's CDR bytes open with: a ``std_msgs/Header``'s stamp,
    or a ``rosgraph_msgs/Clock``'s time (both right after the encapsulation)."""
    sec, nanosec = _TIME.unpack_from(data, 4)
    return sec * 1_000_000_000 + nanosec


def contact_tick_and_peak(data: bytes) -> tuple[int, float]:
    """The ``tick`` and ``peak_env_normal_n`` of a ContactReport's CDR bytes."""
    (length,) = _U32.unpack_from(data, 12)  # encapsulation (4) and stamp (8): then frame_id
    at = 16 + length
    at += -(at - 4) % 4
    (tick,) = _U32.unpack_from(data, at)
    at += 4
    at += -(at - 4) % 8
    (peak,) = _D.unpack_from(data, at)
    return tick, peak


def clamped_command(sec: int, nanosec: int, frame_id: str, tick: int, joint_torque_nm: Sequence[float],
                    grip_closed: bool, grip_force_n: float, force_asked_n: Sequence[float],
                    force_applied_n: Sequence[float], f_max_n: float, saturated: bool, phase: str,
                    attempt: int) -> bytes:
    """``forgeplus_interfaces/ClampedCommand``."""
    buf = _header(sec, nanosec, frame_id)
    _pad(buf, 4)
    buf += _U32.pack(tick)
    _doubles(buf, joint_torque_nm)
    buf.append(1 if grip_closed else 0)
    _doubles(buf, (grip_force_n, *force_asked_n, *force_applied_n, f_max_n))
    buf.append(1 if saturated else 0)
    _string(buf, phase)
    _pad(buf, 4)
    buf += _U32.pack(attempt)
    return bytes(buf)
