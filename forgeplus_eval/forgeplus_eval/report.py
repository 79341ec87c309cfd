"""A report of a results folder: tables beside the paper's, figures, chosen episodes.

    .venv/bin/python -m forgeplus_eval.report results/all --out results/all/report [--videos]

``RESULTS`` is a preset's ``--out`` (``preset.json`` and a sweep per group) or one sweep's
``--out``. Writes ``report.md`` and PNG figures (matplotlib) to ``--out``, and
``report.html``, the same report with the figures embedded (one file to send):

- every table of the paper that the run measured (clean gates, budget, both recovery
  tables, bottle), this world's numbers beside the paper's (``data/paper_tables.yaml``,
  which cites each table), then every cell's seven metrics (:mod:`.metrics`), the
  cross-gripper transfer, and the identity-robustness and counterfactual tables when the
  run has them;
- every rate with its 95 % Wilson interval (:mod:`.intervals`; the metric tables' ``<rate>_ci95``
  columns, :mod:`.metrics`), and every cell's outcomes (success, breaks, timeouts) with their
  intervals as a table and a figure, for any sweep;
- paired comparisons: cells that differ only in their selector (or only in their budget) and ran
  the same seeds (so the same parts: the same ``F_break`` draws), seed by seed, by the exact
  McNemar test (:mod:`.pairs`), each marked where its difference is not significant at 0.05;
- figures (:mod:`.figures` for those of any sweep): the outcomes per cell, each episode's
  peak contact against its ``F_max`` and ``F_break``, force traces of chosen episodes
  against ``F_max`` and ``F_break`` (read from their bags); for a preset also the recovery
  sweep as grouped bars with their 95 % Wilson intervals (the paper's values as markers) and
  the contact overshoot above ``F_max`` per budget;
- the chosen episodes (of a preset: a clean seat, a regrasp recovery, a press-harder break,
  an oracle break, when the run has one; of a sweep: one per cell, a break first, then a
  failure, then a recovery), with ``--videos`` rendered from their bags (:mod:`.render`)
  into ``--out/videos/`` and linked;
- the run's configuration per group, the code version and checkpoint hashes, wall times.
"""
from __future__ import annotations

import argparse
import base64
import json
import os
import re
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from forgeplus_llm.baselines import SELECTORS

from . import figures
from .bag_read import BagError
from .budget_baselines import BUDGETS
from .errors import EvalError
from .intervals import wilson_interval
from .metrics import (CELL_KEYS, METRIC_COLUMNS, RATES, TRANSFER_COLUMNS, EpisodeFacts, completed, facts_from_record,
                      split_cell, transfer_rows, uses_backend, with_intervals, with_run)
from .pairs import ALPHA, pair_by_seed
from .tables import md_columns, md_value
from .sweep_results import read_journal

__all__ = ["Run", "load_run", "main", "write_report"]

PAPER = Path(__file__).with_name("data") / "paper_tables.yaml"
TRACES_PER_SWEEP = 6  # the most cells of a sweep (not a preset) whose chosen episode's trace is drawn


@dataclass
class Sweep:
    """One sweep's results folder: its ``sweep.json``, its journal (every record), its provenance."""

    name: str
    folder: Path
    doc: dict[str, Any]
    records: list[dict[str, Any]]
    provenance: list[dict[str, Any]] = field(default_factory=list)

    @property
    def rows(self) -> list[dict[str, Any]]:
        return list(self.doc["cells"])

    def label(self, cell: str) -> str:
        """The cell's name, with the backend when the supervisor is not the default one."""
        backend = self.doc["config"].get("backend", "reasoned")
        model = self.doc["config"].get("model")
        return f"{cell} [{backend}{':' + model if model else ''}]" if backend != "reasoned" else cell


@dataclass
class Run:
    folder: Path
    preset: dict[str, Any] | None
    sweeps: dict[str, Sweep]

    def group(self, name: str) -> Sweep | None:
        return self.sweeps.get(name)


def _load_sweep(name: str, folder: Path) -> Sweep:
    doc = json.loads((folder / "sweep.json").read_text())
    records = read_journal(folder / "journal.jsonl")
    prov = folder / "provenance.json"
    return Sweep(name, folder, doc, records, json.loads(prov.read_text())["runs"] if prov.exists() else [])


def load_run(folder: Path) -> Run:
    """A preset's results (a sweep per group) or one sweep's."""
    folder = Path(folder)
    if (folder / "preset.json").exists():
        preset = json.loads((folder / "preset.json").read_text())
        sweeps = {g: _load_sweep(g, folder / g) for g in preset["groups"] if (folder / g / "sweep.json").exists()}
        return Run(folder, preset, sweeps)
    if (folder / "sweep.json").exists():
        return Run(folder, None, {folder.name: _load_sweep(folder.name, folder)})
    raise EvalError(f"{folder} holds no results (no preset.json or sweep.json)")


