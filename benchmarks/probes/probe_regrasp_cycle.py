"""Probe: how long the regrasp cycle takes on each gripper, and where its time goes (issue 25).

    .venv/bin/python benchmarks/probes/probe_regrasp_cycle.py --out docs/results/regrasp-cycle
    .venv/bin/python benchmarks/probes/probe_regrasp_cycle.py --out /tmp/rc --seeds 1 --grippers franka_hand   # a smoke
    .venv/bin/python benchmarks/probes/probe_regrasp_cycle.py --out docs/results/regrasp-cycle --report

Episodes as ``forgeplus_eval.gate --disturbance slip_tilt --recovery regrasp`` runs them
(the registered learned skill, ABS gear at its 10 N budget, pinned flow, k_max 5), with the
recovery sweep's step cap (``presets.RECOVERY_STEP_CAP_S``, 50 s) so that a cycle and the
re-seat fit. Seeds start at 920000 (no other run uses them).

The regrasp is timed from the outside: this script wraps, in its own process, the
functions the primitive calls (``primitives._lift``, ``place_on_table``,
``pick_from_table``, ``carry_to_handoff``, and staging's ``_move``, ``_settle`` and
``_grip_until_closed``) in pass-throughs that note the simulated time on entry and exit,
only while a regrasp runs; nothing they compute is changed. Every tick of the regrasp
also records the gripper opening, the pads in touch, the contact on the part, the TCP
position and the joint speeds. From these, per regrasp (a tick is 1/120 s):
- the span tree (primitive > step > move / settle / grip close), in ticks;
- each leaf's kind: ``move`` (a joint-interpolated move of fixed duration, or at the
  carry speed; its peak joint speed against the Panda's published limits), ``lift``
  (the primitive's impedance lift, 36 ticks), ``settle`` (a fixed hold after a move, with
  the ticks the joint error took to fall under 1 mrad), ``grip close`` (ends when both pads
  touch, the squeeze has ramped up and the opening is still: physics-gated), ``open wait``
  (place_on_table's fixed 0.4 s after opening, with the ticks until the pads left the part);
- the cycle: the hover's detection (ticks from the skill's start to the detector's first
  hover), the decision tick, the regrasp; and the re-seat after it.
Each episode is written as ``<gripper>/seed<s>.json``; ``table.md`` and ``table.json``
are rebuilt from those files alone (``--report`` rebuilds them without running).

The finding it backs: docs/findings-recovery.md, section 2; docs/findings-recovery.md, section 2b.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

import forgeplus_control.primitives as prim
import forgeplus_sim.staging as stg
from forgeplus_control.budgets import default_budget_n
from forgeplus_control.episode import EpisodeSettings, TickCommand, fixed_decision, run_episode
from forgeplus_control.policy import load_skill
from forgeplus_eval.files import write_atomic
from forgeplus_eval.judge import judge_episode
from forgeplus_eval.presets import RECOVERY_STEP_CAP_S
from forgeplus_eval.provenance import append_run, code_version
from forgeplus_sim import World, default_config
from forgeplus_sim.config import GRIPPERS

SEED0 = 920_000
# Franka Emika Panda joint velocity limits [rad/s] (Franka Control Interface docs, "Robot and
# interface specifications": 2.175 for joints 1-4, 2.61 for joints 5-7)
JOINT_SPEED_LIMITS = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
SETTLED_RAD = 1e-3  # a settle's joint error under this counts as settled
# What each step of the regrasp is, read off primitives._regrasp and forgeplus_sim/staging.py
# (the n-th move of a step, from 1); the probe times them, these only name them.
STEP_NAMES = {
    ("place_on_table", 1): "carry over the place point, high (CARRY_SPEED_M_S 0.15 m/s, at least 1 s)",
    ("place_on_table", 2): "lower the part to 0.8 mm over the table (1.0 s)",
    ("place_on_table", 3): "lower again on the realised height (0.4 s)",
    ("place_on_table", 4): "back off 60 mm (0.6 s)",
    ("pick_from_table", 1): "over the part, 100 mm up (0.8 s)",
    ("pick_from_table", 2): "down to the grasp (0.8 s)",
    ("pick_from_table", 3): "lift 120 mm (0.8 s)",
    ("carry_to_handoff", 1): "carry to the hand-off, high (CARRY_SPEED_M_S 0.15 m/s, at least 1 s)",
    ("carry_to_handoff", 2): "lower to the hand-off (0.5 s)",
}
STILL_M = 0.0005  # the part is still once its true height stays this close to its height at the detection
KINDS = ("lift", "move", "settle", "grip close", "open wait", "other")


class RegraspTimer:
    """Pass-through wrappers around the regrasp's callees that note when each ran (sim time)."""

    def __init__(self) -> None:
        self.world: World | None = None
        self.active = False
        self.stack: list[dict[str, Any]] = []
        self.spans: list[dict[str, Any]] = []
        self.ticks: list[dict[str, Any]] = []
        self.settle_goal: np.ndarray | None = None
        self._next_id = 0
        self.skill_height_m: list[float] = []
        self._wrap(prim, "_lift", lambda a, kw: {"lift_m": a[1], "ticks": a[2] if len(a) > 2 else kw.get("ticks", 36)})
        for name in ("place_on_table", "pick_from_table", "carry_to_handoff"):
            self._wrap(prim, name)
        self._wrap(stg, "_move", lambda a, kw: {"duration_s": a[3], "settle_s": kw.get("settle_s", 0.15)})
        self._wrap(stg, "_settle", self._settle_info)
        self._wrap(stg, "_grip_until_closed")
        run = prim._RUN["regrasp"]  # noqa: SLF001 (timed, not changed)

        def regrasp(ctx: Any, p: dict[str, float]) -> int:
            self.active = True
            try:
                return self._span("regrasp", {}, run, (ctx, p), {})
            finally:
                self.active = False

        prim._RUN["regrasp"] = regrasp  # noqa: SLF001

    def _settle_info(self, a: tuple[Any, ...], kw: dict[str, Any]) -> dict[str, Any]:
        self.settle_goal = np.asarray(a[1], dtype=float).copy()
        return {"settle_s": a[2]}

    def _wrap(self, module: Any, name: str, info: Any = None) -> None:
        fn = getattr(module, name)

        def wrapper(*a: Any, **kw: Any) -> Any:
            if not self.active:
                return fn(*a, **kw)
            return self._span(name, info(a, kw) if info else {}, fn, a, kw)

        setattr(module, name, wrapper)

    def _span(self, name: str, info: dict[str, Any], fn: Any, a: tuple[Any, ...], kw: dict[str, Any]) -> Any:
        assert self.world is not None
        d = self.world.data
        parent = self.stack[-1] if self.stack else None
        parent_id = parent["id"] if parent else None
        index = 1 + sum(1 for s in self.spans if s["parent"] == parent_id and s["name"] == name)  # n-th such call
        self._next_id += 1
        span = {"id": self._next_id, "name": name, "parent": parent["id"] if parent else None,
                "parent_name": parent["name"] if parent else None, "index": index, "depth": len(self.stack),
                "t0_s": float(d.time), "tcp0_m": self.world.tcp_pose()[0].tolist(), "q0_rad": self.world.arm_q().tolist(),
                **info}
        self.stack.append(span)
        try:
            return fn(*a, **kw)
        finally:
            self.stack.pop()
            span["t1_s"] = float(d.time)
            span["tcp1_m"] = self.world.tcp_pose()[0].tolist()
            span["q1_rad"] = self.world.arm_q().tolist()
            if name == "_settle":
                self.settle_goal = None
            self.spans.append(span)

    def on_tick(self, c: TickCommand) -> None:
        if self.world is None:
            return
        w = self.world
        if c.phase == "learned" and c.attempt == 0:  # the skill's first attempt: its part height over the seat [m]
            d = w.data
            self.skill_height_m.append(float(d.xpos[w.part_body_id][2] - d.site_xpos[w.target_site_id][2]))
        if not self.active:
            return
        contact = w.last_contact
        err = None if self.settle_goal is None else float(np.abs(w.arm_q() - self.settle_goal).max())
        self.ticks.append({"t_s": float(w.data.time), "opening_mm": w.gripper_opening_m() * 1000,
                           "pads": contact.pads_touching, "grip_n": contact.grip_normal_n,
                           "env_n": contact.peak_env_normal_n, "tcp_m": w.tcp_pose()[0].tolist(),
                           "qd_frac": float(np.max(np.abs(w.arm_qd()) / JOINT_SPEED_LIMITS)), "settle_err_rad": err})

    def reset(self, world: World) -> None:
        self.world, self.active, self.stack, self.spans, self.ticks, self.settle_goal = world, False, [], [], [], None
        self._next_id = 0
        self.skill_height_m = []


