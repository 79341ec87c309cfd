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
7. cross-gripper transfer: the same cell on both grippers (:func:`transfer_rows`), the same cell being its
   name and the flow, backend and model it ran with (:func:`with_run`).

Beside them, ``backend_failures``: the recovery decisions whose slow layer gave no usable
answer (:func:`backend_failures`); a sweep adds its budget setter's failed answer to every
cell that ran on it (``forgeplus_eval.sweep``).

``F_max`` is the budget the episode started with (press-harder raises its ceiling later: the
overshoot is measured against what the budget setter gave).

Every rate (``success_rate``, ``breakage_rate``, ``recovery_efficacy``, and the transfer table's
per-gripper rates) carries its 95 % Wilson score interval (:func:`.intervals.wilson_interval`) of
its own count and denominator (:data:`RATES`) as two numbers, ``<rate>_ci95_lo`` and
``<rate>_ci95_hi`` (3 decimals; none where the rate is none), beside it in the row, the json and
the csv; a markdown table shows the pair as one column ``<rate>_ci95``, ``lo-hi``
(:func:`.tables.md_columns`). Two cells run on the same seeds are compared as pairs by
:mod:`.pairs`.
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .cells import CELL_KEYS, Cell
from .intervals import wilson_interval
from .tables import CI, write_tables

__all__ = ["CELL_KEYS", "backend_failures", "completed", "EpisodeFacts", "METRIC_COLUMNS", "RATES", "RUN_KEYS",
           "TRANSFER_COLUMNS", "UNUSED", "cell_metrics", "facts_from_record", "interval", "selector_name", "split_cell",
           "transfer_rows", "uses_backend", "with_intervals", "with_run", "write_metric_tables"]

# each rate of a cell's row: (its count, its denominator), both columns of the row
RATES = {"success_rate": ("success", "episodes"), "breakage_rate": ("breaks", "episodes"),
         "recovery_efficacy": ("recovered", "with_recovery")}


def _ci(rate: str) -> tuple[str, str]:
    return f"{rate}{CI}_lo", f"{rate}{CI}_hi"


METRIC_COLUMNS = (
    "cell", "episodes", "success", "success_rate", *_ci("success_rate"), "seated",
    "breaks", "breakage_rate", *_ci("breakage_rate"), "timeouts",
    "f_max_mean_n", "margin_mean_n", "margin_min_n", "over_budget", "under_budget",
    "with_recovery", "recovered", "recovery_efficacy", *_ci("recovery_efficacy"), "attempts_mean", "decisions",
    "backend_failures",
    "peak_mean_n", "peak_p95_n", "peak_max_n", "peak_per_success_n",
    "overshoot_mean_n", "overshoot_p95_n", "overshoot_max_n", "overshoot_episodes", "peak_over_f_max_p95",
    "bad_releases", "release_mean_n",
)
TRANSFER_COLUMNS = ("cell", "flow", "backend", "model", "franka_hand_episodes", "robotiq_2f140_episodes",
                    "franka_hand_success_rate", *_ci("franka_hand_success_rate"),
                    "robotiq_2f140_success_rate", *_ci("robotiq_2f140_success_rate"),
                    "franka_hand_breakage_rate", *_ci("franka_hand_breakage_rate"),
                    "robotiq_2f140_breakage_rate", *_ci("robotiq_2f140_breakage_rate"),
                    "success_ratio_2f140_to_franka")
# what of a sweep's config is part of a cell for the transfer metric, beside its name
RUN_KEYS = ("flow", "backend", "model")
UNUSED = "unused"  # the backend (and model) of a cell that asks no supervisor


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
    backend_failures: int = 0  # decisions the slow layer's backend gave no usable answer to (backend_failures)

    @property
    def succeeded(self) -> bool:
        """Metric 1's success: seated and not broken."""
        return self.seated and not self.broken


def facts_from_record(cell: str, record: Mapping[str, Any]) -> EpisodeFacts:
    """An episode as the sweep recorded it (a ``journal.jsonl`` line)."""
    control, verdict = record["control"], record["verdict"]
    release = control.get("release_contact_n")
    return EpisodeFacts(
        cell=cell, seed=int(record["seed"]), seated=completed(control), timed_out=bool(control["timed_out"]),
        broken=bool(verdict["broken"]), f_max_n=float(record["f_max_n"]), f_break_n=float(verdict["f_break_n"]),
        peak_contact_n=float(verdict["peak_contact_n"]), saturated_ticks=int(control.get("saturations", 0)),
        attempts=int(control["attempts"]), actions=tuple(str(d["action"]) for d in control.get("decisions", [])),
        bad_release=bool(control.get("bad_release")), release_contact_n=None if release is None else float(release),
        backend_failures=backend_failures(control.get("decisions", [])))


