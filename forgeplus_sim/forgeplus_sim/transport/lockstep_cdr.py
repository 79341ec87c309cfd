"""The lockstep round trip's messages as CDR bytes, written and read without message objects.

``PhysicsRequest`` (control -> sim) and ``PhysicsReply`` (sim -> control) carry the
integration states of every tick: rclpy builds, serializes and deserializes them in
20-70 us each here, four times on each tick's critical path. These functions write the
same bytes from arrays and read them into arrays (``numpy.frombuffer``), the layout of
:mod:`.cdr`. The field order is the one of the ``.msg`` files in
``forgeplus_interfaces``; ``tests/test_cdr.py`` checks both directions against rclpy.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from .cdr import _D, _ENCAPSULATION, _U32, _pad, _string
from ..sensing import ContactReport

__all__ = ["Reply", "Request", "physics_reply", "physics_request", "read_physics_reply", "read_physics_request"]

_QQ = struct.Struct("<QQ")
_Q = struct.Struct("<Q")
_II = struct.Struct("<II")  # two uint32: substep and substeps; a stamp; missed_deadlines and overruns
_REPORT_DOUBLES = struct.Struct("<5d")
_PADS_AND_COUNT = struct.Struct("<iI")  # pads_touching, then the count of touching
_DD = struct.Struct("<dd")  # period_s, step_s


@dataclass(frozen=True)
class Request:
    seq: int
    base_tick: int
    kind: str
    substep: int
    substeps: int
    state: np.ndarray
    params: np.ndarray


@dataclass(frozen=True)
class Reply:
    seq: int
    pre_state: np.ndarray
    post_state: np.ndarray
    sensordata: np.ndarray
    tick_done: bool
    report: ContactReport | None  # None unless tick_done
    tick: int  # the report's tick: the sim's number of the tick
    missed_deadlines: int
    overruns: int
    behind_s: float
    placements: int
    period_s: float
    step_s: float


def _array(buf: bytearray, values: np.ndarray) -> None:
    """A float64[] field: its count, then the values aligned to 8 (no alignment when empty,
    as Fast CDR writes it)."""
    a = np.ascontiguousarray(values, dtype="<f8")
    _pad(buf, 4)
    buf += _U32.pack(a.size)
    if a.size:
        _pad(buf, 8)
        buf += a.tobytes()


def physics_request(seq: int, base_tick: int, kind: str, substep: int, substeps: int, state: np.ndarray,
                    params: np.ndarray) -> bytes:
    buf = bytearray(_ENCAPSULATION)
    buf += _QQ.pack(seq, base_tick)
    _string(buf, kind)
    _pad(buf, 4)
    buf += _II.pack(substep, substeps)
    _array(buf, state)
    _array(buf, params)
    return bytes(buf)


def physics_reply(seq: int, pre: np.ndarray, post: np.ndarray, sensors: np.ndarray, report: ContactReport | None,
                  tick: int, missed_deadlines: int = 0, overruns: int = 0, behind_s: float = 0.0,
                  placements: int = 0, period_s: float = 0.0, step_s: float = 0.0) -> bytes:
    """A reply; a ``report`` of None (mid-tick, or an idle acknowledgement) is sent as
    ``tick_done`` false with an empty report."""
    buf = bytearray(_ENCAPSULATION)
    buf += _Q.pack(seq)
    _array(buf, pre)
    _array(buf, post)
    _array(buf, sensors)
    buf.append(report is not None)
    _pad(buf, 4)
    buf += _II.pack(0, 0)  # the report's header stamp (unused in the round trip)
    _string(buf, "")
    _pad(buf, 4)
    buf += _U32.pack(tick if report is not None else 0)
    r = report
    _pad(buf, 8)
    if r is None:
        buf += _REPORT_DOUBLES.pack(0.0, 0.0, 0.0, 0.0, 0.0)
        buf += _PADS_AND_COUNT.pack(0, 0)
        _pad(buf, 8)
        buf += _D.pack(0.0)
    else:
        buf += _REPORT_DOUBLES.pack(r.peak_env_normal_n, r.mean_env_normal_n, r.peak_single_env_normal_n,
                                    r.final_env_normal_n, r.grip_normal_n)
        buf += _PADS_AND_COUNT.pack(r.pads_touching, len(r.touching))
        for name in r.touching:
            _string(buf, name)
        _pad(buf, 8)
        buf += _D.pack(r.tool_env_normal_n)
    buf += _II.pack(missed_deadlines, overruns)
    _pad(buf, 8)
    buf += _D.pack(behind_s)
    buf += _U32.pack(placements)
    _pad(buf, 8)
    buf += _DD.pack(period_s, step_s)
    return bytes(buf)


class _Reader:
    """Reads CDR fields in order from ``data`` (alignment from the end of the encapsulation)."""

    def __init__(self, data: bytes) -> None:
        if data[:2] != b"\x00\x01":
            raise ValueError(f"not little-endian CDR (encapsulation {data[:4].hex()})")
        self.data, self.at = data, 4

    def _align(self, n: int) -> None:
        self.at += -(self.at - 4) % n

    def unpack(self, s: struct.Struct, align: int) -> tuple:
        self._align(align)
        values = s.unpack_from(self.data, self.at)
        self.at += s.size
        return values

    def u32(self) -> int:
        return self.unpack(_U32, 4)[0]

    def f64(self) -> float:
        return self.unpack(_D, 8)[0]

    def string(self) -> str:
        n = self.u32()
        s = self.data[self.at:self.at + n - 1].decode()
        self.at += n
        return s

    def array(self) -> np.ndarray:
        n = self.u32()
        if not n:
            return np.zeros(0)
        self._align(8)
        a = np.frombuffer(self.data, dtype="<f8", count=n, offset=self.at).copy()
        self.at += 8 * n
        return a

    def boolean(self) -> bool:
        b = self.data[self.at]
        self.at += 1
        return bool(b)


def read_physics_request(data: bytes) -> Request:
    r = _Reader(data)
    seq, base_tick = r.unpack(_QQ, 8)
    kind = r.string()
    substep, substeps = r.unpack(_II, 4)
    return Request(seq, base_tick, kind, substep, substeps, r.array(), r.array())


def read_physics_reply(data: bytes) -> Reply:
    r = _Reader(data)
    (seq,) = r.unpack(_Q, 8)
    pre, post, sensors = r.array(), r.array(), r.array()
    done = r.boolean()
    r.unpack(_II, 4)  # the report's stamp
    r.string()  # its frame_id
    tick = r.u32()
    peak, mean, single, final, grip = r.unpack(_REPORT_DOUBLES, 8)
    pads, n = r.unpack(_PADS_AND_COUNT, 4)
    touching = tuple(r.string() for _ in range(n))
    tool = r.f64()
    report = ContactReport(peak, mean, single, final, grip, pads, touching, tool) if done else None
    missed, overruns = r.unpack(_II, 4)
    behind_s = r.f64()
    placements = r.u32()
    period_s, step_s = r.unpack(_DD, 8)
    return Reply(seq, pre, post, sensors, done, report, tick, missed, overruns, behind_s, placements, period_s, step_s)
