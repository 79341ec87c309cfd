"""The force signature: the recent wrist F/T and contact history as six numbers and a token.

FORGE-plus (section 3.1) hands the recovery selector ``{peak_axial_N, net_insert_mm,
axial_rising, lateral_bias, contact_persist_ms, slip_events}``, never images and never
the hidden breaking force. :meth:`SignatureEncoder.encode` raises
:class:`InvariantViolation` when anything it is given carries ``F_break`` (by name, at
any depth): the paper's runtime guard, kept on in every run, not only under test.
"""
from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .errors import InvariantViolation, LlmError

__all__ = ["SignalHistory", "ForceSignature", "EncoderParams", "SignatureEncoder", "assert_no_f_break"]

_F_BREAK_NAME = re.compile(r"f_?break|breaking", re.IGNORECASE)
_TOKEN_FIELD = re.compile(r"([a-z_]+)=(\S+)")


@dataclass(frozen=True)
class SignalHistory:
    """What the fast loop observed, oldest first, one row per control tick."""

    ft_force_n: np.ndarray  # (n, 3) compensated wrist force on the tool [N], world frame
    height_above_target_m: np.ndarray  # (n,) observed part height above its seat [m]
    grip_tilt_deg: np.ndarray  # (n,) observed tilt of the part axis from the tool axis [deg]
    ctrl_dt_s: float = 1.0 / 120.0


@dataclass(frozen=True)
class ForceSignature:
    """The paper's compact signature (field names as the paper spells them)."""

    peak_axial_N: float  # largest |F_z| over the window
    net_insert_mm: float  # descent of the part over the window (positive = deeper)
    axial_rising: bool  # axial force grew from the first half of the window to the second
    lateral_bias: str  # "none" or "<sign><axis> steady|intermittent", e.g. "+x steady"
    contact_persist_ms: float  # longest unbroken run of contact
    slip_events: int  # sudden changes of the part's tilt in the grip

    def as_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self)

    @classmethod
    def from_token(cls, token: str) -> ForceSignature:
        """Read a signature back from its :meth:`token` (missing fields read as zero/none)."""
        fields = dict(_TOKEN_FIELD.findall(token))

        def num(key: str, unit: str) -> float:
            try:
                return float(fields.get(key, "0").removesuffix(unit))
            except ValueError:
                return 0.0

        return cls(
            peak_axial_N=num("peak_axial", "N"),
            net_insert_mm=num("net_insert", "mm"),
            axial_rising=fields.get("axial") == "rising",
            lateral_bias=fields.get("lateral", "none").replace("_", " "),
            contact_persist_ms=num("contact_persist", "ms"),
            slip_events=int(num("slip_events", "")),
        )

    def token(self, failure: str = "") -> str:
        """One compact line of text, what the LLM reads."""
        head = f"{failure.upper()} " if failure else ""
        return (
            f"{head}peak_axial={self.peak_axial_N:.1f}N net_insert={self.net_insert_mm:.1f}mm "
            f"axial={'rising' if self.axial_rising else 'flat'} lateral={self.lateral_bias.replace(' ', '_')} "
            f"contact_persist={self.contact_persist_ms:.0f}ms slip_events={self.slip_events}"
        )


@dataclass(frozen=True)
class EncoderParams:
    """Thresholds. Forces [N], angles [deg]."""

    contact_n: float = 1.5  # |F| above this is contact (the detector's jam threshold)
    rising_margin_n: float = 0.2
    lateral_min_n: float = 0.5  # mean lateral force below this is no bias
    steady_fraction: float = 0.8  # share of contact ticks with the bias's sign for "steady"
    slip_jump_deg: float = 2.0  # a tilt change between two ticks above this is a slip event


def assert_no_f_break(value: object, path: str = "input") -> None:
    """Raise :class:`InvariantViolation` if ``value`` names F_break anywhere inside it."""
    if isinstance(value, Mapping):
        for key, inner in value.items():
            if isinstance(key, str) and _F_BREAK_NAME.search(key):
                raise InvariantViolation(f"F_break reached the signature encoder ({path}.{key})")
            assert_no_f_break(inner, f"{path}.{key}")
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        for f in dataclasses.fields(value):
            if _F_BREAK_NAME.search(f.name):
                raise InvariantViolation(f"F_break reached the signature encoder ({path}.{f.name})")
            assert_no_f_break(getattr(value, f.name), f"{path}.{f.name}")
    elif isinstance(value, (list, tuple)):
        for i, inner in enumerate(value):
            assert_no_f_break(inner, f"{path}[{i}]")
    elif hasattr(value, "__dict__") and not isinstance(value, (type, np.ndarray)):
        assert_no_f_break(vars(value), path)


class SignatureEncoder:
    """Turns a :class:`SignalHistory` into a :class:`ForceSignature`."""

    def __init__(self, params: EncoderParams | None = None) -> None:
        self.p = EncoderParams() if params is None else params

    def encode(self, history: SignalHistory, context: Mapping[str, object] | None = None) -> ForceSignature:
        """The signature of ``history``; ``context`` (task, failure kind...) is only checked."""
        assert_no_f_break(history, "history")
        if context is not None:
            assert_no_f_break(context, "context")
        f = np.asarray(history.ft_force_n, dtype=float).reshape(-1, 3)
        h = np.asarray(history.height_above_target_m, dtype=float).reshape(-1)
        tilt = np.asarray(history.grip_tilt_deg, dtype=float).reshape(-1)
        n = len(f)
        if len(h) != n or len(tilt) != n:
            raise LlmError(f"history rows disagree: {n} forces, {len(h)} heights, {len(tilt)} tilts")
        if not (math.isfinite(history.ctrl_dt_s) and history.ctrl_dt_s > 0):
            raise LlmError(f"ctrl_dt_s must be a positive time in s, got {history.ctrl_dt_s!r}")
        if n == 0:
            return ForceSignature(0.0, 0.0, False, "none", 0.0, 0)
        f = np.nan_to_num(f)
        axial = np.abs(f[:, 2])
        half = max(1, n // 2)
        rising = bool(n >= 2 and axial[half:].mean() > axial[:half].mean() + self.p.rising_margin_n)
        contact = np.linalg.norm(f, axis=1) > self.p.contact_n
        return ForceSignature(
            peak_axial_N=round(float(axial.max()), 2),
            net_insert_mm=round(float(h[0] - h[-1]) * 1000.0, 2),
            axial_rising=rising,
            lateral_bias=self._lateral_bias(f[:, :2], contact),
            contact_persist_ms=round(_longest_run(contact) * history.ctrl_dt_s * 1000.0, 1),
            slip_events=int(np.count_nonzero(np.abs(np.diff(tilt)) > self.p.slip_jump_deg)) if n >= 2 else 0,
        )

    def _lateral_bias(self, lateral: np.ndarray, contact: np.ndarray) -> str:
        rows = lateral[contact] if contact.any() else lateral
        mean = rows.mean(axis=0)
        axis = int(np.argmax(np.abs(mean)))
        if abs(mean[axis]) < self.p.lateral_min_n:
            return "none"
        sign = 1.0 if mean[axis] > 0 else -1.0
        same = float(np.mean(np.sign(rows[:, axis]) == sign))
        kind = "steady" if same >= self.p.steady_fraction else "intermittent"
        return f"{'+' if sign > 0 else '-'}{'xy'[axis]} {kind}"


def _longest_run(mask: np.ndarray) -> int:
    best = run = 0
    for v in mask:
        run = run + 1 if v else 0
        best = max(best, run)
    return best
