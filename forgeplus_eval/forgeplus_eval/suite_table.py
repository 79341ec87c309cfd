"""The recovery suite's table: fault family x selector, success / breaks / timeouts with intervals.

    .venv/bin/python -m forgeplus_eval.suite_table RESULTS [--out DIR]

``RESULTS`` is a sweep's ``--out`` or a preset's (``--preset recovery-suite``: its groups). A row
per fault family, gripper, object class and step cap; a column per selector (the cell's recovery; the
supervisor's named by its backend, and the local model's rows by their group). Each entry is
``k/n`` with its Wilson 95% interval. Selectors that ran a family on the same seeds met the same
parts (the same ``F_break`` draws), so each is compared with the supervisor as pairs (the exact
McNemar test, :mod:`.pairs`); a difference is called significant at p < 0.05 only. A family's
pooled row (gripper and class ``all``) sums its rows' counts and their discordant pairs (each
pair still one seed of one gripper and class), so a family run at a few episodes per cell is
still tested on all of them.

Written to ``suite.md``, ``suite.csv`` and ``suite.json`` in ``--out`` (default ``RESULTS``).
"""
from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from forgeplus_control.episode import episode_default

from .errors import EvalError
from .files import write_atomic
from .intervals import wilson_interval
from .metrics import EpisodeFacts, facts_from_record, selector_name
from .pairs import ALPHA, PairedComparison, mcnemar_exact, pair_by_seed
from .tables import write_tables

__all__ = ["SuiteEpisode", "main", "read_suite", "suite_rows"]

RATES = ("success", "breaks", "timeouts")


class SuiteEpisode:
    """One episode of the suite: its row (family, gripper, class), its selector, its facts."""

    def __init__(self, row: tuple[str, str, str, float], selector: str, facts: EpisodeFacts,
                 fault: Mapping[str, Any]) -> None:
        self.row, self.selector, self.facts, self.fault = row, selector, facts, dict(fault)


def read_suite(results: Path) -> list[SuiteEpisode]:
    """Every episode of the sweeps under ``results``."""
    from .sweep_results import read_journal

    folders = [results] if (results / "journal.jsonl").exists() else sorted(p.parent for p in results.glob("*/journal.jsonl"))
    if not folders:
        raise EvalError(f"{results} holds no sweep (no journal.jsonl in it or in a folder of it)")
    out = []
    for folder in folders:
        config = json.loads((folder / "sweep.json").read_text())["config"]
        for rec in read_journal(folder / "journal.jsonl"):
            vconf = rec["verdict"]["config"]
            fault = rec["control"].get("fault") or {"family": vconf["disturbance"]}
            row = (str(fault.get("family", vconf["disturbance"])), str(vconf["gripper"]), str(vconf["object_class"]),
                   float(config.get("step_cap_s") or episode_default("step_cap_s")))
            out.append(SuiteEpisode(row, selector_name(str(rec["cell"]), config),
                                    facts_from_record(str(rec["cell"]), rec), fault))
    return out


def _counts(facts: list[EpisodeFacts]) -> dict[str, int]:
    return {"episodes": len(facts), "success": sum(f.succeeded for f in facts), "breaks": sum(f.broken for f in facts),
            "timeouts": sum(f.timed_out for f in facts)}


def suite_rows(episodes: Iterable[SuiteEpisode], reference: str | None = None) -> tuple[list[dict[str, Any]], list[str]]:
    """A row per (family, gripper, class) and selector: counts, rates with intervals, and the paired
    comparison of success with ``reference`` (default: the supervisor's selector, if one ran)."""
    cells: dict[tuple[tuple[str, str, str, float], str], list[EpisodeFacts]] = defaultdict(list)
    for e in episodes:
        cells[(e.row, e.selector)].append(e.facts)
    selectors = sorted({s for _, s in cells}, key=lambda s: (not s.startswith("supervisor"), s))
    ref = reference if reference is not None else next((s for s in selectors if s.startswith("supervisor")), None)
    rows = []
    pooled: dict[tuple[str, float, str], dict[str, Any]] = {}
    for (row, selector), facts in sorted(cells.items(), key=lambda kv: (kv[0][0], selectors.index(kv[0][1]))):
        out = _row(row, selector, _counts(facts))
        total = pooled.setdefault((row[0], row[3], selector), {"episodes": 0, "success": 0, "breaks": 0, "timeouts": 0,
                                                                "pairs": [0, 0, 0], "break_pairs": [0, 0, 0]})
        for key in ("episodes", *RATES):
            total[key] += out[key]
        if ref is not None and selector != ref and (row, ref) in cells:
            success, breaks = (_discordant(pair_by_seed(facts, cells[(row, ref)], outcome))
                               for outcome in (lambda f: f.succeeded, lambda f: f.broken))
            _set_pairs(out, success, breaks)
            total["pairs"] = [a + b for a, b in zip(total["pairs"], success)]
            total["break_pairs"] = [a + b for a, b in zip(total["break_pairs"], breaks)]
        rows.append(out)
    for (fam, cap, selector), total in sorted(pooled.items(), key=lambda kv: (kv[0][0], kv[0][1], selectors.index(kv[0][2]))):
        out = _row((fam, "all", "all", cap), selector, {k: total[k] for k in ("episodes", *RATES)})
        if selector != ref and total["pairs"][2]:
            _set_pairs(out, tuple(total["pairs"]), tuple(total["break_pairs"]))
        rows.append(out)
    return rows, selectors


