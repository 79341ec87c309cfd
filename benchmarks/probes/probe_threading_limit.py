"""Probe: the threading limit, the grip tilt at which the registered skill stops seating (issue 25).

    .venv/bin/python benchmarks/probes/probe_threading_limit.py --out docs/results/threading-limit
    .venv/bin/python benchmarks/probes/probe_threading_limit.py --out /tmp/tl --seeds 1 --tilts 0 8   # a smoke
    .venv/bin/python benchmarks/probes/probe_threading_limit.py --out docs/results/threading-limit/tilt-only --slip-m 0
    .venv/bin/python benchmarks/probes/probe_threading_limit.py --out docs/results/threading-limit --report

For each gripper and each tilt magnitude t, the ``slip_tilt`` disturbance runs with the
tilt fixed at t (``slip_tilt_range_rad=(t, t)``, a config override; the sign is still
drawn per seed). The slip's 5 mm displacement along the approach axis comes with it at
every t, 0 included, unless ``--slip-m`` overrides ``slip_m`` (``--slip-m 0``: the tilt alone,
about the grip point).
The rest is the gate's path (``forgeplus_eval.gate``): the registered learned skill, the
class budget of the ABS gear (10 N), recovery none, the gate's 30 s step cap, one World
per cell, the verdict of ``forgeplus_eval.judge``. Seeds start at 910000 (no training,
validation, head, release probe or evaluation run uses them).

Each episode is written as ``<gripper>/tilt<t>/seed<s>.json`` when it ends (a rerun
skips the episodes already written); ``table.md`` and ``table.json`` are rebuilt from
those files alone after every cell, and ``--report`` rebuilds them without running.

What the skill did over the tilted bore (``classify``), from the true contact force on
the part from everything but the gripper (``World.last_contact.peak_env_normal_n``),
over the skill's ticks (after staging):
- ``seated``: the part in its seat at the end (``EpisodeResult.seated``), broken or not;
- ``hover``: not seated, and the contact stayed below ``HOVER_MAX_N`` (1.0 N) on every
  skill tick: the skill never pressed;
- ``press``: not seated, and the contact was at least ``PRESS_N`` (1.5 N, the detector's
  ``jam_contact_n``) on at least ``PRESS_MIN_TICKS`` (60, the detector's jam window, 0.5 s)
  skill ticks: it pressed and did not seat;
- ``touch``: not seated and neither of the two (brief contacts only).
The failure detector's own verdicts (hover and jam detections, from the wrist F/T and the
observed height) are recorded beside it as a cross-check.

The finding it backs: docs/findings-recovery.md, section 1; docs/findings-recovery.md, section 5.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from forgeplus_control.budgets import default_budget_n
from forgeplus_control.detector import DetectorParams
from forgeplus_control.episode import EpisodeSettings, TickCommand, episode_default, run_episode
from forgeplus_control.policy import load_skill
from forgeplus_eval.files import write_atomic
from forgeplus_eval.judge import judge_episode
from forgeplus_eval.provenance import append_run, code_version
from forgeplus_sim import World, default_config
from forgeplus_sim.disturbances import grip_tilt_rad
from forgeplus_sim.config import GRIPPERS

TILTS_DEG = (0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0)
SEED0 = 910_000
CLASSES = ("seated", "hover", "press", "touch")
_DET = DetectorParams()
HOVER_MAX_N = 1.0  # [N] a hover never reaches this contact on a skill tick
PRESS_N = _DET.jam_contact_n  # [N] contact that counts toward a press
PRESS_MIN_TICKS = _DET.jam_window_ticks  # skill ticks at or above PRESS_N that make a press


def classify(seated: bool, contact_n: np.ndarray) -> str:
    """What the skill did: ``seated``, ``hover``, ``press`` or ``touch`` (module docstring);
    ``contact_n``: (n,) env contact on the part per skill tick [N]."""
    if seated:
        return "seated"
    if contact_n.size == 0 or float(contact_n.max()) < HOVER_MAX_N:
        return "hover"
    if int((contact_n >= PRESS_N).sum()) >= PRESS_MIN_TICKS:
        return "press"
    return "touch"


TRACE_BLOCK_TICKS = 12


def _last(a: np.ndarray) -> float:
    return float(a[-1])


def _blocks(values: np.ndarray, reduce: Any, digits: int) -> list[float]:
    """``reduce`` over consecutive blocks of TRACE_BLOCK_TICKS values, rounded."""
    n = TRACE_BLOCK_TICKS
    return [round(float(reduce(values[k:k + n])), digits) for k in range(0, values.size, n)]


def _longest_run(mask: np.ndarray) -> int:
    best = run = 0
    for m in mask.tolist():
        run = run + 1 if m else 0
        best = max(best, run)
    return best


def run_one(world: World, skill: Any, seed: int, f_max_n: float, settings: EpisodeSettings) -> dict[str, Any]:
    """One episode as the gate runs it, plus the skill ticks' contact and height traces."""
    rows: list[tuple[float, float]] = []  # (env contact [N], part height over its seat [m]) per skill tick
    touched: set[str] = set()
    tilt0: list[float] = []
    d = world.data

    def on_tick(c: TickCommand) -> None:
        if c.phase == "staging":
            return
        if not tilt0:
            tilt0.append(math.degrees(grip_tilt_rad(world)))  # the grip tilt at the skill's first tick (truth)
        contact = world.last_contact
        rows.append((contact.peak_env_normal_n, float(d.xpos[world.part_body_id][2] - d.site_xpos[world.target_site_id][2])))
        if contact.peak_env_normal_n > 0.0:
            touched.update(contact.touching)

    t0 = time.perf_counter()
    result = run_episode(world, seed, f_max_n, None, settings, on_tick=on_tick, skill=skill)
    wall = time.perf_counter() - t0
    verdict = judge_episode(world.config.object_class, seed, result.peak_contact_n, f_max_n)
    trace = np.array(rows).reshape(-1, 2)
    contact, height = trace[:, 0], trace[:, 1]
    rec = asdict(result)
    rec["phases"] = [list(p) for p in rec.pop("phase_log")]
    rec.update({"success": result.completed and not verdict.broken, "broken": verdict.broken,
                "f_break_n": verdict.f_break_n, "over_budget": verdict.over_budget})
    press_mask = contact >= PRESS_N
    return {
        "class": classify(result.seated, contact),
        "grip_tilt_at_handoff_deg": tilt0[0] if tilt0 else None,
        "skill_ticks": int(contact.size),
        "skill_peak_contact_n": float(contact.max()) if contact.size else 0.0,
        "press_ticks": int(press_mask.sum()),
        "press_longest_run_ticks": _longest_run(press_mask),
        "contact_ticks_over_hover_max": int((contact >= HOVER_MAX_N).sum()),
        "hover_detections": sum(x["failure"] == "hover" for x in result.detections),
        "jam_detections": sum(x["failure"] == "jam" for x in result.detections),
        "min_height_over_seat_mm": float(height.min() * 1000) if height.size else None,
        "final_height_over_seat_mm": float(height[-1] * 1000) if height.size else None,
        "bodies_touched": sorted(touched),
        "wall_s": wall,
        "episode": rec,
        # the skill's ticks in blocks of TRACE_BLOCK_TICKS (10 Hz): the block's peak contact [N] and its
        # last height over the seat [mm]
        "trace_10hz": {"contact_max_n": _blocks(contact, np.max, 2), "height_over_seat_mm": _blocks(height * 1000, _last, 2)},
    }


