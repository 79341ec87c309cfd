"""Probe: what the registered learned skill does under each recovery fault (measurement, no tuning).

    .venv/bin/python benchmarks/probes/probe_faults.py --out /tmp/faults-probe
    .venv/bin/python benchmarks/probes/probe_faults.py --out /tmp/fp --families stall --seeds 1   # a smoke
    .venv/bin/python benchmarks/probes/probe_faults.py --out /tmp/faults-probe --report

For each fault family (forgeplus_sim.config.DISTURBANCES, the ones added with
forgeplus_sim.faults) and each gripper: the task's fragile class at its class budget
(ABS gear 10 N, glass bottle 8.8 N), the registered learned skill, recovery none, the
gate's 30 s step cap, the pinned flow, seeds from 940000. Each episode runs as
``benchmarks/probes/probe_threading_limit.py`` runs it (its ``run_one``), and is classified by
its ``classify``: seated / hover / press / touch (see that docstring). The fault's record
(``StagingResult.fault``: the drawn magnitudes) is taken from a staging of the same
config and seed (staging is deterministic).

Every episode is appended to ``episodes.jsonl`` when it ends (a rerun skips the ones
there); ``table.md`` is rebuilt from that file alone after every episode.

The finding it backs: docs/findings-recovery.md, section 3; docs/findings-recovery.md, section 5.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from probe_threading_limit import CLASSES, POLICY_HELP, checkpoint_for, policy_lines, run_one

from forgeplus_control.budgets import default_budget_n
from forgeplus_control.episode import EpisodeSettings, episode_default
from forgeplus_control.policy import load_skill
from forgeplus_eval.files import write_atomic
from forgeplus_eval.provenance import append_run, code_version
from forgeplus_sim import World, default_config
from forgeplus_sim.staging import stage
from forgeplus_sim.config import GRIPPERS

FAMILIES = {"tilt": "gear", "grasp_offset": "gear", "aim_error": "gear", "stall": "gear",
            "rim_wedge": "bottle", "bottle_tilt": "bottle"}
FRAGILE = {"gear": "abs_gear", "bottle": "glass_bottle"}
SEED0 = 940_000
# the fault record's magnitude of each family (for the table's range column)
MAGNITUDE = {"tilt": "tilt_deg", "grasp_offset": "offset_mm", "aim_error": "aim_mm", "stall": "burr_height_mm",
             "rim_wedge": "aim_mm", "bottle_tilt": "tilt_deg"}


def load_records(out: Path) -> list[dict[str, Any]]:
    path = out / "episodes.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.exists() else []


def _range(values: list[float], digits: int = 1) -> str:
    return "-" if not values else f"{min(values):.{digits}f} .. {max(values):.{digits}f}"


def build_table(out: Path) -> str:
    """``table.md`` from ``episodes.jsonl`` under ``out``; returns the markdown."""
    recs = load_records(out)
    lines = ["# Recovery faults: the learned skill under each family", "", *policy_lines(recs),
             "`benchmarks/probes/probe_faults.py` (its docstring). Fragile class at its class budget, recovery none, step cap",
             "30 s, pinned flow. Counts are episodes; 'peak' is the episode's peak contact [N] (staging included);",
             "'magnitude' is the fault record's drawn value (signed); 'grip tilt' is |grip tilt| at the skill's first",
             "tick [deg] (truth); 'unseated height' the final part height over its seat [mm] of the unseated ones.", "",
             "| family | gripper | n | seated | hover | press | touch | broken | timed out | peak mean / max [N] "
             "| magnitude | grip tilt [deg] | hover det. | jam det. | unseated height [mm] | touched |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for family in FAMILIES:
        for g in GRIPPERS:
            rs = [r for r in recs if r["family"] == family and r["gripper"] == g]
            if not rs:
                continue
            count = {k: sum(r["class"] == k for r in rs) for k in CLASSES}
            peaks = np.array([r["episode"]["peak_contact_n"] for r in rs])
            mags = [float(r["fault"][MAGNITUDE[family]]) for r in rs]
            tilts = [abs(r["grip_tilt_at_handoff_deg"]) for r in rs if r["grip_tilt_at_handoff_deg"] is not None]
            heights = [r["final_height_over_seat_mm"] for r in rs if not r["episode"]["seated"]]
            touched = sorted({b for r in rs for b in r["bodies_touched"]})
            lines.append(
                f"| {family} | {g} | {len(rs)} | {count['seated']} | {count['hover']} | {count['press']} | {count['touch']} "
                f"| {sum(r['episode']['broken'] for r in rs)} | {sum(r['episode']['timed_out'] for r in rs)} "
                f"| {peaks.mean():.1f} / {peaks.max():.1f} | {MAGNITUDE[family]} {_range(mags)} | {_range(tilts)} "
                f"| {sum(r['hover_detections'] > 0 for r in rs)} | {sum(r['jam_detections'] > 0 for r in rs)} "
                f"| {_range(heights)} | {', '.join(touched) or '-'} |")
    lines += ["", "Per episode (seed: class, magnitude, peak [N], final height over seat [mm]):", ""]
    for family in FAMILIES:
        for g in GRIPPERS:
            rs = [r for r in recs if r["family"] == family and r["gripper"] == g]
            if rs:
                cells = [f"{r['seed']}: {r['class']}{' BROKEN' if r['episode']['broken'] else ''}, "
                         f"{r['fault'][MAGNITUDE[family]]}, {r['episode']['peak_contact_n']:.1f}, "
                         f"{r['final_height_over_seat_mm']:.1f}" for r in rs]
                lines.append(f"- {family} / {g}: " + "; ".join(cells))
    lines += ["", f"Code version(s): {', '.join(sorted({r['code_version'] for r in recs})) or '-'}.", ""]
    text = "\n".join(lines)
    write_atomic(out / "table.md", text)
    return text


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--families", nargs="+", choices=list(FAMILIES), default=list(FAMILIES))
    p.add_argument("--grippers", nargs="+", choices=GRIPPERS, default=list(GRIPPERS))
    p.add_argument("--seeds", type=int, default=6, help="episodes per cell")
    p.add_argument("--seed", type=int, default=SEED0, help="first seed")
    p.add_argument("--step-cap-s", type=float, default=episode_default("step_cap_s"), help="the gate's default")
    p.add_argument("--policy", default="learned", help=POLICY_HELP)
    p.add_argument("--report", action="store_true", help="only rebuild the table from episodes.jsonl")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.report:
        print(build_table(args.out))
        return 0
    args.out.mkdir(parents=True, exist_ok=True)
    append_run(args.out, sys.argv if argv is None else argv)
    version = code_version()
    settings = EpisodeSettings(step_cap_s=args.step_cap_s)  # the gate's, recovery none
    done_keys = {(r["family"], r["gripper"], r["seed"]) for r in load_records(args.out)}
    todo = [(f, g, args.seed + i) for f in args.families for g in args.grippers for i in range(args.seeds)]
    todo = [job for job in todo if job not in done_keys]
    skills: dict[tuple[str, str], tuple[Any, str]] = {}
    t_start = time.perf_counter()
    for n, (family, g, seed) in enumerate(todo, 1):
        task = FAMILIES[family]
        if (task, g) not in skills:
            skills[task, g] = load_skill(checkpoint_for(args.policy, task, g), task, g)
        skill, note = skills[task, g]
        cfg = default_config(task, g, FRAGILE[task], disturbance=family)
        f_max = default_budget_n(cfg.object_class)
        fault = stage(World(cfg), seed).fault
        rec = run_one(World(cfg), skill, seed, f_max, settings)
        rec = {"family": family, "task": task, "gripper": g, "seed": seed, "object_class": cfg.object_class,
               "f_max_n": f_max, "fault": fault, "policy_note": note, "step_cap_s": args.step_cap_s,
               "code_version": version, **rec}
        with (args.out / "episodes.jsonl").open("a") as f:
            f.write(json.dumps(rec) + "\n")
        build_table(args.out)
        e, el = rec["episode"], time.perf_counter() - t_start
        print(f"[{n}/{len(todo)}] {family} {g} seed {seed}: {rec['class']}{' BROKEN' if e['broken'] else ''}"
              f"{' timeout' if e['timed_out'] else ''} {MAGNITUDE[family]} {fault[MAGNITUDE[family]]} "
              f"peak {e['peak_contact_n']:.1f} N skill-peak {rec['skill_peak_contact_n']:.1f} N "
              f"final height {rec['final_height_over_seat_mm']:.1f} mm touched {rec['bodies_touched']} "
              f"({rec['wall_s']:.1f} s; elapsed {el / 60:.1f} min, ETA {el / n * (len(todo) - n) / 60:.1f} min)",
              flush=True)
    print(build_table(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
