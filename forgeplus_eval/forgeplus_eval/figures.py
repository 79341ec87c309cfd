"""The figures every sweep has: outcomes per cell with their intervals, each episode's peak
contact against its ceiling and its breaking force, and force traces of chosen episodes.

Each figure is a function of values read from a results folder (``sweep.json``'s cells, the
journal's records, the bags through :func:`.bag_read.read_messages`), never of a run in
memory: :mod:`.report` reads the files, builds the values, and calls these. Forces [N],
times [s] of simulated time.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from forgeplus_sim.transport.names import COMMAND, CONTACT

from .bag_read import read_messages, stamp_ns
from .intervals import wilson_interval

__all__ = ["CellOutcome", "EpisodePeak", "ForceTrace", "OUTCOMES", "fig_cell_outcomes", "fig_force_traces",
           "fig_peak_against_budget", "interval_errors", "pyplot", "read_force_trace"]

# what an episode can end as, with the colour it is drawn in
OUTCOMES = (("success", "#2e7d32"), ("breaks", "#c62828"), ("timeouts", "#9e9e9e"))
RECOVERY_PHASES = ("await_decision", "scripted")  # the phases of a recovery (the control node's phase log)


@dataclass(frozen=True)
class CellOutcome:
    """A cell's episode counts (a row of ``sweep.json``'s ``cells``), labelled for a figure."""

    label: str
    episodes: int
    success: int
    breaks: int
    timeouts: int

    def count(self, outcome: str) -> int:
        return int(getattr(self, outcome))


@dataclass(frozen=True)
class EpisodePeak:
    """One episode's peak contact on the part, its budget and its hidden breaking force [N]."""

    cell: str
    peak_contact_n: float
    f_max_n: float
    f_break_n: float
    broken: bool