def _episode_path(out: Path, gripper: str, tilt_deg: float, seed: int) -> Path:
    return out / gripper / f"tilt{tilt_deg:g}" / f"seed{seed}.json"


# the slip of the records written before they named it: the config's default then (5 mm)
DEFAULT_SLIP_M = default_config("gear").slip_m


def load_records(out: Path) -> list[dict[str, Any]]:
    """Every episode file under ``out`` (the table is a function of these alone)."""
    return [json.loads(p.read_text()) for p in sorted(out.glob("*/tilt*/seed*.json"))]


def _cell_row(recs: list[dict[str, Any]]) -> dict[str, Any]:
    count = {k: sum(r["class"] == k for r in recs) for k in CLASSES}
    peaks = np.array([r["episode"]["peak_contact_n"] for r in recs])
    tilts = np.array([abs(r["grip_tilt_at_handoff_deg"]) for r in recs if r["grip_tilt_at_handoff_deg"] is not None])
    heights = [r["final_height_over_seat_mm"] for r in recs if not r["episode"]["seated"]]
    return {
        "episodes": len(recs), **count,
        "broken": sum(r["episode"]["broken"] for r in recs), "timed_out": sum(r["episode"]["timed_out"] for r in recs),
        "peak_contact_mean_n": float(peaks.mean()), "peak_contact_max_n": float(peaks.max()),
        "grip_tilt_measured_deg": [float(tilts.min()), float(tilts.max())] if tilts.size else None,
        "episodes_with_hover_detection": sum(r["hover_detections"] > 0 for r in recs),
        "episodes_with_jam_detection": sum(r["jam_detections"] > 0 for r in recs),
        "unseated_final_height_mm": [float(min(heights)), float(max(heights))] if heights else None,
        "seeds": [r["seed"] for r in recs],
    }