def backend_failures(decisions: Iterable[Mapping[str, Any]]) -> int:
    """How many of an episode's decisions (the control node's record's ``decisions``) are a
    backend failure: a decision asked of the supervisor whose backend gave no usable answer, so
    that the safe default was taken in its place, because the backend failed (an HTTP or
    connection error, a timeout, a refusal, a reply cut off or empty), its reply was unusable
    (not JSON, off the schema or the menu) or no time was left to ask it (the slow layer's
    record holds ``backend_failure``), or because the answer did not come within the control
    node's decision timeout (``source`` ``timeout``). A valid reply the selector clamped or
    overwrote, an encoder error and a fixed menu action are none."""
    return sum(d.get("source") == "timeout" or bool((d.get("slow_layer") or {}).get("backend_failure"))
               for d in decisions)


def completed(control: Mapping[str, Any]) -> bool:
    """The control node's record's task done (gear seated; bottle seated, released, hand clear),
    broken or not; records written before it was named ``completed`` call it ``success``."""
    return bool(control["completed"] if "completed" in control else control.get("success"))


def split_cell(cell: str) -> dict[str, str]:
    """A sweep's cell name (budget-recovery-gripper-class-disturbance) as its parts."""
    parsed = Cell.parse(cell)
    return {} if parsed is None else parsed._asdict()


def selector_name(cell: str, config: Mapping[str, Any]) -> str:
    """Who chose the recoveries of a sweep's cell: its recovery (a baseline or a fixed action,
    which the supervisor node may serve: the evaluator's record then says "supervisor"), or for
    the supervisor's own, ``supervisor:<backend>[/<model>]`` from the sweep's config."""
    recovery = split_cell(cell).get("recovery", "supervisor")
    if recovery != "supervisor":
        return recovery
    name = f"supervisor:{config.get('backend', 'reasoned')}"
    return f"{name}/{config['model']}" if config.get("model") else name


def _r(x: Any, nd: int = 3) -> float:
    return round(float(x), nd)


def interval(rate: str, k: int, n: int) -> dict[str, float | None]:
    """The ``<rate>_ci95_lo`` and ``<rate>_ci95_hi`` entries of ``k`` of ``n`` (none of none)."""
    lo, hi = wilson_interval(k, n) if n else (None, None)
    return dict(zip(_ci(rate), (None if lo is None else _r(lo), None if hi is None else _r(hi)), strict=True))


def with_intervals(row: Mapping[str, Any]) -> dict[str, Any]:
    """A cell's row with the interval of each of its :data:`RATES`, from its counts (a row written
    before the rows carried them gets them; a row that has them gets the same)."""
    out = dict(row)
    for rate, (k, n) in RATES.items():
        if row.get(k) is not None and row.get(n) is not None:
            out.update(interval(rate, int(row[k]), int(row[n])))
    return out


def cell_metrics(cell: str, facts: Sequence[EpisodeFacts]) -> dict[str, Any]:
    """The seven metrics of one cell's episodes (a row of :data:`METRIC_COLUMNS`)."""
    n = len(facts)
    if n == 0:
        return {c: (cell if c == "cell" else 0 if c == "episodes" else None) for c in METRIC_COLUMNS}
    peak = np.array([f.peak_contact_n for f in facts])
    f_max = np.array([f.f_max_n for f in facts])
    margin = np.array([f.f_break_n - f.f_max_n for f in facts])
    over = np.maximum(0.0, peak - f_max)
    success = [f.succeeded for f in facts]
    recovering = [f for f in facts if f.attempts > 0]
    recovered = sum(f.succeeded for f in recovering)
    seated_peaks = peak[np.array(success)]
    released = [f.release_contact_n for f in facts if f.release_contact_n is not None]
    actions = Counter(a for f in facts for a in f.actions)
    row = {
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
        "backend_failures": sum(f.backend_failures for f in facts),
        "peak_mean_n": _r(peak.mean(), 2), "peak_p95_n": _r(np.percentile(peak, 95), 2), "peak_max_n": _r(peak.max(), 2),
        "peak_per_success_n": _r(seated_peaks.mean(), 2) if seated_peaks.size else None,
        "overshoot_mean_n": _r(over.mean(), 2), "overshoot_p95_n": _r(np.percentile(over, 95), 2),
        "overshoot_max_n": _r(over.max(), 2), "overshoot_episodes": int((over > 0).sum()),
        "peak_over_f_max_p95": _r(np.percentile(peak / f_max, 95)),
        "bad_releases": sum(f.bad_release for f in facts),
        "release_mean_n": _r(np.mean(released), 2) if released else None,
    }
    row = with_intervals(row)
    return {c: row[c] for c in METRIC_COLUMNS}


