"""The failure detector: force-grounded and conservative (paper, section 3.3).

A *jam* is sustained contact with no net descent over a window (a wedge, not a force
spike: an insertion grind that does descend passes). A *contactless hover* is no
contact and no progress while the part is still above its target, over a longer
window: the skill refusing a geometrically impossible insertion. A false positive
costs only a benign retry, never more force. The detector reads what the fast loop
sees: the wrist F/T and the observed part height.
"""
from __future__ import annotations

import enum
from collections import deque
from dataclasses import dataclass

import numpy as np

__all__ = ["Failure", "DetectorParams", "FailureDetector", "RawWindow", "WindowStats"]


class Failure(enum.Enum):
    JAM = "jam"
    HOVER = "hover"


@dataclass(frozen=True)
class DetectorParams:
    """Windows in control ticks (120 Hz), forces [N], lengths [m]."""

    jam_window_ticks: int = 60  # 0.5 s
    jam_contact_n: float = 1.5  # |F/T| above this counts as contact
    jam_min_descent_m: float = 0.0005
    hover_window_ticks: int = 300  # 2.5 s: longer than a clean alignment
    hover_contact_n: float = 0.8
    hover_min_progress_m: float = 0.0005
    hover_min_height_m: float = 0.002  # only above the target


@dataclass(frozen=True)
class WindowStats:
    """The recent history the detector judged on (the encoder's raw input)."""

    peak_axial_n: float
    net_descent_m: float
    contact_ticks: int
    ticks: int
    axial_rising: bool
    lateral_force_n: np.ndarray  # (2,) mean lateral F/T over the window
    height_above_target_m: float


@dataclass(frozen=True)
class RawWindow:
    """The raw recent history, oldest first, one row per control tick (what the
    signature encoder of the slow layer reads). Observed quantities only."""

    ft_force_n: np.ndarray  # (n, 3) compensated wrist force on the tool, world
    height_above_target_m: np.ndarray  # (n,) observed part height above its target
    grip_tilt_deg: np.ndarray  # (n,) observed tilt of the part's axis from the tool axis
    ctrl_dt_s: float


class FailureDetector:
    """Feed one observation per tick; :meth:`update` returns a failure when it sees one."""

    def __init__(self, params: DetectorParams | None = None) -> None:
        self.p = DetectorParams() if params is None else params
        n = max(self.p.jam_window_ticks, self.p.hover_window_ticks)
        self._force: deque[np.ndarray] = deque(maxlen=n)
        self._mag: deque[float] = deque(maxlen=n)  # |force| of each tick, computed once
        self._height: deque[float] = deque(maxlen=n)
        self._tilt: deque[float] = deque(maxlen=n)

    def reset(self) -> None:
        self._force.clear()
        self._mag.clear()
        self._height.clear()
        self._tilt.clear()

    def update(self, ft_force_n: np.ndarray, height_above_target_m: float, grip_tilt_deg: float = 0.0) -> Failure | None:
        force = np.asarray(ft_force_n, dtype=float).copy()
        self._force.append(force)
        self._mag.append(float(np.linalg.norm(force)))
        self._height.append(float(height_above_target_m))
        self._tilt.append(float(grip_tilt_deg))
        p = self.p
        if len(self._force) >= p.jam_window_ticks:
            mags = list(self._mag)[-p.jam_window_ticks :]
            h = list(self._height)[-p.jam_window_ticks :]
            if min(mags) > p.jam_contact_n and h[0] - min(h) < p.jam_min_descent_m:
                return Failure.JAM
        if len(self._force) >= p.hover_window_ticks:
            h = list(self._height)[-p.hover_window_ticks :]
            no_contact = max(list(self._mag)[-p.hover_window_ticks :]) < p.hover_contact_n
            no_progress = h[0] - min(h) < p.hover_min_progress_m
            if no_contact and no_progress and min(h) > p.hover_min_height_m:
                return Failure.HOVER
        return None

    def window(self, ticks: int | None = None) -> WindowStats:
        """Statistics of the last ``ticks`` (the jam window by default)."""
        n = min(len(self._force), ticks or self.p.jam_window_ticks)
        if n == 0:
            return WindowStats(0.0, 0.0, 0, 0, False, np.zeros(2), 0.0)
        forces = np.array(list(self._force)[-n:])
        h = np.array(list(self._height)[-n:])
        axial = np.abs(forces[:, 2])
        half = max(1, n // 2)
        return WindowStats(
            peak_axial_n=float(axial.max()),
            net_descent_m=float(h[0] - h[-1]),
            contact_ticks=int((np.linalg.norm(forces, axis=1) > self.p.jam_contact_n).sum()),
            ticks=n,
            axial_rising=bool(axial[half:].mean() > axial[:half].mean() + 0.2),
            lateral_force_n=forces[:, :2].mean(axis=0),
            height_above_target_m=float(h[-1]),
        )

    def raw(self, ticks: int | None = None, ctrl_dt_s: float = 1.0 / 120.0) -> RawWindow:
        """The last ``ticks`` rows of raw history (the jam window by default)."""
        n = min(len(self._force), ticks or self.p.jam_window_ticks)
        forces = np.array(list(self._force)[-n:]).reshape(n, 3) if n else np.zeros((0, 3))
        h = np.array(list(self._height)[-n:]) if n else np.zeros(0)
        tilt = np.array(list(self._tilt)[-n:]) if n else np.zeros(0)
        return RawWindow(forces, h, tilt, ctrl_dt_s)