def _md_table(columns: list[str], rows: list[list[Any]]) -> list[str]:
    fmt = [["-" if v is None else str(v) for v in r] for r in rows]
    return ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns), *("| " + " | ".join(r) + " |" for r in fmt)]


def _pm(x: Any, nd: int = 1) -> str:
    return "-" if x is None else f"{float(x):.{nd}f}"


def _trio(row: dict[str, Any]) -> str:
    return f"{_pm(row.get('peak_mean_n'))} / {_pm(row.get('peak_p95_n'))} / {_pm(row.get('peak_max_n'))}"


def _interval(k: int, n: int) -> str:
    """The 95 % Wilson interval of ``k`` of ``n`` as ``lo-hi`` to two decimals (of the exact bounds: a
    row's bounds are rounded to three already)."""
    lo, hi = wilson_interval(k, n)
    return f"{lo:.2f}-{hi:.2f}"


def _ci(row: dict[str, Any], rate: str) -> str:
    """The row's 95 % Wilson interval of ``rate`` (:data:`.metrics.RATES`), from its counts (``-`` of none)."""
    count, of = RATES[rate]
    return _interval(int(row[count]), int(row[of])) if row.get(count) is not None and row.get(of) else "-"


def _k_of_n(row: dict[str, Any], count: str, rate: str) -> str:
    """``k/n [lo-hi]``: a count of the row's episodes and its rate's interval."""
    return f"{row[count] or 0}/{row['episodes']} [{_ci(row, rate)}]"


def _paper() -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load(PAPER.read_text())
    return data


# ---- the paper's tables beside ours ----------------------------------------------------------

def _gates_section(run: Run, paper: dict[str, Any]) -> list[str]:
    rows = []
    for g in ("clean-gear-pinned", "clean-gear-table", "clean-bottle"):
        s = run.group(g)
        if s is None:
            continue
        flow = s.doc["config"].get("flow", "pinned")
        for r in s.rows:
            parts = split_cell(r["cell"])
            key = f"{parts['gripper']}/{parts['object_class']}/{flow}"
            p = paper["gates"]["rows"].get(key)
            ours = (f"{_k_of_n(r, 'success', 'success_rate')}, {r['breaks']} breaks, {r['bad_releases']} bad rel., "
                    f"{r['over_budget']} over budget; peak {_trio(r)}")
            theirs = (f"{p['success']}/{p['episodes']}, {p['breaks']} breaks; peak {_trio(p)}" if p else "-")
            rows.append([key, f"{r['f_max_mean_n']:g}", ours, theirs])
    if not rows:
        return []
    return ["## Clean gates", "", f"Paper: {paper['gates']['source']}. Peak contact mean / p95 / max [N]; in "
            "brackets the 95 % Wilson interval of the success rate.", "",
            *_md_table(["cell", "F_max", "this world", "paper"], rows), ""]


def _budget_section(run: Run, paper: dict[str, Any]) -> list[str]:
    rows = []
    for g in ("budget", "budget-local"):
        s = run.group(g)
        if s is None:
            continue
        for r in sorted(s.rows, key=lambda r: BUDGETS.index(split_cell(r["cell"])["budget"])):
            budget = split_cell(r["cell"])["budget"]
            p = paper["budget"]["rows"].get(budget, {}) if g == "budget" else {}  # the paper has no local model
            label = s.label(budget)
            rows.append([label, _pm(r["f_max_mean_n"]), f"{r['success_rate']:.3f} [{_ci(r, 'success_rate')}]",
                         f"{r['breakage_rate']:.3f} [{_ci(r, 'breakage_rate')}]",
                         _trio(r), f"{r['over_budget']}/{r['episodes']}", _pm(r["overshoot_p95_n"]),
                         f"{r['peak_over_f_max_p95']:.2f}",
                         f"{p['f_max_n']} N: {p['success_rate']} / {p['breakage_rate']}; peak "
                         f"{_trio(p) if 'peak_mean_n' in p else '-'}; over {p['over_budget']}" if p else "-"])
    if not rows:
        return []
    return ["## Budget baselines (fragile ABS gear, Franka hand)", "",
            f"Paper: {paper['budget']['source']}. Rates: success / breakage, in brackets their 95 % Wilson "
            "intervals. Overshoot: contact above F_max (p95).",
            "", *_md_table(["budget", "F_max mean", "success", "breakage", "peak mean/p95/max", "over-budget",
                            "overshoot p95", "peak/F_max p95", "paper"], rows), ""]