def _ticks(span: dict[str, Any], dt: float) -> int:
    return round((span["t1_s"] - span["t0_s"]) / dt)


def _between(ticks: list[dict[str, Any]], t0: float, t1: float) -> list[dict[str, Any]]:
    return [k for k in ticks if t0 < k["t_s"] <= t1 + 1e-9]


def breakdown(spans: list[dict[str, Any]], ticks: list[dict[str, Any]], dt: float) -> list[dict[str, Any]]:
    """The regrasps' leaves in time order: step, kind, ticks and what was measured inside."""
    by_id = {s["id"]: s for s in spans}
    children: dict[int, list[dict[str, Any]]] = {}
    for s in spans:
        if s["parent"] is not None:
            children.setdefault(s["parent"], []).append(s)
    leaves: list[dict[str, Any]] = []

    def step_of(s: dict[str, Any]) -> str:
        while s["parent"] is not None and by_id[s["parent"]]["name"] != "regrasp":
            s = by_id[s["parent"]]
        return s["name"]

    def visit(s: dict[str, Any], after: str = "") -> None:
        kids = sorted(children.get(s["id"], []), key=lambda k: k["t0_s"])
        if s["name"] == "_move":
            motion_t1 = kids[0]["t0_s"] if kids else s["t1_s"]
            inside = _between(ticks, s["t0_s"], motion_t1)
            dist = float(np.linalg.norm(np.subtract(s["tcp1_m"], s["tcp0_m"])))
            speeds = [np.linalg.norm(np.subtract(b["tcp_m"], a["tcp_m"])) / dt for a, b in zip(inside, inside[1:])]
            parent = by_id[s["parent"]]["name"] if s["parent"] is not None else "-"
            what = STEP_NAMES.get((parent, s["index"]), f"{parent} move {s['index']}")
            leaves.append({"step": step_of(s), "what": what, "kind": "move", "ticks": round((motion_t1 - s["t0_s"]) / dt),
                           "duration_s": s["duration_s"], "distance_mm": dist * 1000,
                           "joint_travel_rad": float(np.abs(np.subtract(s["q1_rad"], s["q0_rad"])).max()),
                           "peak_tcp_speed_mm_s": max(speeds, default=0.0) * 1000,
                           "peak_joint_speed_frac": max((k["qd_frac"] for k in inside), default=0.0)})
            for k in kids:
                visit(k, after=what.split(" (")[0])
            return
        if s["name"] == "_settle":
            inside = _between(ticks, s["t0_s"], s["t1_s"])
            errs = [k["settle_err_rad"] for k in inside]
            last_unsettled = max((i for i, e in enumerate(errs) if e is not None and e >= SETTLED_RAD), default=-1)
            leaves.append({"step": step_of(s), "what": f"settle after: {after} ({s['settle_s']:g} s)", "kind": "settle",
                           "ticks": _ticks(s, dt), "ticks_to_settled": last_unsettled + 1,
                           "error_at_start_mrad": (errs[0] * 1000) if errs and errs[0] is not None else None})
            return
        if s["name"] == "_grip_until_closed":
            inside = _between(ticks, s["t0_s"], s["t1_s"])
            touch = next((i + 1 for i, k in enumerate(inside) if k["pads"] >= 2), None)
            leaves.append({"step": step_of(s), "what": "close on the part until both pads touch, ramp, still",
                           "kind": "grip close", "ticks": _ticks(s, dt), "ticks_to_both_pads": touch})
            return
        if s["name"] == "_lift":
            leaves.append({"step": "lift", "what": f"impedance lift {s['lift_m'] * 1000:g} mm in {s['ticks']} ticks",
                           "kind": "lift", "ticks": _ticks(s, dt),
                           "distance_mm": float(np.linalg.norm(np.subtract(s["tcp1_m"], s["tcp0_m"]))) * 1000})
            return
        # a step (or the primitive): its children, and the ticks between them that are its own
        edge = s["t0_s"]
        for k in kids + [None]:
            end = k["t0_s"] if k is not None else s["t1_s"]
            own = round((end - edge) / dt)
            if own > 0:
                leaves.append(_own(s["name"], step_of(s) if s["name"] != "regrasp" else "regrasp",
                                   _between(ticks, edge, end), own))
            if k is not None:
                visit(k)
                edge = k["t1_s"]

    for root in (s for s in spans if s["name"] == "regrasp"):
        visit(root)
    return leaves