def _limits(rows: dict[float, dict[str, Any]]) -> dict[str, float | None]:
    """The smallest tilt at which no episode seats, the largest at which all do (and whether
    every tilt below that one seats all too)."""
    tilts = sorted(rows)
    none_seat = [t for t in tilts if rows[t]["seated"] == 0]
    all_seat = [t for t in tilts if rows[t]["seated"] == rows[t]["episodes"]]
    contiguous = None
    for t in tilts:
        if rows[t]["seated"] != rows[t]["episodes"]:
            break
        contiguous = t
    return {"smallest_tilt_none_seat_deg": none_seat[0] if none_seat else None,
            "largest_tilt_all_seat_deg": all_seat[-1] if all_seat else None,
            "largest_tilt_all_seat_from_0_deg": contiguous}


def _fmt_range(v: list[float] | None, digits: int = 1) -> str:
    return "-" if v is None else f"{v[0]:.{digits}f}-{v[1]:.{digits}f}"


def policy_lines(recs: list[dict[str, Any]]) -> list[str]:
    """Which policy ran, per gripper, as the records say (``policy_note`` of :func:`load_skill`)."""
    notes = sorted({(str(r["gripper"]), str(r.get("policy_note", "?"))) for r in recs})
    return [*(f"- policy ({g}): {note}" for g, note in notes), ""]


