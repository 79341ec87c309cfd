"""Two skills under the same selectors, on the same parts: a table of pairs (issue 25's ablation).

    .venv/bin/python benchmarks/report_skill_pairs.py --a registered SWEEP [SWEEP ...] \
        --b ablation SWEEP [SWEEP ...] --out docs/results/ablation-no-tilt-refusal/pairs.md

Each ``SWEEP`` is a sweep's ``--out`` (its ``sweep.json``); the episodes of skill A are those of
the ``--a`` sweeps, skill B's those of the ``--b`` sweeps. A cell is named without its budget
(recovery, gripper, class, fault), and an episode is paired with the other skill's episode of
the same cell and seed: the same part, fault draw and ``F_break``. A row per fault family and
selector, pooled over grippers and classes: success, breaks and timeouts of each skill with
Wilson 95% intervals, and the discordant pairs of each (only A : only B) with the exact McNemar
p. Which policy each sweep ran is printed from its ``config``.
"""
from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path
from typing import Any

from forgeplus_eval.intervals import wilson_interval
from forgeplus_eval.pairs import mcnemar_exact

OUTCOMES = ("success", "broken", "timed_out")


def _episodes(sweeps: list[Path]) -> tuple[dict[tuple[str, str, str, str, int], dict[str, bool]], list[str]]:
    """(recovery, gripper, class, fault, seed) -> outcomes, and each sweep's policy line."""
    out: dict[tuple[str, str, str, str, int], dict[str, bool]] = {}
    policies = []
    for sweep in sweeps:
        body = json.loads((sweep / "sweep.json").read_text())
        policies.append(f"{sweep}: policy {body['config'].get('policy')}")
        for e in body["episodes"]:
            _budget, recovery, gripper, object_class, fault = str(e["cell"]).split("-")
            v = e["verdict"]
            out[recovery, gripper, object_class, fault, int(e["seed"])] = {
                "success": bool(e["success"]), "broken": bool(v.get("broken")), "timed_out": bool(v.get("timed_out"))}
    return out, policies


def _rate(k: int, n: int) -> str:
    lo, hi = wilson_interval(k, n)
    return f"{k}/{n} ({lo:.2f}-{hi:.2f})"


def table(a_name: str, a: dict[Any, dict[str, bool]], b_name: str, b: dict[Any, dict[str, bool]]) -> list[str]:
    common = sorted(set(a) & set(b))
    rows: dict[tuple[str, str], list[Any]] = defaultdict(list)
    for key in common:
        recovery, _gripper, _cls, fault, _seed = key
        rows[fault, recovery].append(key)
    lines = [f"Pairs: {len(common)} episodes that both skills ran (same cell and seed).", "",
             f"| fault | selector | outcome | {a_name} | {b_name} | only {a_name} : only {b_name} | p |",
             "|---|---|---|---|---|---|---|"]
    for (fault, recovery), keys in sorted(rows.items()):
        for outcome in OUTCOMES:
            ka = sum(a[k][outcome] for k in keys)
            kb = sum(b[k][outcome] for k in keys)
            only_a = sum(a[k][outcome] and not b[k][outcome] for k in keys)
            only_b = sum(b[k][outcome] and not a[k][outcome] for k in keys)
            lines.append(f"| {fault} | {recovery} | {outcome} | {_rate(ka, len(keys))} | {_rate(kb, len(keys))} | "
                         f"{only_a} : {only_b} | {mcnemar_exact(only_a, only_b):.3g} |")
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