def _own(name: str, step: str, inside: list[dict[str, Any]], ticks: int) -> dict[str, Any]:
    """Ticks a step spends outside its moves: place_on_table's open-and-wait, or anything else."""
    if name != "place_on_table":
        return {"step": step, "what": f"{name}: between its calls", "kind": "other", "ticks": ticks}
    free = next((i + 1 for i, k in enumerate(inside) if k["pads"] == 0 and k["grip_n"] == 0.0), None)
    still = None
    for i in range(1, len(inside)):
        if abs(inside[i]["opening_mm"] - inside[i - 1]["opening_mm"]) < 0.01 and (free is not None and i + 1 >= free):
            still = i + 1
            break
    return {"step": step, "what": "open the gripper, wait 0.4 s", "kind": "open wait", "ticks": ticks,
            "ticks_to_pads_free": free, "ticks_to_opening_still": still,
            "opening_mm": [inside[0]["opening_mm"], inside[-1]["opening_mm"]] if inside else None}


def run_one(world: World, skill: Any, seed: int, f_max_n: float, settings: EpisodeSettings,
            timer: RegraspTimer) -> dict[str, Any]:
    """One slip_tilt episode with the fixed recovery regrasp, timed."""
    timer.reset(world)
    dt = world.config.ctrl_dt_s
    t0 = time.perf_counter()
    result = run_episode(world, seed, f_max_n, fixed_decision("regrasp"), settings, on_tick=timer.on_tick, skill=skill)
    wall = time.perf_counter() - t0
    verdict = judge_episode(world.config.object_class, seed, result.peak_contact_n, f_max_n)
    rec = asdict(result)
    rec["phases"] = [list(p) for p in rec.pop("phase_log")]
    rec.update({"success": result.completed and not verdict.broken, "broken": verdict.broken,
                "f_break_n": verdict.f_break_n, "over_budget": verdict.over_budget})
    leaves = breakdown(timer.spans, timer.ticks, dt)
    regrasps = [s for s in timer.spans if s["name"] == "regrasp"]
    # the cycle, from the phase log: (first tick, label, attempt), counted from staging's first tick
    phases = rec["phases"] + [[result.staging_ticks + result.ticks + 1, "end", -1]]
    segs = [(p[1], p[2], phases[i + 1][0] - p[0]) for i, p in enumerate(phases[:-1])]
    cycles = []
    for a in range(1, result.attempts + 1):
        skill_ticks = sum(n for lab, att, n in segs if lab == "learned" and att == a - 1)
        wait = sum(n for lab, att, n in segs if lab == "await_decision" and att == a)
        scripted = sum(n for lab, att, n in segs if lab == "scripted" and att == a)
        cycles.append({"attempt": a, "skill_ticks_to_detection": skill_ticks, "decision_ticks": wait,
                       "primitive_ticks": scripted, "cycle_ticks": skill_ticks + wait + scripted})
    after = sum(n for lab, att, n in segs if lab == "learned" and att == result.attempts)
    if cycles:  # the first detection: the skill's descent, then the detector's window on a still part
        h = np.array(timer.skill_height_m[: cycles[0]["skill_ticks_to_detection"]])
        moving = np.nonzero(np.abs(h - h[-1]) >= STILL_M)[0] if h.size else np.zeros(0, int)
        cycles[0]["skill_ticks_until_still"] = int(moving[-1] + 1) if moving.size else 0
        cycles[0]["hover_height_over_seat_mm"] = float(h[-1] * 1000) if h.size else None
    return {"cycles": cycles, "skill_ticks_after_last_primitive": after,
            "regrasp_ticks": [_ticks(s, dt) for s in regrasps], "leaves": leaves, "wall_s": wall, "episode": rec}


