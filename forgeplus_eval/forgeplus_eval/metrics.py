"""The paper's seven metrics (section 4, "Metrics and baselines"), per cell of a sweep.

One episode's facts (:class:`EpisodeFacts`) come either from the sweep's record of it
(:func:`facts_from_record`, what the evaluator and the control node reported) or from its
bag alone (:func:`forgeplus_eval.replay.facts_from_bag`); the same :func:`cell_metrics`
turns either into a row, so a results folder's bags regenerate every table, and the two
agree exactly (``tests/test_metrics.py``). Forces [N].

1. success: seated within the step cap and not broken (``success``, ``success_rate``; ``seated`` counts
   the seats, broken or not: the control node cannot tell, only the evaluator holds ``F_break``);
2. breakage: peak contact on the part above the hidden ``F_break`` (``breaks``, ``breakage_rate``);
3. budget appropriateness: the margin ``F_break - F_max`` (``margin_mean_n``, ``margin_min_n``); over-budget:
   ``F_max`` above that episode's ``F_break`` (the ceiling cannot protect the part); under-budget: the
   episode neither seated nor broke and its clamp saturated (the skill asked for more than ``F_max``);
4. recovery efficacy: of the episodes in which a recovery ran, the share that succeeded (``recovered``,
   ``with_recovery``, ``recovery_efficacy``), and the recovery actions chosen (``decisions``);
5. force economy: peak contact mean / p95 / max, and the mean peak of the episodes that succeeded
   (``peak_per_success_n``);
6. clamp fidelity: the contact overshoot above the episode's budget, ``max(0, peak - F_max)``, as a
   distribution (mean, p95, max, how many episodes overshot) and the ratio ``peak / F_max`` (p95);
7. cross-gripper transfer: the same cell on both grippers (:func:`transfer_rows`).

``F_max`` is the budget the episode started with (press-harder raises its ceiling later: the
overshoot is measured against what the budget setter gave).
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .tables import write_tables

__all__ = ["EpisodeFacts", "METRIC_COLUMNS", "TRANSFER_COLUMNS", "cell_metrics", "facts_from_record", "split_cell",
           "transfer_rows", "write_metric_tables"]

CELL_KEYS = ("budget", "recovery", "gripper", "object_class", "disturbance")
METRIC_COLUMNS = (
    "cell", "episodes", "success", "success_rate", "seated", "breaks", "breakage_rate", "timeouts",
    "f_max_mean_n", "margin_mean_n", "margin_min_n", "over_budget", "under_budget",
    "with_recovery", "recovered", "recovery_efficacy", "attempts_mean", "decisions",
    "peak_mean_n", "peak_p95_n", "peak_max_n", "peak_per_success_n",
    "overshoot_mean_n", "overshoot_p95_n", "overshoot_max_n", "overshoot_episodes", "peak_over_f_max_p95",
    "bad_releases", "release_mean_n",
)
TRANSFER_COLUMNS = ("cell", "franka_hand_success_rate", "robotiq_2f140_success_rate", "franka_hand_breakage_rate",
                    "robotiq_2f140_breakage_rate", "success_ratio_2f140_to_franka")


@dataclass(frozen=True)
class EpisodeFacts:
    """What the metrics need of one episode, whichever source told it."""

    cell: str
    seed: int
    seated: bool  # the control node's success: seated within the step cap (broken or not)
    timed_out: bool
    broken: bool
    f_max_n: float  # the budget it started with
    f_break_n: float
    peak_contact_n: float
    saturated_ticks: int
    attempts: int
    actions: tuple[str, ...]
    bad_release: bool
    release_contact_n: float | None


def facts_from_record(cell: str, record: Mapping[str, Any]) -> EpisodeFacts:
    """An episode as the sweep recorded it (a ``journal.jsonl`` line)."""
    control, verdict = record["control"], record["verdict"]
    release = control.get("release_contact_n")
    return EpisodeFacts(
        cell=cell, seed=int(record["seed"]), seated=bool(control["success"]), timed_out=bool(control["timed_out"]),
        broken=bool(verdict["broken"]), f_max_n=float(record["f_max_n"]), f_break_n=float(verdict["f_break_n"]),
        peak_contact_n=float(verdict["peak_contact_n"]), saturated_ticks=int(control.get("saturations", 0)),
        attempts=int(control["attempts"]), actions=tuple(str(d["action"]) for d in control.get("decisions", [])),
        bad_release=bool(control.get("bad_release")), release_contact_n=None if release is None else float(release))


def split_cell(cell: str) -> dict[str, str]:
    """A sweep's cell name (budget-recovery-gripper-class-disturbance) as its parts."""
    parts = cell.split("-")
    return dict(zip(CELL_KEYS, parts, strict=True)) if len(parts) == len(CELL_KEYS) else {}