def uses_backend(cell: str) -> bool:
    """Whether a cell asks the supervisor's backend: its budget or its recovery is the supervisor's.
    A fixed, oracle, class-table or no-ceiling budget with a baseline selector, a menu action or no
    recovery runs the same episodes whichever ``--backend`` its sweep names."""
    parts = split_cell(cell)
    return parts.get("budget") == "supervisor" or parts.get("recovery") == "supervisor"


def with_run(rows: Iterable[Mapping[str, Any]], config: Mapping[str, Any]) -> list[dict[str, Any]]:
    """``rows`` of one sweep labelled with its config's :data:`RUN_KEYS` (the sweep's ``flow``,
    ``backend`` and ``model``); a cell that asks no supervisor has the backend and model
    :data:`UNUSED`, so the same baseline cell of two sweeps on other backends is one cell."""
    out = []
    for row in rows:
        used = uses_backend(str(row["cell"]))
        out.append({**row, "flow": config.get("flow", "pinned"),
                    "backend": config.get("backend", "reasoned") if used else UNUSED,
                    "model": config.get("model") if used else UNUSED})
    return out


def transfer_rows(rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Metric 7: each cell run on both grippers, its success and breakage on each.

    A cell is its name without the gripper and, when the row carries them (:func:`with_run`), the
    flow, backend and model it ran with: the rows of a preset's groups share cell names across
    backends and flows, and only the same cell is paired. Rows of the same cell and gripper (the
    cell measured by two sweeps) are pooled: their episodes, successes and breaks add up."""
    by_cell: dict[tuple[Any, ...], dict[str, dict[str, int]]] = {}
    for row in rows:
        parts = split_cell(str(row["cell"]))
        if parts and row["episodes"]:
            rest = "-".join(parts[k] for k in CELL_KEYS if k != "gripper")
            counts = by_cell.setdefault((rest, *(row.get(k) for k in RUN_KEYS)), {}).setdefault(
                parts["gripper"], {"episodes": 0, "success": 0, "breaks": 0})
            for k in counts:
                counts[k] += int(row[k])
    out = []
    for key, grippers in sorted(by_cell.items(), key=lambda kv: tuple("" if v is None else str(v) for v in kv[0])):
        if set(grippers) >= {"franka_hand", "robotiq_2f140"}:
            fr, rq = grippers["franka_hand"], grippers["robotiq_2f140"]
            fr_rate, rq_rate = fr["success"] / fr["episodes"], rq["success"] / rq["episodes"]
            pair: dict[str, Any] = {**dict(zip(("cell", *RUN_KEYS), key, strict=True)),
                                    "franka_hand_episodes": fr["episodes"], "robotiq_2f140_episodes": rq["episodes"]}
            for what, count in (("success", "success"), ("breakage", "breaks")):
                for gripper, c in (("franka_hand", fr), ("robotiq_2f140", rq)):
                    pair[f"{gripper}_{what}_rate"] = _r(c[count] / c["episodes"])
                    pair.update(interval(f"{gripper}_{what}_rate", c[count], c["episodes"]))
            pair["success_ratio_2f140_to_franka"] = _r(rq_rate / fr_rate) if fr_rate else None
            out.append({c: pair[c] for c in TRANSFER_COLUMNS})
    return out


def write_metric_tables(out: Path, stem: str, rows: Sequence[Mapping[str, Any]], preamble: str, *,
                        config: Mapping[str, Any] | None = None) -> list[dict[str, Any]]:
    """``<stem>.{csv,md}`` (a row per cell) and, when cells ran on both grippers, ``transfer.{csv,md}``
    (metric 7) in ``out``; the transfer rows. ``config``: the sweep's, whose flow, backend and model
    the transfer table names (without it they are unknown: ``-``)."""
    write_tables(out, stem, METRIC_COLUMNS, rows, preamble=preamble)
    transfer = transfer_rows(rows if config is None else with_run(rows, config))
    if transfer:
        write_tables(out, "transfer", TRANSFER_COLUMNS, transfer, preamble="Cross-gripper transfer (metric 7).")
    return transfer