def load_records(out: Path) -> list[dict[str, Any]]:
    return [json.loads(p.read_text()) for p in sorted(out.glob("*/seed*.json"))]


def _stats(v: list[float], dt: float) -> str:
    if not v:
        return "-"
    a = np.array(v, dtype=float)
    return f"{a.mean():.0f} / {a.min():.0f} / {a.max():.0f} ({a.mean() * dt:.2f} / {a.min() * dt:.2f} / {a.max() * dt:.2f} s)"


def build_table(out: Path) -> str:
    """``table.md`` and ``table.json`` from the episode files under ``out``; the markdown."""
    recs = load_records(out)
    lines = ["# The regrasp cycle: where its time goes (issue 25)", "",
             "`benchmarks/probes/probe_regrasp_cycle.py` (its docstring says how it times). slip_tilt (7.5-9.5 deg), recovery",
             "regrasp (fixed), registered learned skill, ABS gear at 10 N, pinned flow, step cap 50 s. Ticks at 120 Hz;",
             "mean / min / max over the regrasps (or episodes) of a gripper.", ""]
    summary: dict[str, Any] = {}
    for g in sorted({r["gripper"] for r in recs}):
        rs = [r for r in recs if r["gripper"] == g]
        dt = rs[0]["ctrl_dt_s"]
        first = [r["cycles"][0] for r in rs if r["cycles"]]
        regrasp = [t for r in rs for t in r["regrasp_ticks"]]
        e = [r["episode"] for r in rs]
        after = [r["skill_ticks_after_last_primitive"] for r in rs if r["episode"]["seated"]]
        lines += [f"## {g}", "",
                  f"{len(rs)} episodes (seeds {min(r['seed'] for r in rs)}-{max(r['seed'] for r in rs)}): "
                  f"{sum(x['seated'] for x in e)} seated, {sum(x['broken'] for x in e)} broken, "
                  f"{sum(x['timed_out'] for x in e)} timed out; regrasps per episode "
                  f"{', '.join(str(len(r['regrasp_ticks'])) for r in rs)}.", "",
                  "| part of the cycle | ticks: mean / min / max (s) |", "|---|---|",
                  "| skill, hand-off to the first hover detection | "
                  f"{_stats([c['skill_ticks_to_detection'] for c in first], dt)} |",
                  f"| of which: until the part is still (true height within 0.5 mm of its hover height) | "
                  f"{_stats([c['skill_ticks_until_still'] for c in first], dt)} |",
                  f"| of which: still, until the detector's window (300 ticks) fires | "
                  f"{_stats([c['skill_ticks_to_detection'] - c['skill_ticks_until_still'] for c in first], dt)} |",
                  f"| decision (fixed regrasp) | {_stats([c['decision_ticks'] for c in first], dt)} |",
                  f"| regrasp primitive (every regrasp) | {_stats(regrasp, dt)} |",
                  f"| first cycle: detection + decision + regrasp | {_stats([c['cycle_ticks'] for c in first], dt)} |",
                  f"| skill after the last regrasp, to the end (seated episodes) | {_stats(after, dt)} |", ""]
        # the breakdown: leaves grouped by (step, what, kind), averaged over regrasps
        n_regrasps = max(1, len(regrasp))
        groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
        for r in rs:
            for leaf in r["leaves"]:
                groups.setdefault((leaf["step"], leaf["what"], leaf["kind"]), []).append(leaf)
        total = sum(leaf["ticks"] for r in rs for leaf in r["leaves"]) / n_regrasps
        lines += ["| step | what | kind | ticks (mean) | s | share | measured inside |", "|---|---|---|---|---|---|---|"]
        rows = []
        for (step, what, kind), ls in groups.items():
            mean = sum(x["ticks"] for x in ls) / n_regrasps
            rows.append({"step": step, "what": what, "kind": kind, "ticks_mean": mean, "s": mean * dt,
                         "share": mean / total if total else 0.0, "measured": _measured(kind, ls)})
            lines.append(f"| {step} | {what} | {kind} | {mean:.0f} | {mean * dt:.2f} | {mean / total:.0%} | "
                         f"{rows[-1]['measured']} |")
        kinds = {k: sum(x["ticks_mean"] for x in rows if x["kind"] == k) for k in KINDS}
        lines += ["", "By kind (ticks per regrasp, mean): " + ", ".join(
            f"{k} {v:.0f} ({v * dt:.2f} s, {v / total:.0%})" for k, v in kinds.items() if v) + f"; total {total:.0f}.", ""]
        summary[g] = {"episodes": len(rs), "first_cycle": first, "regrasp_ticks": regrasp, "after_ticks": after,
                      "breakdown": rows, "by_kind_ticks": kinds, "total_ticks_per_regrasp": total}
    lines += [f"Code version(s): {', '.join(sorted({r['code_version'] for r in recs}))}.", ""]
    text = "\n".join(lines)
    write_atomic(out / "table.md", text)
    write_atomic(out / "table.json", json.dumps(summary, indent=1))
    return text