def _r(x: Any, nd: int = 3) -> float:
    return round(float(x), nd)


def cell_metrics(cell: str, facts: Sequence[EpisodeFacts]) -> dict[str, Any]:
    """The seven metrics of one cell's episodes (a row of :data:`METRIC_COLUMNS`)."""
    n = len(facts)
    if n == 0:
        return {c: (cell if c == "cell" else 0 if c == "episodes" else None) for c in METRIC_COLUMNS}
    peak = np.array([f.peak_contact_n for f in facts])
    f_max = np.array([f.f_max_n for f in facts])
    margin = np.array([f.f_break_n - f.f_max_n for f in facts])
    over = np.maximum(0.0, peak - f_max)
    success = [f.seated and not f.broken for f in facts]
    recovering = [f for f in facts if f.attempts > 0]
    recovered = sum(f.seated and not f.broken for f in recovering)
    seated_peaks = peak[np.array(success)]
    released = [f.release_contact_n for f in facts if f.release_contact_n is not None]
    actions = Counter(a for f in facts for a in f.actions)
    return {
        "cell": cell, "episodes": n,
        "success": sum(success), "success_rate": _r(sum(success) / n), "seated": sum(f.seated for f in facts),
        "breaks": sum(f.broken for f in facts), "breakage_rate": _r(sum(f.broken for f in facts) / n),
        "timeouts": sum(f.timed_out for f in facts),
        "f_max_mean_n": _r(f_max.mean(), 2), "margin_mean_n": _r(margin.mean(), 2), "margin_min_n": _r(margin.min(), 2),
        "over_budget": int((f_max > np.array([f.f_break_n for f in facts])).sum()),
        "under_budget": sum(not f.seated and not f.broken and f.saturated_ticks > 0 for f in facts),
        "with_recovery": len(recovering), "recovered": recovered,
        "recovery_efficacy": _r(recovered / len(recovering)) if recovering else None,
        "attempts_mean": _r(np.mean([f.attempts for f in facts]), 2),
        "decisions": " ".join(f"{a}:{k}" for a, k in sorted(actions.items())) or "-",
        "peak_mean_n": _r(peak.mean(), 2), "peak_p95_n": _r(np.percentile(peak, 95), 2), "peak_max_n": _r(peak.max(), 2),
        "peak_per_success_n": _r(seated_peaks.mean(), 2) if seated_peaks.size else None,
        "overshoot_mean_n": _r(over.mean(), 2), "overshoot_p95_n": _r(np.percentile(over, 95), 2),
        "overshoot_max_n": _r(over.max(), 2), "overshoot_episodes": int((over > 0).sum()),
        "peak_over_f_max_p95": _r(np.percentile(peak / f_max, 95)),
        "bad_releases": sum(f.bad_release for f in facts),
        "release_mean_n": _r(np.mean(released), 2) if released else None,
    }


def transfer_rows(rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Metric 7: each cell run on both grippers, its success and breakage on each."""
    by_rest: dict[str, dict[str, Mapping[str, Any]]] = {}
    for row in rows:
        parts = split_cell(str(row["cell"]))
        if parts and row["episodes"]:
            rest = "-".join(parts[k] for k in CELL_KEYS if k != "gripper")
            by_rest.setdefault(rest, {})[parts["gripper"]] = row
    out = []
    for rest, grippers in sorted(by_rest.items()):
        if set(grippers) >= {"franka_hand", "robotiq_2f140"}:
            fr, rq = grippers["franka_hand"], grippers["robotiq_2f140"]
            out.append({"cell": rest, "franka_hand_success_rate": fr["success_rate"],
                        "robotiq_2f140_success_rate": rq["success_rate"],
                        "franka_hand_breakage_rate": fr["breakage_rate"],
                        "robotiq_2f140_breakage_rate": rq["breakage_rate"],
                        "success_ratio_2f140_to_franka": _r(rq["success_rate"] / fr["success_rate"])
                        if fr["success_rate"] else None})
    return out


def write_metric_tables(out: Path, stem: str, rows: Sequence[Mapping[str, Any]], preamble: str) -> list[dict[str, Any]]:
    """``<stem>.{csv,md}`` (a row per cell) and, when cells ran on both grippers, ``transfer.{csv,md}``
    (metric 7) in ``out``; the transfer rows."""
    write_tables(out, stem, METRIC_COLUMNS, rows, preamble=preamble)
    transfer = transfer_rows(rows)
    if transfer:
        write_tables(out, "transfer", TRANSFER_COLUMNS, transfer, preamble="Cross-gripper transfer (metric 7).")
    return transfer