def _recovery_section(run: Run, paper: dict[str, Any]) -> list[str]:
    out: list[str] = []
    for gripper, short in (("robotiq_2f140", "2f140"), ("franka_hand", "franka")):
        rows = []
        for g in (f"recovery-{short}", f"recovery-{short}-local"):
            s = run.group(g)
            if s is None:
                continue
            cap = s.doc["config"].get("step_cap_s")
            for r in sorted(s.rows, key=lambda r: SELECTORS.index(split_cell(r["cell"])["recovery"])):
                sel = split_cell(r["cell"])["recovery"]
                p = paper["recovery"][gripper].get(sel, {}) if g.endswith(short) else {}
                n = r["episodes"]
                rows.append([s.label(sel), f"{r['success_rate']:.0%} ({r['success']}/{n}) [{_ci(r, 'success_rate')}]",
                             f"{r['breaks']} [{_ci(r, 'breakage_rate')}]",
                             f"{r['timeouts']}", _pm(r["attempts_mean"], 2),
                             f"{_pm(r['peak_mean_n'])} / {_pm(r['peak_max_n'])}", r["decisions"],
                             f"{p['success']}/25, {p['breaks']} br, {p['timeouts']} to; {_pm(p['peak_mean_n'])} / "
                             f"{_pm(p['peak_max_n'])}" if p else "-"])
        if rows:
            out += [f"## Recovery sweep: {gripper} (step cap {cap:g} s)", "",
                    f"Paper: {paper['recovery']['source']}. Breaks and timeouts are episode counts; in brackets "
                    "the 95 % Wilson interval of the success and the breakage rate. Selectors on the same seeds are "
                    "compared as pairs under *Paired comparisons*.", "",
                    *_md_table(["recovery", "success", "breaks", "timeouts", "attempts", "peak mean/max",
                                "decisions", "paper"], rows), ""]
    s = run.group("recovery-physical-slip")
    if s is not None:
        out += ["## The physical slip (no hand-set tilt)", "",
                *_md_table(["cell", "success", "breaks", "timeouts", "attempts", "peak mean/max", "decisions"],
                           [[r["cell"], _k_of_n(r, "success", "success_rate"), r["breaks"], r["timeouts"],
                             _pm(r["attempts_mean"], 2), f"{_pm(r['peak_mean_n'])} / {_pm(r['peak_max_n'])}",
                             r["decisions"]] for r in s.rows]), ""]
    return out


def _bottle_section(run: Run, paper: dict[str, Any]) -> list[str]:
    s = run.group("bottle-recovery")
    if s is None:
        return []
    rows = []
    for r in s.rows:
        parts = split_cell(r["cell"])
        p = paper["bottle"]["rows"].get(f"{parts['gripper']}/{parts['object_class']}") \
            if parts["recovery"] == "supervisor" else None
        rows.append([r["cell"], _k_of_n(r, "success", "success_rate"), r["breaks"], r["timeouts"],
                     _pm(r["attempts_mean"], 2), _trio(r), r["decisions"],
                     f"{p['success']}/{p['episodes']}, {p['breaks']} breaks, {p['attempts']} attempts" if p else "-"])
    return ["## Bottle: rim-wedge recovery", "", f"Paper: {paper['bottle']['source']}. Success: in brackets the "
            "95 % Wilson interval of the rate.", "",
            *_md_table(["cell", "success", "breaks", "timeouts", "attempts", "peak mean/p95/max", "decisions",
                        "paper"], rows), ""]


# ---- paired comparisons --------------------------------------------------------------------

@dataclass(frozen=True)
class _Arm:
    """One cell of a paired comparison: the selector (or budget) it ran, where, and its episodes."""

    name: str  # the selector or budget, with the backend where it asks one (``supervisor [openai:m]``)
    group: str
    facts: tuple[EpisodeFacts, ...]


def _order(factor: str, arm: _Arm) -> tuple[bool, int, str]:
    """The selectors (budgets) in the report's order, another backend's after them (as in the recovery table)."""
    order = SELECTORS if factor == "recovery" else BUDGETS
    value, _, backend = arm.name.partition(" ")
    return (bool(backend), order.index(value) if value in order else len(order), arm.name)


def _f_max(arm: _Arm) -> set[float]:
    return {f.f_max_n for f in arm.facts}