def _measured(kind: str, ls: list[dict[str, Any]]) -> str:
    """A short summary of what was measured inside a group of leaves."""
    def rng(key: str, fmt: str = ".0f") -> str:
        v = [x[key] for x in ls if x.get(key) is not None]
        return "-" if not v else (f"{min(v):{fmt}}" if min(v) == max(v) else f"{min(v):{fmt}}-{max(v):{fmt}}")
    if kind == "move":
        return (f"TCP {rng('distance_mm')} mm, joints up to {rng('joint_travel_rad', '.2f')} rad, "
                f"peak TCP {rng('peak_tcp_speed_mm_s')} mm/s, "
                f"peak joint speed {rng('peak_joint_speed_frac', '.2f')} of the limit")
    if kind == "settle":
        return f"joint error under 1 mrad after {rng('ticks_to_settled')} ticks (from {rng('error_at_start_mrad', '.2f')} mrad)"
    if kind == "grip close":
        return f"both pads touch after {rng('ticks_to_both_pads')} ticks"
    if kind == "open wait":
        return f"pads off the part after {rng('ticks_to_pads_free')} ticks, opening still after {rng('ticks_to_opening_still')}"
    if kind == "lift":
        return f"{rng('distance_mm', '.1f')} mm"
    return ""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--grippers", nargs="+", choices=GRIPPERS, default=list(GRIPPERS))
    p.add_argument("--seeds", type=int, default=8, help="episodes per gripper")
    p.add_argument("--seed", type=int, default=SEED0, help="first seed")
    p.add_argument("--report", action="store_true", help="only rebuild the table from the files under --out")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.report:
        print(build_table(args.out))
        return 0
    append_run(args.out, sys.argv if argv is None else argv)
    version = code_version()
    timer = RegraspTimer()
    todo = [(g, args.seed + i) for g in args.grippers for i in range(args.seeds)
            if not (args.out / g / f"seed{args.seed + i}.json").exists()]
    t_start, done = time.perf_counter(), 0
    for g in args.grippers:
        seeds = [s for gg, s in todo if gg == g]
        if not seeds:
            continue
        skill, note = load_skill("learned", "gear", g)
        cfg = default_config("gear", g, "abs_gear", disturbance="slip_tilt")
        f_max = default_budget_n(cfg.object_class)
        settings = EpisodeSettings(step_cap_s=RECOVERY_STEP_CAP_S[g])  # the gate's k_max 5, no kill switch
        world = World(cfg)
        for seed in seeds:
            rec = run_one(world, skill, seed, f_max, settings, timer)
            rec = {"gripper": g, "seed": seed, "f_max_n": f_max, "ctrl_dt_s": cfg.ctrl_dt_s, "policy_note": note,
                   "step_cap_s": settings.step_cap_s, "code_version": version, **rec}
            write_atomic(args.out / g / f"seed{seed}.json", json.dumps(rec))
            done += 1
            el = time.perf_counter() - t_start
            e = rec["episode"]
            print(f"[{done}/{len(todo)}] {g} seed {seed}: {'seated' if e['seated'] else 'not seated'}"
                  f"{' BROKEN' if e['broken'] else ''}{' timeout' if e['timed_out'] else ''} "
                  f"attempts {e['attempts']} regrasp ticks {rec['regrasp_ticks']} cycles "
                  f"{[c['cycle_ticks'] for c in rec['cycles']]} ({rec['wall_s']:.1f} s; elapsed {el / 60:.1f} min, "
                  f"ETA {el / done * (len(todo) - done) / 60:.1f} min)", flush=True)
    print(build_table(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