def build_table(out: Path) -> str:
    """``table.md`` and ``table.json`` from the episode files under ``out``; the markdown."""
    recs = load_records(out)
    cells: dict[str, dict[float, list[dict[str, Any]]]] = {}
    for r in recs:
        cells.setdefault(r["gripper"], {}).setdefault(float(r["tilt_deg"]), []).append(r)
    slips = sorted({float(r.get("slip_m", DEFAULT_SLIP_M)) for r in recs})
    lines = ["# Threading limit: the skill over a fixed grip tilt (issue 25)", "",
             *policy_lines(recs),
             "`benchmarks/probes/probe_threading_limit.py` (its docstring has the classification). slip_tilt with the tilt",
             "fixed (`slip_tilt_range_rad=(t, t)`, random sign), the slip's displacement along the approach axis "
             f"`slip_m` = {', '.join(f'{v * 1000:g} mm' for v in slips)}, ABS gear at 10 N, recovery none,",
             "step cap 30 s, pinned flow. Counts are episodes; peaks are the episode's peak contact [N] (staging",
             "included); 'measured tilt' is |grip tilt| at the skill's first tick (truth); 'unseated height' is the",
             "final part height over its seat [mm] of the unseated episodes (the shaft is 20 mm tall).", ""]
    summary: dict[str, Any] = {}
    for g in sorted(cells):
        rows = {t: _cell_row(rs) for t, rs in sorted(cells[g].items())}
        lim = _limits(rows)
        summary[g] = {"rows": {f"{t:g}": row for t, row in rows.items()}, "limits": lim}
        lines += [f"## {g}", "",
                  "| tilt [deg] | n | seated | hover | press | touch | broken | timed out | peak mean / max [N] "
                  "| measured tilt [deg] | hover det. | jam det. | unseated height [mm] |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for t, row in rows.items():
            lines.append(f"| {t:g} | {row['episodes']} | {row['seated']} | {row['hover']} | {row['press']} | {row['touch']} "
                         f"| {row['broken']} | {row['timed_out']} | {row['peak_contact_mean_n']:.1f} / "
                         f"{row['peak_contact_max_n']:.1f} | {_fmt_range(row['grip_tilt_measured_deg'])} "
                         f"| {row['episodes_with_hover_detection']} | {row['episodes_with_jam_detection']} "
                         f"| {_fmt_range(row['unseated_final_height_mm'])} |")
        fmt = lambda v: "none of those run" if v is None else f"{v:g} deg"  # noqa: E731
        lines += ["", f"- Smallest tilt at which no episode seats: {fmt(lim['smallest_tilt_none_seat_deg'])}.",
                  f"- Largest tilt at which every episode seats: {fmt(lim['largest_tilt_all_seat_deg'])} ("
                  + ("0 deg itself does not seat every episode" if lim["largest_tilt_all_seat_from_0_deg"] is None else
                     f"every tilt from 0 up to {fmt(lim['largest_tilt_all_seat_from_0_deg'])} seats all") + ").", ""]
    lines += [f"Code version(s): {', '.join(sorted({r['code_version'] for r in recs}))}.", ""]
    text = "\n".join(lines)
    write_atomic(out / "table.md", text)
    write_atomic(out / "table.json", json.dumps(summary, indent=1))
    return text


POLICY_HELP = ("learned (the registered checkpoints), or a folder holding <task>_<gripper>.pt (e.g. a train_all "
               "--out: a labelled ablation)")


def checkpoint_for(policy: str, task: str, gripper: str) -> str:
    """The policy to load for one cell: ``learned``, or the cell's checkpoint in a folder."""
    if policy == "learned":
        return policy
    path = Path(policy) / f"{task}_{gripper}.pt"
    if not path.exists():
        raise SystemExit(f"no checkpoint {path} (--policy is 'learned' or a folder of <task>_<gripper>.pt)")
    return str(path.resolve())


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--grippers", nargs="+", choices=GRIPPERS, default=list(GRIPPERS))
    p.add_argument("--policy", default="learned", help=POLICY_HELP)
    p.add_argument("--tilts", nargs="+", type=float, default=list(TILTS_DEG), help="tilt magnitudes [deg]")
    p.add_argument("--seeds", type=int, default=6, help="episodes per cell")
    p.add_argument("--seed", type=int, default=SEED0, help="first seed")
    p.add_argument("--step-cap-s", type=float, default=episode_default("step_cap_s"), help="the gate's default")
    p.add_argument("--slip-m", type=float, default=None,
                   help="override the slip's displacement slip_m [m] (default: the config's, 5 mm); 0: the tilt alone")
    p.add_argument("--report", action="store_true", help="only rebuild the table from the files under --out")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.report:
        print(build_table(args.out))
        return 0
    append_run(args.out, sys.argv if argv is None else argv)
    version = code_version()
    settings = EpisodeSettings(step_cap_s=args.step_cap_s)  # the gate's, recovery none
    todo = [(g, t, args.seed + i) for g in args.grippers for t in args.tilts for i in range(args.seeds)]
    todo = [job for job in todo if not _episode_path(args.out, *job).exists()]
    t_start, done = time.perf_counter(), 0
    for g in args.grippers:
        skill, note = load_skill(checkpoint_for(args.policy, "gear", g), "gear", g)
        for t in args.tilts:
            cell = [s for (gg, tt, s) in todo if gg == g and tt == t]
            if not cell:
                continue
            slip = {} if args.slip_m is None else {"slip_m": args.slip_m}
            cfg = default_config("gear", g, "abs_gear", disturbance="slip_tilt",
                                 slip_tilt_range_rad=(math.radians(t), math.radians(t)), **slip)
            f_max = default_budget_n(cfg.object_class)
            world = World(cfg)
            for seed in cell:
                rec = run_one(world, skill, seed, f_max, settings)
                rec = {"gripper": g, "tilt_deg": t, "slip_m": cfg.slip_m, "seed": seed, "f_max_n": f_max, "policy_note": note,
                       "step_cap_s": args.step_cap_s, "code_version": version, **rec}
                write_atomic(_episode_path(args.out, g, t, seed), json.dumps(rec))
                done += 1
                el = time.perf_counter() - t_start
                eta = el / done * (len(todo) - done)
                e = rec["episode"]
                print(f"[{done}/{len(todo)}] {g} tilt {t:g} seed {seed}: {rec['class']}"
                      f"{' BROKEN' if e['broken'] else ''}{' timeout' if e['timed_out'] else ''} "
                      f"peak {e['peak_contact_n']:.1f} N skill-peak {rec['skill_peak_contact_n']:.1f} N "
                      f"press-ticks {rec['press_ticks']} measured tilt {rec['grip_tilt_at_handoff_deg']:.2f} "
                      f"({rec['wall_s']:.1f} s; elapsed {el / 60:.1f} min, ETA {eta / 60:.1f} min)", flush=True)
            text = build_table(args.out)
            print(text[text.index(f"## {g}"):].split("\n\n- ")[0], flush=True)  # this gripper's rows so far
    print(build_table(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