def _arms(run: Run) -> dict[tuple[Any, ...], list[_Arm]]:
    """The cells of every sweep of ``run`` keyed by what they hold fixed, for each factor (``recovery``,
    ``budget``) they can differ in: the rest of the cell name, the task, flow, step cap and policy, and
    with the selector varying the ``F_max`` its episodes started at (whichever backend set it), with
    the budget varying the held selector's backend where it asks one. A cell's episodes are its
    journal's records, the last of a seed run twice. The same arm in two sweeps counts once (the first)."""
    out: dict[tuple[Any, ...], list[_Arm]] = {}
    for s in run.sweeps.values():
        cfg = s.doc["config"]
        backend = f"{cfg.get('backend', 'reasoned')}:{cfg.get('model') or '-'}"
        by_cell: dict[str, dict[int, dict[str, Any]]] = {}
        for record in s.records:
            by_cell.setdefault(str(record["cell"]), {})[int(record["seed"])] = record
        for cell, records in by_cell.items():
            parts = split_cell(cell)
            if not parts:
                continue
            facts = tuple(facts_from_record(cell, records[seed]) for seed in sorted(records))
            for factor, held in (("recovery", "budget"), ("budget", "recovery")):
                key = ("-".join("*" if k == factor else parts[k] for k in CELL_KEYS), factor,
                       backend if factor == "budget" and parts[held] == "supervisor" else None, cfg.get("task"),
                       cfg.get("flow", "pinned"), cfg.get("step_cap_s"), cfg.get("policy_note"),
                       tuple(sorted({f.f_max_n for f in facts})) if factor == "recovery" else None)
                value = parts[factor]
                name = s.label(value) if value == "supervisor" and uses_backend(cell) else value
                arms = out.setdefault(key, [])
                if all(a.name != name for a in arms):
                    arms.append(_Arm(name, s.name, facts))
    return out


def _pairs_section(run: Run) -> list[str]:
    """A row per two cells that differ only in their selector (or budget) and share seeds: each one's
    successes on the common seeds, the discordant pairs, the exact McNemar p (:mod:`.pairs`)."""
    rows = []
    for key, arms in sorted(_arms(run).items(), key=lambda kv: (kv[0][1] != "recovery", str(kv[0]))):
        pattern, factor, held_backend, _, flow, cap = key[:6]
        arms = sorted(arms, key=lambda a: _order(factor, a))
        for i, a in enumerate(arms):
            for b in arms[i + 1:]:
                if factor == "budget" and _f_max(a) == _f_max(b):
                    continue  # two budget setters that gave the same ceiling: the same budget
                try:
                    c = pair_by_seed(a.facts, b.facts)
                except ValueError as err:
                    print(f"report: {a.name} and {b.name} in {pattern} are no pairs: {err}", file=sys.stderr)
                    continue
                if not c.pairs:
                    continue
                where = pattern + ("" if flow == "pinned" else f" [{flow}]") + \
                    (f" [{held_backend}]" if held_backend and not held_backend.startswith("reasoned:") else "")
                groups = ", ".join(dict.fromkeys((a.group, b.group)))
                rows.append([where, "-" if cap is None else f"{cap:g}", groups, a.name, b.name, c.pairs,
                             f"{c.successes_a}/{c.pairs}", f"{c.successes_b}/{c.pairs}", c.only_a, c.only_b,
                             f"{c.p_value:.3g}", f"significant at {ALPHA:g}" if c.significant()
                             else f"not significant at {ALPHA:g}"])
    if not rows:
        return []
    return ["## Paired comparisons (the same seeds, the same parts)", "",
            "Cells that differ only in their selector (or only in their budget; `*` in the cell) ran the same seeds, "
            "so met the same parts: the same `F_break` draws. Each pair of them, seed by seed, on the seeds both ran: "
            "the successes (seated, not broken) of each, the discordant pairs (only A: A succeeded and B did not), "
            "and the two-sided exact McNemar test on those (`forgeplus_eval/pairs.py`). Where p >= "
            f"{ALPHA:g} the two are not told apart by these episodes.", "",
            *_md_table(["cell (* varies)", "step cap s", "groups", "A", "B", "pairs", "A success", "B success",
                        "only A", "only B", "McNemar p", f"at {ALPHA:g}"], rows), ""]


# ---- figures --------------------------------------------------------------------------------