def _row(row: tuple[str, str, str, float], selector: str, c: Mapping[str, int]) -> dict[str, Any]:
    out: dict[str, Any] = {"family": row[0], "gripper": row[1], "object_class": row[2], "step_cap_s": row[3],
                           "selector": selector, **c}
    for rate in RATES:
        lo, hi = wilson_interval(c[rate], c["episodes"])
        out[rate + "_rate"] = round(c[rate] / c["episodes"], 3)
        out[rate + "_rate_ci95_lo"], out[rate + "_rate_ci95_hi"] = round(lo, 3), round(hi, 3)
    out["vs_reference"], out["p_value"] = None, None
    out["breaks_vs_reference"], out["breaks_p_value"] = None, None
    return out


def _discordant(pair: PairedComparison) -> tuple[int, int, int]:
    """``(only this, only the reference, pairs)`` of a paired comparison."""
    return pair.only_a, pair.only_b, pair.pairs


def _set_pairs(out: dict[str, Any], success: tuple[int, ...], breaks: tuple[int, ...]) -> None:
    """``(only this, only the reference, pairs)`` of success and of breaks, and their exact McNemar p."""
    out["vs_reference"] = f"{success[0]}:{success[1]} of {success[2]}"
    out["p_value"] = round(mcnemar_exact(success[0], success[1]), 4)
    out["breaks_vs_reference"] = f"{breaks[0]}:{breaks[1]} of {breaks[2]}"
    out["breaks_p_value"] = round(mcnemar_exact(breaks[0], breaks[1]), 4)


def _entry(r: Mapping[str, Any], rate: str) -> str:
    return f"{r[rate]}/{r['episodes']} ({r[rate + '_rate_ci95_lo']:.2f}-{r[rate + '_rate_ci95_hi']:.2f})"


def _markdown(rows: list[dict[str, Any]], selectors: list[str]) -> str:
    by: dict[tuple[str, str, str, float], dict[str, dict[str, Any]]] = defaultdict(dict)
    for r in rows:
        by[(r["family"], r["gripper"], r["object_class"], r["step_cap_s"])][r["selector"]] = r
    ref = next((s for s in selectors if s.startswith("supervisor")), None)
    lines = ["# The recovery suite: fault family x selector", "",
             "Each entry: k/n episodes (Wilson 95% interval). Success and breaks are paired with the supervisor's on "
             "the same seeds (the same F_break draws): [only-this:only-supervisor of the pairs, exact McNemar p]; `*` "
             f"where p < {ALPHA:g}, elsewhere the difference is not significant.", ""]
    for rate in RATES:
        lines += [f"## {rate}", "", "| fault | gripper | class | step cap s | " + " | ".join(selectors) + " |",
                  "|---|---|---|---|" + "---|" * len(selectors)]
        for key in sorted(by, key=lambda k: (k[0], k[1] == "all", k)):  # a family's pooled row last
            entries = []
            for s in selectors:
                cell = by[key].get(s)
                if cell is None:
                    entries.append("-")
                    continue
                mark = ""
                key_vs, key_p = {"success": ("vs_reference", "p_value"),
                                 "breaks": ("breaks_vs_reference", "breaks_p_value")}.get(rate, ("", ""))
                if key_p and cell[key_p] is not None:
                    mark = f" [{cell[key_vs]}, p={cell[key_p]:.3g}{' *' if cell[key_p] < ALPHA else ''}]"
                entries.append(_entry(cell, rate) + mark)
            lines.append(f"| {key[0]} | {key[1]} | {key[2]} | {key[3]:g} | " + " | ".join(entries) + " |")
        lines.append("")
    if ref is None:
        lines.append("(no supervisor row: no paired comparison)")
    return "\n".join(lines) + "\n"


def write_suite(results: Path, out: Path | None = None) -> list[dict[str, Any]]:
    out = results if out is None else out
    out.mkdir(parents=True, exist_ok=True)
    rows, selectors = suite_rows(read_suite(results))
    columns = ["family", "gripper", "object_class", "step_cap_s", "selector", "episodes", "success", "breaks", "timeouts",
               *(c for rate in RATES for c in (rate + "_rate", rate + "_rate_ci95_lo", rate + "_rate_ci95_hi")),
               "vs_reference", "p_value", "breaks_vs_reference", "breaks_p_value"]
    write_tables(out, "suite", columns, rows)
    write_atomic(out / "suite.md", _markdown(rows, selectors))
    write_atomic(out / "suite.json", json.dumps({"selectors": selectors, "rows": rows}, indent=1))
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m forgeplus_eval.suite_table", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("results", type=Path)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    try:
        write_suite(args.results, args.out)
    except EvalError as err:
        print(f"suite_table: {err}", file=sys.stderr)
        return 2
    print(((args.out or args.results) / "suite.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