@dataclass(frozen=True)
class ForceTrace:
    """One episode's contact force over time, its ceiling over time, and its breaking force."""

    title: str
    time_s: np.ndarray  # (k,) sim time of each contact report since the episode's first one
    contact_n: np.ndarray  # (k,) peak normal force of the environment on the part
    f_max_time_s: np.ndarray  # (m,) sim time of each clamped command
    f_max_n: np.ndarray  # (m,) the ceiling each command was clamped to
    f_break_n: float
    handoff_s: float | None  # the end of staging (the skill's start), if the phase log says
    recoveries: tuple[tuple[float, float], ...]  # (start, end) [s] of each recovery's decision and maneuver
    decisions: tuple[tuple[float, str], ...]  # (time [s], action) of each recovery decision


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the Agg backend (files only, no display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    plt = pyplot()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _legend_outside(ax: Any) -> None:
    """The legend right of the axes, where it hides no data."""
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def interval_errors(counts: Sequence[tuple[int, int]]) -> np.ndarray:
    """The error bars of rates ``k / n`` (a rate of no trials: 0) to their 95 % Wilson intervals,
    as matplotlib's ``xerr`` / ``yerr`` take them: # (2, len(counts)), below and above the rate."""
    rows = []
    for k, n in counts:
        rate = k / n if n else 0.0
        lo, hi = wilson_interval(k, n)
        rows.append((rate - lo, hi - rate))
    return np.array(rows, dtype=float).reshape(-1, 2).T


def fig_cell_outcomes(cells: Sequence[CellOutcome], path: Path) -> Path:
    """Per cell, the fraction of its episodes that succeeded, broke the part and timed out, each
    with its 95 % Wilson interval (:func:`.intervals.wilson_interval`) and its count."""
    plt = pyplot()
    n = len(cells)
    height = 0.26
    fig, ax = plt.subplots(figsize=(11.5, 1.4 + 0.75 * n))
    for k, (outcome, color) in enumerate(OUTCOMES):
        ys = [i + (k - 1) * height for i in range(n)]
        rates = [c.count(outcome) / c.episodes if c.episodes else 0.0 for c in cells]
        bounds = [wilson_interval(c.count(outcome), c.episodes) for c in cells]
        err = interval_errors([(c.count(outcome), c.episodes) for c in cells])
        ax.barh(ys, rates, height, color=color, alpha=0.55, xerr=err, capsize=2,
                error_kw={"lw": 1.0, "ecolor": color}, label=outcome)
        for y, c, (_, hi) in zip(ys, cells, bounds, strict=True):
            ax.text(hi + 0.01, y, f"{outcome} {c.count(outcome)}/{c.episodes}", va="center", fontsize=6)
    ax.set_yticks(range(n), [c.label for c in cells], fontsize=7)
    ax.invert_yaxis()
    ax.set_xlim(0, 1.2)  # room for the counts right of an interval that ends at 1
    ax.set_xticks(np.linspace(0.0, 1.0, 6))
    ax.set_xlabel("fraction of the cell's episodes (bars: 95 % Wilson interval)")
    ax.set_title("outcome per cell: success (seated, not broken), breaks, timeouts", fontsize=10)
    _legend_outside(ax)
    return _save(fig, path)


def fig_peak_against_budget(episodes: Sequence[EpisodePeak], path: Path) -> Path:
    """Per cell, each episode's peak contact beside its ``F_max`` and its ``F_break`` [N]: the
    clamp's overshoot and the margin the budget left, episode by episode."""
    plt = pyplot()
    cells = list(dict.fromkeys(e.cell for e in episodes))
    fig, ax = plt.subplots(figsize=(11.5, 1.4 + 0.6 * len(cells)))
    for i, cell in enumerate(cells):
        mine = [e for e in episodes if e.cell == cell]
        ys = i + (np.linspace(-0.2, 0.2, len(mine)) if len(mine) > 1 else np.zeros(1))  # an episode per line
        ax.scatter([e.f_break_n for e in mine], ys, marker="x", color="#c62828", s=22, lw=0.9,
                   label="F_break (hidden)" if i == 0 else None)
        ax.scatter([e.f_max_n for e in mine], ys, marker="|", color="#ef6c00", s=90, lw=1.2,
                   label="F_max" if i == 0 else None)
        ax.scatter([e.peak_contact_n for e in mine], ys, marker="o", s=18,
                   color=["#c62828" if e.broken else "#1565c0" for e in mine], zorder=3,
                   label="peak contact" if i == 0 else None)
    ax.set_yticks(range(len(cells)), cells, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlim(left=0)
    ax.set_xlabel("force on the part [N] (peak contact: red where it broke the part)")
    ax.set_title("each episode's peak contact against its budget F_max and its breaking force F_break", fontsize=10)
    _legend_outside(ax)
    return _save(fig, path)


def read_force_trace(bag: Path, record: Mapping[str, Any], title: str) -> ForceTrace:
    """An episode's trace from its bag (contact reports and clamped commands) and its journal
    record (the evaluator's ``F_break``, the control node's phase log and decisions)."""
    read = read_messages(bag, (CONTACT, COMMAND), required=(CONTACT,))
    contacts = sorted(((int(m.tick), stamp_ns(m.header), float(m.peak_env_normal_n))
                       for topic, m in read.messages if topic == CONTACT))
    commands = sorted((stamp_ns(m.header), float(m.f_max_n)) for topic, m in read.messages if topic == COMMAND)
    t0 = contacts[0][1]
    ticks = np.array([c[0] for c in contacts], dtype=float)
    time_s = np.array([(c[1] - t0) / 1e9 for c in contacts])

    def at(tick: float) -> float:
        return float(np.interp(tick, ticks, time_s))

    control = record["control"]
    phases = [(int(t), str(p)) for t, p, *_ in control.get("phase_log", [])]
    handoff = next((at(t) for t, p in phases if p != "staging"), None)
    spans, start = [], None
    for (tick, phase), nxt in zip(phases, [*phases[1:], (int(ticks[-1]), "end")], strict=True):
        if phase in RECOVERY_PHASES and start is None:
            start = tick
        if start is not None and nxt[1] not in RECOVERY_PHASES:
            spans.append((at(start), at(nxt[0])))
            start = None
    actions = {int(d.get("attempt", 0)): str(d["action"]) for d in control.get("decisions", [])}
    asked = [(at(t), actions.get(int(a), "?")) for t, p, a, *_ in control.get("phase_log", []) if p == "await_decision"]
    return ForceTrace(title=title, time_s=time_s, contact_n=np.array([c[2] for c in contacts]),
                      f_max_time_s=np.array([(s - t0) / 1e9 for s, _ in commands]),
                      f_max_n=np.array([f for _, f in commands]), f_break_n=float(record["verdict"]["f_break_n"]),
                      handoff_s=handoff, recoveries=tuple(spans), decisions=tuple(asked))


def fig_force_traces(traces: Sequence[ForceTrace], path: Path) -> Path:
    """A panel per episode: the contact force on the part over time against its ceiling
    ``F_max`` and its breaking force ``F_break``, the recoveries shaded, each decision named."""
    plt = pyplot()
    fig, axes = plt.subplots(len(traces), 1, figsize=(11.5, 2.5 * len(traces)), squeeze=False)
    for ax, tr in zip(axes[:, 0], traces, strict=True):
        ax.plot(tr.time_s, tr.contact_n, lw=0.8, color="#1565c0", label="contact on the part")
        if tr.f_max_n.size:
            ax.step(tr.f_max_time_s, tr.f_max_n, where="post", color="#ef6c00", lw=1.0, label="F_max")
        ax.axhline(tr.f_break_n, color="#c62828", ls="--", lw=1.0, label="F_break (hidden)")
        for k, (a, b) in enumerate(tr.recoveries):
            ax.axvspan(a, b, color="#9e9e9e", alpha=0.25, lw=0, label="recovery" if k == 0 else None)
        for t, action in tr.decisions:
            ax.annotate(action, (t, 0.97), xycoords=("data", "axes fraction"), fontsize=6, rotation=90,
                        va="top", ha="right", color="#424242")
        if tr.handoff_s is not None:
            ax.axvline(tr.handoff_s, color="black", lw=0.6, ls=":", label="hand-off (staging ends)")
        ax.set_ylim(0, 1.15 * max(tr.f_break_n, float(tr.contact_n.max(initial=0.0)),
                                  float(tr.f_max_n.max(initial=0.0))))
        ax.set_ylabel("force [N]")
        ax.set_title(tr.title, fontsize=8)
        _legend_outside(ax)
    axes[-1, 0].set_xlabel("sim time since the episode's first contact report [s] (staging included)")
    return _save(fig, path)