def _fig_recovery(run: Run, paper: dict[str, Any], out: Path) -> Path | None:
    panels = [(g, short, run.group(f"recovery-{short}")) for g, short in (("robotiq_2f140", "2f140"),
                                                                          ("franka_hand", "franka"))]
    panels = [p for p in panels if p[2] is not None]
    if not panels:
        return None
    plt = figures.pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(6.5 * len(panels), 4.2), squeeze=False)
    for ax, (gripper, short, s) in zip(axes[0], panels, strict=True):
        assert s is not None
        by_sel = {split_cell(r["cell"])["recovery"]: r for r in s.rows}
        local = run.group(f"recovery-{short}-local")
        if local is not None and local.rows:
            by_sel["local model"] = local.rows[0]
        names = [n for n in (*SELECTORS, "local model") if n in by_sel]
        width = 0.27
        for k, (metric, color) in enumerate(figures.OUTCOMES):
            xs = [i + (k - 1) * width for i in range(len(names))]
            counts = [(int(by_sel[n][metric] or 0), int(by_sel[n]["episodes"])) for n in names]  # none of none: 0
            rates = [k / max(n, 1) for k, n in counts]
            err = figures.interval_errors(counts)
            ax.bar(xs, rates, width, color=color, label=metric, yerr=err, capsize=2,
                   error_kw={"lw": 1.0, "ecolor": "#424242"})
            ref = paper["recovery"][gripper]
            ax.scatter([x for x, n in zip(xs, names, strict=True) if n in ref],
                       [ref[n][metric] / 25 for n in names if n in ref], marker="_", s=220, color="black",
                       zorder=3, label="paper" if k == 0 else None)
        ax.set_xticks(range(len(names)), [n.replace("_", "\n") for n in names])
        ax.set_ylim(0, 1.05)
        ax.set_ylabel("fraction of episodes (error bars: 95 % Wilson interval)")
        ax.set_title(f"{gripper}: slip recovery ({s.rows[0]['episodes']} episodes/cell)")
        ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    path = out / "fig_recovery.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _fig_overshoot(run: Run, out: Path) -> Path | None:
    """Per budget cell: the contact overshoot above F_max [N], and the peak as a multiple of F_max."""
    groups = [s for s in (run.group("budget"), run.group("budget-local")) if s is not None]
    if not groups:
        return None
    plt = figures.pyplot()
    over, ratio, labels = [], [], []
    for s in groups:
        for cell in sorted({r["cell"] for r in s.records},
                           key=lambda c: BUDGETS.index(split_cell(c)["budget"])):
            recs = [r for r in s.records if r["cell"] == cell]
            peaks = [(float(r["verdict"]["peak_contact_n"]), float(r["f_max_n"])) for r in recs]
            over.append([p - f for p, f in peaks])
            ratio.append([p / f for p, f in peaks])
            mean_f = sum(f for _, f in peaks) / len(peaks)
            name = "budget setter\n(local model)" if s.name == "budget-local" else split_cell(cell)["budget"]
            labels.append(f"{name}\nF_max {mean_f:.0f} N")
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.4))
    for ax, data, ylabel, ref in ((axes[0], over, "peak contact - F_max [N]", 0.0),
                                  (axes[1], ratio, "peak contact / F_max", 1.0)):
        ax.boxplot(data, showfliers=True)
        ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=7)
        ax.axhline(ref, color="black", lw=0.8)
        ax.set_ylabel(ylabel)
    fig.suptitle("clamp fidelity per budget (fragile ABS gear, Franka hand): the contact against the ceiling")
    fig.tight_layout()
    path = out / "fig_overshoot.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _succeeded(record: dict[str, Any]) -> bool:
    """Seated and not broken (:mod:`.metrics`' success)."""
    return completed(record["control"]) and not record["verdict"]["broken"]


def _outcome_rows(run: Run) -> list[tuple[str, figures.CellOutcome]]:
    """Every cell of every sweep with its counts, labelled with its group when the run has several."""
    out = []
    for s in run.sweeps.values():
        for r in s.rows:
            label = s.label(r["cell"]) if len(run.sweeps) == 1 else f"{s.name}: {s.label(r['cell'])}"
            counts = (int(r[k] or 0) for k in ("episodes", "success", "breaks", "timeouts"))  # none of no episodes
            out.append((r["cell"], figures.CellOutcome(label, *counts)))
    return out


def _outcomes_section(run: Run) -> list[str]:
    """A row per cell: its success, breaks and timeouts as counts with their 95 % Wilson intervals."""
    def cell(k: int, n: int) -> str:
        return f"{k}/{n} ({_interval(k, n)})"

    rows = [[c.label, c.episodes, *(cell(c.count(o), c.episodes) for o, _ in figures.OUTCOMES)]
            for _, c in _outcome_rows(run)]
    if not rows:
        return []
    return ["## Outcomes per cell", "", "Counts of the cell's episodes, in brackets the 95 % Wilson score interval of "
            "the rate (`forgeplus_eval/intervals.py`). Success: seated and not broken.", "",
            *_md_table(["cell", "episodes", "success", "breaks", "timeouts"], rows), ""]


def _fig_outcomes(run: Run, out: Path) -> Path | None:
    cells = [c for _, c in _outcome_rows(run)]
    return figures.fig_cell_outcomes(cells, out / "fig_outcomes.png") if cells else None


