"""ForceClamp: the force authority of the fast loop.

Every commanded wrench is saturated to the episode's ``F_max`` (optionally per axis)
and then to the fixed 120 N global cap, before every physics step, whatever the input:
huge values, NaN and inf included. ``F_max`` is fixed when the clamp is built and
cannot change afterwards (recovery never raises it). The clamp bounds the *command*;
the contact overshoot above ``F_max`` is measured, not hidden (clamp fidelity).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import ControlError

__all__ = ["GLOBAL_CAP_N", "ClampStats", "ForceClamp"]

GLOBAL_CAP_N = 120.0  # the fixed hard cap behind every budget [N]


@dataclass
class ClampStats:
    """What the clamp did over an episode. Forces [N]."""

    commands: int = 0
    saturations: int = 0  # commands whose force had to be reduced
    non_finite: int = 0  # commands with NaN/inf, replaced by zero force
    peak_command_n: float = 0.0  # largest force actually passed on
    peak_overshoot_n: float = 0.0  # largest measured contact force above F_max
    overshoot_ticks: int = 0
    saturation_log: list[tuple[int, float, float]] = field(default_factory=list)  # (tick, asked, applied)


class ForceClamp:
    """Saturates force commands to ``f_max_n`` and the 120 N global cap.

    ``f_max_n`` is the episode budget [N]; ``per_axis_n`` an optional (3,) per-axis
    budget in the world frame. Both are validated and copied at construction and are
    read-only afterwards.
    """

    __slots__ = ("_f_max", "_per_axis", "_per_axis_f", "stats", "_tick", "_log_limit")

    def __init__(self, f_max_n: float, per_axis_n: np.ndarray | None = None, *, log_limit: int = 1000) -> None:
        if not isinstance(f_max_n, (int, float)) or not math.isfinite(f_max_n) or f_max_n <= 0:
            raise ControlError(f"F_max must be a finite positive force in N, got {f_max_n!r}")
        self._f_max = min(float(f_max_n), GLOBAL_CAP_N)
        if per_axis_n is not None:
            axes = np.asarray(per_axis_n, dtype=float).copy()
            if axes.shape != (3,) or not np.all(np.isfinite(axes)) or np.any(axes <= 0):
                raise ControlError(f"per-axis F_max must be 3 finite positive forces in N, got {per_axis_n!r}")
            self._per_axis: np.ndarray | None = np.minimum(axes, self._f_max)
            self._per_axis.setflags(write=False)
            self._per_axis_f: tuple[float, ...] = tuple(float(v) for v in self._per_axis)
        else:
            self._per_axis = None
            self._per_axis_f = ()
        self.stats = ClampStats()
        self._tick = 0
        self._log_limit = log_limit

    @property
    def f_max_n(self) -> float:
        """The episode budget [N] (already capped at 120 N). Read-only."""
        return self._f_max

    @property
    def per_axis_n(self) -> np.ndarray | None:
        return self._per_axis

    def __setattr__(self, name: str, value: object) -> None:
        if name in ("_f_max", "_per_axis", "_per_axis_f") and hasattr(self, name):
            raise ControlError("F_max is immutable for the episode; build a new clamp for a new episode")
        object.__setattr__(self, name, value)

    def clamp(self, force_n: np.ndarray) -> np.ndarray:
        """The force (3,) [N] that may be applied: finite, within F_max per axis and in norm."""
        # Plain floats: this runs every control tick, and three numbers do not need numpy.
        self._tick += 1
        s = self.stats
        s.commands += 1
        fx, fy, fz = np.asarray(force_n, dtype=float).reshape(3).tolist()
        if not (math.isfinite(fx) and math.isfinite(fy) and math.isfinite(fz)):
            s.non_finite += 1  # an undefined component adds no force
            fx, fy, fz = (v if math.isfinite(v) else 0.0 for v in (fx, fy, fz))
        biggest = max(abs(fx), abs(fy), abs(fz))
        asked = biggest * math.hypot(fx / biggest, fy / biggest, fz / biggest) if biggest > 0.0 else 0.0  # no overflow
        if biggest > GLOBAL_CAP_N:
            k = GLOBAL_CAP_N / biggest  # same direction, now safe to take norms of
            fx, fy, fz = fx * k, fy * k, fz * k
        if self._per_axis is not None:
            ax, ay, az = self._per_axis_f
            fx, fy, fz = min(max(fx, -ax), ax), min(max(fy, -ay), ay), min(max(fz, -az), az)
        norm = math.hypot(fx, fy, fz)
        limit = self._f_max  # already at most the global cap
        if norm > limit:
            k = limit / norm
            fx, fy, fz = fx * k, fy * k, fz * k
            norm = math.hypot(fx, fy, fz)
        if norm < asked - 1e-12:
            s.saturations += 1
            if len(s.saturation_log) < self._log_limit:
                s.saturation_log.append((self._tick, asked, norm))
        if norm > s.peak_command_n:
            s.peak_command_n = norm
        return np.array((fx, fy, fz))

    def record_contact(self, contact_n: float) -> float:
        """Record a measured contact force [N]; returns its overshoot above F_max (>= 0)."""
        over = max(0.0, float(contact_n) - self._f_max) if math.isfinite(contact_n) else 0.0
        if over > 0.0:
            self.stats.overshoot_ticks += 1
            self.stats.peak_overshoot_n = max(self.stats.peak_overshoot_n, over)
        return over
