"""The learned skills' gates, force response and slip runs, as files (issues 12 and 13).

    .venv/bin/python benchmarks/skill_gates.py --out results/skill                  # everything
    .venv/bin/python benchmarks/skill_gates.py --out /tmp/s --only force --episodes-force 4

Runs ``forgeplus_eval.gate`` (in this process, cell after cell) on seeds no training run
used (7200 on; training seeds start at 100000) with the policy of ``--policy`` (default:
the registered ``learned`` checkpoint of each gripper), and writes every gate's JSON report
under ``--out`` plus ``report.md`` (the tables) and ``report.json`` (their rows), rewritten
after every cell, with progress and an ETA on stderr:

- ``clean``: both grippers x both classes at the class budget, pinned (``--episodes-clean``,
  256 by default) and table pick (``--episodes-pick``, 64);
- ``force``: the ABS gear, clean and pinned, at ``--f-max`` 5, 10, 20, 33, 60, 120 N on each
  gripper (``--episodes-force``, 16): seated, broken, peak contact, peak command;
- ``slip``: the tilted slip (``slip_tilt``) with recovery none, regrasp, reasoned and
  press_harder on each gripper (``--episodes-slip``, 16);
- ``bottle``: the bottle into the rack, both grippers x both classes at the class budget,
  pinned (``--episodes-bottle``, 64).

Every row counts the bad releases (opened before the seat, or the part not standing
seated after) and the contact force when the release fired.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from forgeplus_eval.gate import parse_request, run_gate
from forgeplus_sim.config import GRIPPERS

CLASSES = ("abs_gear", "steel_gear")
BOTTLE_CLASSES = ("glass_bottle", "robust_bottle")
SECTIONS = ("clean", "bottle", "force", "slip")
FORCES_N = (5.0, 10.0, 20.0, 33.0, 60.0, 120.0)
RECOVERIES = ("none", "regrasp", "reasoned", "press_harder")
PAPER = {"abs_gear/pinned": "15.9 mean", "abs_gear/table_pick": "5.4 mean", "steel_gear/pinned": "35.6 / 57.6 (mean / p95)"}


def _cells(args: argparse.Namespace) -> list[tuple[str, str, list[str]]]:
    """(section, name, gate arguments) of every gate to run."""
    out: list[tuple[str, str, list[str]]] = []
    base = ["--policy", args.policy, "--seed", str(args.seed)]
    if "clean" in args.only:
        for g in args.grippers:
            for c in CLASSES:
                for flow, n in (("pinned", args.episodes_clean), ("table_pick", args.episodes_pick)):
                    out.append(("clean", f"{g}/{c}/{flow}",
                                [*base, "--gripper", g, "--object-class", c, "--flow", flow, "--episodes", str(n)]))
    if "bottle" in args.only:
        for g in args.grippers:
            for c in BOTTLE_CLASSES:
                out.append(("bottle", f"{g}/{c}/pinned", [*base, "--task", "bottle", "--gripper", g, "--object-class",
                                                         c, "--episodes", str(args.episodes_bottle)]))
    if "force" in args.only:
        for g in args.grippers:
            for f in FORCES_N:
                out.append(("force", f"{g}/abs_gear/{f:g}N",
                            [*base, "--gripper", g, "--object-class", "abs_gear", "--f-max", str(f),
                             "--episodes", str(args.episodes_force)]))
    if "slip" in args.only:
        for g in args.grippers:
            for r in RECOVERIES:
                out.append(("slip", f"{g}/slip_tilt/{r}",
                            [*base, "--gripper", g, "--disturbance", "slip_tilt", "--recovery", r,
                             "--episodes", str(args.episodes_slip)]))
    return out


def _row(section: str, name: str, report: dict[str, Any]) -> dict[str, Any]:
    t = report["totals"]
    eps = report["episodes"]
    row = {"section": section, "cell": name, "policy": report["config"]["policy_note"],
           "f_max_n": report["config"]["f_max_n"], "episodes": t["episodes"], "seated": t["seated"],
           "broken": t["breaks"], "timeouts": t["timeouts"], "over_budget": t["over_budget"],
           "peak_mean_n": round(t["peak_contact_n"]["mean"], 1), "peak_p95_n": round(t["peak_contact_n"]["p95"], 1),
           "peak_max_n": round(t["peak_contact_n"]["max"], 1),
           "peak_command_max_n": round(max(float(e["peak_command_n"]) for e in eps), 1),
           "attempts_mean": round(t["attempts_mean"], 2),
           "bad_releases": t["bad_releases"], "early_releases": t["early_releases"],
           "releases_not_seated_after": t["releases_not_seated_after"],
           "release_mean_n": round(t["release_contact_n"]["mean"], 1) if t["release_contact_n"] else "",
           "release_max_n": round(t["release_contact_n"]["max"], 1) if t["release_contact_n"] else "",
           "actions": sorted({d["action"] for e in eps for d in e["decisions"]})}
    parts = name.split("/")
    if section == "clean":
        row["paper_peak_n"] = PAPER.get(f"{parts[1]}/{parts[2]}", "")
    return row


def _markdown(rows: list[dict[str, Any]]) -> str:
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    lines = [*(f"Policy: {p}" for p in policies), ""]
    cols = ("cell", "f_max_n", "episodes", "seated", "broken", "timeouts", "over_budget", "peak_mean_n", "peak_p95_n",
            "peak_max_n", "peak_command_max_n", "bad_releases", "early_releases", "release_mean_n", "release_max_n",
            "attempts_mean", "actions", "paper_peak_n")
    for section in SECTIONS:
        part = [r for r in rows if r["section"] == section]
        if not part:
            continue
        lines += [f"## {section}", "", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        lines += ["| " + " | ".join(str(r.get(c, "")) for c in cols) + " |" for r in part]
        lines.append("")
    return "\n".join(lines)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--policy", default="learned", help="learned (each gripper's registered checkpoint), expert, "
                                                      "or a checkpoint path (then name its one gripper)")
    p.add_argument("--grippers", nargs="+", default=list(GRIPPERS), choices=GRIPPERS)
    p.add_argument("--seed", type=int, default=7200)
    p.add_argument("--only", nargs="+", default=list(SECTIONS), choices=SECTIONS)
    p.add_argument("--episodes-clean", type=int, default=256)
    p.add_argument("--episodes-pick", type=int, default=64)
    p.add_argument("--episodes-bottle", type=int, default=64)
    p.add_argument("--episodes-force", type=int, default=16)
    p.add_argument("--episodes-slip", type=int, default=16)
    args = p.parse_args()
    cells = _cells(args)
    args.out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    for k, (section, name, gate_args) in enumerate(cells):
        path = args.out / section / (name.replace("/", "-") + ".json")
        report = run_gate(parse_request([*gate_args, "--json", str(path)]), progress=False)
        rows.append(_row(section, name, report))
        (args.out / "report.json").write_text(json.dumps(rows, indent=1))
        (args.out / "report.md").write_text(_markdown(rows))
        done = time.perf_counter() - t0
        r = rows[-1]
        print(f"[{k + 1}/{len(cells)}] {section} {name}: {r['seated']}/{r['episodes']} seated, {r['broken']} broken, "
              f"peak {r['peak_mean_n']}/{r['peak_p95_n']}/{r['peak_max_n']} N; {done:.0f} s, "
              f"ETA {done / (k + 1) * (len(cells) - k - 1):.0f} s", file=sys.stderr, flush=True)
    print(_markdown(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