def _fig_peaks(run: Run, out: Path) -> Path | None:
    peaks = [figures.EpisodePeak(s.label(r["cell"]) if len(run.sweeps) == 1 else f"{s.name}: {s.label(r['cell'])}",
                                 float(r["verdict"]["peak_contact_n"]), float(r["f_max_n"]),
                                 float(r["verdict"]["f_break_n"]), bool(r["verdict"]["broken"]))
             for s in run.sweeps.values() for r in s.records]
    return figures.fig_peak_against_budget(peaks, out / "fig_peaks.png") if peaks else None


@dataclass
class Chosen:
    title: str
    sweep: Sweep
    record: dict[str, Any]
    names_cell: bool = False  # the title names the cell already

    @property
    def bag(self) -> Path:
        return self.sweep.folder / str(self.record["bag"])

    def caption(self) -> str:
        r, v = self.record, self.record["verdict"]
        outcome = "BROKEN" if v["broken"] else "seated" if completed(r["control"]) else "not seated"
        what = f"{self.title}, seed {r['seed']}" if self.names_cell else f"{self.title}: {r['cell']} seed {r['seed']}"
        return f"{what} ({outcome}, decisions {[d['action'] for d in r['control']['decisions']] or '-'})"


def _choose_per_cell(run: Run) -> list[Chosen]:
    """An episode per cell (the first :data:`TRACES_PER_SWEEP` cells of each sweep): a break, else a
    failure (neither seated nor broken, or seated on a broken part), else a recovery, else the first."""
    wants: tuple[tuple[str, Callable[[dict[str, Any]], bool]], ...] = (
        ("a break", lambda r: bool(r["verdict"]["broken"])), ("a failure", lambda r: not _succeeded(r)),
        ("a recovery", lambda r: bool(r["control"]["decisions"])), ("an episode", lambda r: True))
    out = []
    for s in run.sweeps.values():
        for row in s.rows[:TRACES_PER_SWEEP]:
            records = [r for r in s.records if r["cell"] == row["cell"]]
            for what, want in wants:
                pick = next((r for r in records if want(r)), None)
                if pick is not None:
                    out.append(Chosen(f"{what} in {s.label(row['cell'])}", s, pick, names_cell=True))
                    break
    return out


def _choose(run: Run) -> list[Chosen]:
    """Of a preset: a clean seat, a regrasp recovery, a press-harder break, an oracle break (those the
    run has); of a sweep, or of a preset with none of these: an episode per cell (:func:`_choose_per_cell`)."""
    if run.preset is None:
        return _choose_per_cell(run)

    def first(group: str, cell_part: dict[str, str], want: Any) -> dict[str, Any] | None:
        s = run.group(group)
        for r in (s.records if s else []):
            parts = split_cell(r["cell"])
            if all(parts.get(k) == v for k, v in cell_part.items()) and want(r):
                return r
        return None

    picks = [
        ("a clean seat (fragile gear, Franka hand)", "clean-gear-pinned",
         {"gripper": "franka_hand", "object_class": "abs_gear"},
         _succeeded),
        ("a regrasp recovery (slip, 2F-140)", "recovery-2f140", {"recovery": "supervisor"},
         lambda r: _succeeded(r) and any(d["action"] == "regrasp" for d in r["control"]["decisions"])),
        ("a regrasp recovery (slip, Franka hand)", "recovery-franka", {"recovery": "supervisor"},
         lambda r: _succeeded(r) and any(d["action"] == "regrasp" for d in r["control"]["decisions"])),
        ("a press-harder break (slip, Franka hand)", "recovery-franka", {"recovery": "press_harder"},
         lambda r: r["verdict"]["broken"]),
        ("a press-harder episode (slip, 2F-140)", "recovery-2f140", {"recovery": "press_harder"}, lambda r: True),
        ("an oracle-budget break", "budget", {"budget": "oracle"}, lambda r: r["verdict"]["broken"]),
        ("a physical-slip break (Franka hand)", "recovery-physical-slip",
         {"gripper": "franka_hand", "recovery": "none"}, lambda r: r["verdict"]["broken"]),
        ("a rim-wedge recovery (glass bottle)", "bottle-recovery",
         {"object_class": "glass_bottle", "recovery": "supervisor"},
         lambda r: _succeeded(r) and bool(r["control"]["decisions"])),
    ]
    out = []
    for title, group, part, want in picks:
        r = first(group, part, want)
        s = run.group(group)
        if r is not None and s is not None:
            out.append(Chosen(title, s, r))
    return out or _choose_per_cell(run)


