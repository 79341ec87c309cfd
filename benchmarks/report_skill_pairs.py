"""Two skills under the same selectors, on the same parts: a table of pairs (issue 25's ablation).

    .venv/bin/python benchmarks/report_skill_pairs.py --a registered SWEEP [SWEEP ...] \
        --b ablation SWEEP [SWEEP ...] --out docs/results/ablation-no-tilt-refusal/pairs.md

Each ``SWEEP`` is a sweep's ``--out`` (its ``sweep.json``); the episodes of skill A are those of
the ``--a`` sweeps, skill B's those of the ``--b`` sweeps. A cell is named without its budget
(recovery, gripper, class, fault), and an episode is paired with the other skill's episode of
the same cell and seed: the same part, fault draw and ``F_break`` (checked). A later sweep's
episode of a cell and seed replaces an earlier one's. A row per fault family and
selector, pooled over grippers and classes: success, breaks and timeouts of each skill with
Wilson 95% intervals, and the discordant pairs of each (only A : only B) with the exact McNemar
p. Which policy each sweep ran is printed from its ``config``.
"""
from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

from forgeplus_eval.intervals import wilson_interval
from forgeplus_eval.metrics import EpisodeFacts, split_cell
from forgeplus_eval.pairs import PairedComparison, mcnemar_exact, pair_by_seed
from forgeplus_eval.suite_table import read_suite

OUTCOMES = {"success": lambda f: f.succeeded, "broken": lambda f: f.broken, "timed_out": lambda f: f.timed_out}
Cell = tuple[str, str, str, str]  # (fault family, selector, gripper, class): the cell without its budget


def _episodes(sweeps: list[Path]) -> tuple[dict[Cell, dict[int, EpisodeFacts]], list[str]]:
    """Each cell's episodes by seed (a later sweep's episode of a cell and seed replaces an
    earlier one's), and each sweep's policy line."""
    out: dict[Cell, dict[int, EpisodeFacts]] = defaultdict(dict)
    policies = []
    for sweep in sweeps:
        policies.append(f"{sweep}: policy {json.loads((sweep / 'sweep.json').read_text())['config'].get('policy')}")
        for e in read_suite(sweep):
            family, gripper, object_class, _cap = e.row
            out[family, split_cell(e.facts.cell)["recovery"], gripper, object_class][e.facts.seed] = e.facts
    return out, policies


def _rate(k: int, n: int) -> str:
    lo, hi = wilson_interval(k, n)
    return f"{k}/{n} ({lo:.2f}-{hi:.2f})"


def table(a_name: str, a: dict[Cell, dict[int, EpisodeFacts]], b_name: str,
          b: dict[Cell, dict[int, EpisodeFacts]]) -> list[str]:
    """A row per fault family, selector and outcome, pooled over the cells both skills ran:
    each cell's episodes paired by seed (:func:`forgeplus_eval.pairs.pair_by_seed`)."""
    rows: dict[tuple[str, str], list[Cell]] = defaultdict(list)
    for cell in sorted(set(a) & set(b)):
        rows[cell[0], cell[1]].append(cell)
    pairs = sum(pair_by_seed(a[c].values(), b[c].values()).pairs for c in set(a) & set(b))
    lines = [f"Pairs: {pairs} episodes that both skills ran (same cell and seed).", "",
             f"| fault | selector | outcome | {a_name} | {b_name} | only {a_name} : only {b_name} | p |",
             "|---|---|---|---|---|---|---|"]
    for (fault, recovery), cells in sorted(rows.items()):
        for outcome, counts in OUTCOMES.items():
            per_cell: list[PairedComparison] = [pair_by_seed(a[c].values(), b[c].values(), counts) for c in cells]
            n = sum(p.pairs for p in per_cell)
            only_a, only_b = sum(p.only_a for p in per_cell), sum(p.only_b for p in per_cell)
            lines.append(f"| {fault} | {recovery} | {outcome} | {_rate(sum(p.successes_a for p in per_cell), n)} | "
                         f"{_rate(sum(p.successes_b for p in per_cell), n)} | {only_a} : {only_b} | "
                         f"{mcnemar_exact(only_a, only_b):.3g} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--a", nargs="+", required=True, metavar="NAME_THEN_SWEEPS")
    p.add_argument("--b", nargs="+", required=True, metavar="NAME_THEN_SWEEPS")
    p.add_argument("--out", type=Path, default=None, help="write the table here as well")
    args = p.parse_args(argv)
    a, a_pol = _episodes([Path(s) for s in args.a[1:]])
    b, b_pol = _episodes([Path(s) for s in args.b[1:]])
    text = "\n".join([f"# {args.a[0]} against {args.b[0]}, on the same parts", "",
                      *(f"- {args.a[0]}: {line}" for line in a_pol), *(f"- {args.b[0]}: {line}" for line in b_pol), "",
                      *table(args.a[0], a, args.b[0], b)]) + "\n"
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