def _fig_traces(chosen: list[Chosen], out: Path) -> Path | None:
    """The chosen episodes' force traces (:func:`.figures.fig_force_traces`), each read from its bag
    and its journal record; an episode whose bag is gone or unreadable is named and left out."""
    traces = []
    for c in chosen:
        try:
            traces.append(figures.read_force_trace(c.bag, c.record, c.caption()))
        except BagError as err:
            print(f"report: no trace of {c.title}: {err}", file=sys.stderr)
    return figures.fig_force_traces(traces, out / "fig_traces.png") if traces else None


def _videos(chosen: list[Chosen], out: Path) -> dict[str, Path]:
    """Each chosen episode rendered by ``python -m forgeplus_eval.render`` (a process of its own:
    MuJoCo's GL backend is chosen when it is imported, and this process imported it already)."""
    made: dict[str, Path] = {}
    (out / "videos").mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    for i, c in enumerate(chosen, 1):
        name = re.sub(r"[^a-z0-9]+", "_", c.title.lower()).strip("_") + ".mp4"
        path = out / "videos" / name
        sidecar = path.with_suffix(".json")
        if path.exists() and sidecar.exists() and json.loads(sidecar.read_text()).get("bag") == str(c.bag):
            made[c.title] = path  # rendered from this bag by an earlier report: kept
            continue
        print(f"report: rendering [{i}/{len(chosen)}] {c.title} -> {path}", file=sys.stderr, flush=True)
        cmd = [sys.executable, "-m", "forgeplus_eval.render", str(c.bag), "--out", str(path), "--fps", "15"]
        if subprocess.run(cmd, env=env, check=False).returncode == 0:
            made[c.title] = path
    return made


# ---- provenance -----------------------------------------------------------------------------

def _provenance(run: Run) -> list[str]:
    lines = ["## Configuration, code and checkpoints", ""]
    if run.preset:
        lines.append(f"Preset `{run.preset['preset']}` at scale `{run.preset['scale']}`, wall time "
                     f"{run.preset['wall_s'] / 60:.1f} min.")
        lines.append("")
    versions = sorted({p["code_version"] for s in run.sweeps.values() for p in s.provenance})
    lines.append(f"Code version(s): {', '.join(f'`{v}`' for v in versions) or 'not recorded'}.")
    notes = sorted({s.doc["config"].get("policy_note", "") for s in run.sweeps.values()})
    hashes = sorted({f"{m.group(1)} (sha256 {m.group(2)})" for n in notes
                     for m in re.finditer(r"checkpoints/([\w.]+\.pt) \(sha256 ([0-9a-f]+)", n)})
    lines += [f"Checkpoints: {', '.join(hashes) or 'none (expert)'}.", ""]
    rows = []
    for s in run.sweeps.values():
        cfg, timing = s.doc["config"], s.doc.get("timing", {})
        rows.append([s.name, len(s.rows), len(s.records), cfg.get("backend"), cfg.get("model") or "-",
                     cfg.get("step_cap_s"), cfg.get("seed"), cfg.get("graph"), timing.get("runner", "-"),
                     _pm(timing.get("wall_s", 0) / 60, 1), _pm(timing.get("episodes_per_min"), 1),
                     " ".join(f"{k}: {v['f_max_n']:g} N{'' if v['valid'] else ' (fail-safe)'}"
                              for k, v in s.doc.get("budgets", {}).items()) or "-"])
    lines += _md_table(["group", "cells", "episodes", "backend", "model", "step cap s", "first seed", "graph",
                        "runner", "wall min", "episodes/min", "budget setter's F_max"], rows)
    return [*lines, ""]


# ---- the report -----------------------------------------------------------------------------

def _extra_tables(run: Run) -> list[str]:
    lines: list[str] = []
    for stem, full, title in (
            ("identity/identity_robustness_summary.md", "identity/identity_robustness.md",
             "Identity robustness of the budget setter"),
            ("counterfactual/counterfactual.md", "counterfactual/counterfactual_failures.md",
             "Counterfactual replay of the recovery failures"),
            ("suite.md", "suite.csv", "The recovery suite: fault family x selector"),
            ("oracle/oracle.md", "oracle/oracle.jsonl", "The oracle: what would have worked at each decision point")):
        path = run.folder / stem
        if path.exists():
            body = re.sub(r"^# .*\n+", "", path.read_text().strip() + "\n").replace("\n## ", "\n### ").strip()
            lines += [f"## {title}", "", body, "",
                      f"Every row: `{run.folder / full}`.", ""]
    return lines


def _metric_tables(run: Run) -> list[str]:
    lines = ["## Every cell: the seven metrics", "", "Definitions: `forgeplus_eval/metrics.py`. The same numbers "
             "come out of `python -m forgeplus_eval.replay` on the bags alone. `<rate>_ci95`: the rate's 95 % Wilson "
             "interval (`_lo` and `_hi` columns in the csv).", ""]
    all_rows = []
    for s in run.sweeps.values():
        shown = [with_intervals({c: r.get(c) for c in METRIC_COLUMNS}) for r in s.rows]  # older rows: from counts
        lines += [f"### {s.name}", "", *_md_table(md_columns(METRIC_COLUMNS),
                                                  [[md_value(r, c) for c in md_columns(METRIC_COLUMNS)]
                                                   for r in shown]), ""]
        all_rows += with_run(s.rows, s.doc["config"])  # a cell is its name and its sweep's flow, backend, model
    transfer = transfer_rows(all_rows)
    if transfer:
        lines += ["## Cross-gripper transfer (metric 7)", "",
                  "The same cell on both grippers: the same name, flow, backend and model (backend `unused`: a cell "
                  "that asks no supervisor, whichever backend its sweep named).", "",
                  *_md_table(md_columns(TRANSFER_COLUMNS),
                             [[md_value(r, c) for c in md_columns(TRANSFER_COLUMNS)] for r in transfer]), ""]
    return lines


def write_report(results: Path, out: Path, videos: bool = False) -> Path:
    """Write ``report.md``, its figures and ``report.html`` for ``results`` into ``out``."""
    run = load_run(results)
    out.mkdir(parents=True, exist_ok=True)
    paper = _paper()
    chosen = _choose(run)
    drawn = [(t, p) for t, p in (("Recovery sweep", _fig_recovery(run, paper, out)),
                                 ("Clamp fidelity per budget", _fig_overshoot(run, out)),
                                 ("Outcomes per cell", _fig_outcomes(run, out)),
                                 ("Peak contact per episode against F_max and F_break", _fig_peaks(run, out)),
                                 ("Force traces of chosen episodes", _fig_traces(chosen, out))) if p is not None]
    made = _videos(chosen, out) if videos else {}
    lines = [f"# forgeplus report: {results}", "",
             "Numbers of this world (MuJoCo, the learned default skill unless the configuration says otherwise) "
             "beside the paper's. Results are findings, not targets.", ""]
    lines += [*_gates_section(run, paper), *_budget_section(run, paper), *_recovery_section(run, paper),
              *_bottle_section(run, paper), *_pairs_section(run), *_outcomes_section(run), *_extra_tables(run)]
    lines += ["## Figures", ""] + [f"![{t}]({p.name})\n" for t, p in drawn]
    if chosen:
        lines += ["## Chosen episodes", ""]
        for c in chosen:
            link = f" - [video]({made[c.title].relative_to(out)})" if c.title in made else ""
            lines.append(f"- {c.title}: `{c.bag}`{link}")
        lines.append("")
    lines += [*_metric_tables(run), *_provenance(run)]
    md = out / "report.md"
    md.write_text("\n".join(lines) + "\n")
    _write_html(md, out / "report.html")
    return md


def _write_html(md: Path, html: Path) -> None:
    """``report.md`` as one self-contained HTML file: the figures inlined as data URIs."""
    from markdown_it import MarkdownIt

    body = MarkdownIt("commonmark").enable("table").render(md.read_text())

    def inline(m: re.Match[str]) -> str:
        src = md.parent / m.group(1)
        if not src.is_file() or src.suffix != ".png":
            return m.group(0)
        return f'src="data:image/png;base64,{base64.b64encode(src.read_bytes()).decode()}"'

    body = re.sub(r'src="([^"]+)"', inline, body)
    style = ("body{font-family:sans-serif;max-width:1200px;margin:2em auto;font-size:14px}"
             "table{border-collapse:collapse;font-size:12px;margin-bottom:1em}td,th{border:1px solid #ccc;"
             "padding:2px 6px}img{max-width:100%}code{font-size:12px}")
    html.write_text(f"<!doctype html><html><head><meta charset='utf-8'><title>forgeplus report</title>"
                    f"<style>{style}</style></head><body>{body}</body></html>\n")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m forgeplus_eval.report", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("results", type=Path, help="a preset's or a sweep's --out")
    p.add_argument("--out", type=Path, default=None, help="where the report goes (default RESULTS/report)")
    p.add_argument("--videos", action="store_true", help="also render the chosen episodes from their bags")
    args = p.parse_args(argv)
    try:
        md = write_report(args.results, args.out or args.results / "report", args.videos)
    except EvalError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    files = sorted(p.name for p in md.parent.iterdir() if p.is_file())
    print(f"report: {md} and {md.with_suffix('.html').name} ({', '.join(files)})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
