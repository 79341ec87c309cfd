"""Probe (not a test): what tilt does the gear's in-grip slip leave, per gripper and variant?

For each gripper and seed, stages a gear episode (pinned flow by default) with the slip
disturbance and measures, from the privileged truth, the part's tilt in the grip (the
angle between the part's up axis and the tool axis) just before the slip, right after it
(before any physics), after the first tick, 0.25 s later, at the hand-off and after
holding still for ``--hold-s`` more (does it decay?), the part's displacement in the grip
(axial: along the tool axis; lateral: across it) and whether the part stayed held
(both pads on it, nothing else carrying it) on every tick after the slip.

Variants (``--variants``): ``default`` and ``hand_set_tilt`` run the committed slip
(``WorldConfig.slip_mode``); the others replace ``forgeplus_sim.staging.apply_slip`` in
this process only, to explore what a displacement or a kick of the free joint does:

    teleport_<axis>[_rest|_in]   move the part 5 mm along the TCP axis (approach = TCP z,
                                 out of the palm; lateral = TCP x, in the pad plane;
                                 pinch = TCP y, into one pad); _rest: zero its velocity
                                 (it stops while the hand moves on); _in: into the palm
    kick_<axis>_<v>              add v [m/s] to the part's velocity along the axis
    kick_onepad_<axis>_<v>       the impulse of that velocity change, applied at one pad's
                                 contact point (its moment spins the part, by physics)
    kick_rim_<axis>_<v>          ... applied at the part's bottom rim
    ...@<f>                      strike at fraction f of the carry (default 0.5)

``--pad`` edits the compiled model of the probe's own world only (never committed):
``friction=<mu>`` (pad sliding friction), ``height=<scale>`` (pad half-height scale),
``noslip=<n>`` (noslip iterations), ``grip=<N>`` (grip force, a config field).

    .venv/bin/python benchmarks/probes/probe_slip.py [--seeds 64] [--seed 5000] [--out /tmp/probe_slip.json]
    .venv/bin/python benchmarks/probes/probe_slip.py --seeds 8 --variants teleport_approach kick_approach_0.6

The finding it backs: docs/findings-skill.md, section 1.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

import forgeplus_sim.staging as staging
from forgeplus_sim import GRIPPERS, World, default_config, quat_tilt_rad
from forgeplus_sim.staging import JointDrive, nominal_grip, stage

SlipFn = Callable[[World, np.random.Generator], Any]
AXES = {"approach": 2, "lateral": 0, "pinch": 1}  # TCP frame columns


def grip_tilt_deg(world: World) -> float:
    """Angle [deg] between the part's up axis and the tool axis (truth)."""
    t = world.truth()
    return math.degrees(quat_tilt_rad(t.part_up, -t.tcp_rot[:, 2]))


def grip_offset_mm(world: World) -> tuple[float, float]:
    """(axial, lateral) [mm] of the part origin from the nominal grip, in the TCP frame."""
    pos, _ = nominal_grip(world)
    d = world.truth().part_in_tcp_pos_m - pos
    return float(d[2] * 1000), float(np.hypot(d[0], d[1]) * 1000)


@dataclasses.dataclass(frozen=True)
class ProbeEvent:
    """The probe's own slip record (variants replace the committed ``apply_slip``)."""

    time_s: float
    variant: str


def _variant_slip(name: str) -> SlipFn | None:
    """The slip function of an exploration variant (None: the committed one)."""
    base = name.split("@")[0]
    parts = base.split("_")
    if parts[0] == "teleport":
        axis = AXES[parts[1]]
        rest = "rest" in parts[2:]
        sign = -1.0 if "in" in parts[2:] else 1.0

        def teleport(world: World, rng: np.random.Generator) -> ProbeEvent:
            t = world.truth()
            vel = world.data.qvel[world.part_dof_adr : world.part_dof_adr + 6].copy()
            world.set_part_pose(t.part_pos_m + sign * world.config.slip_m * t.tcp_rot[:, axis], t.part_quat)
            if not rest:
                world.data.qvel[world.part_dof_adr : world.part_dof_adr + 6] = vel
            mujoco.mj_forward(world.model, world.data)
            return ProbeEvent(float(world.data.time), name)

        return teleport
    if parts[0] == "kick" and parts[1] in ("onepad", "rim"):
        where, axis, speed = parts[1], AXES[parts[2]], float(parts[3])

        def off_centre_kick(world: World, rng: np.random.Generator) -> ProbeEvent:
            # an impulse (mass x speed) at one pad's contact point (onepad) or at the
            # part's bottom rim (rim), not at its centre of mass: its moment about the
            # centre of mass spins the part by the physics of its inertia (mj_solveM)
            m, d, t = world.model, world.data, world.truth()
            x, y, z = (t.tcp_rot[:, i] for i in range(3))
            if where == "onepad":
                point = t.tcp_pos_m + world.task.grip_width_m / 2 * y
            else:
                point = t.part_pos_m + world.task.grip_width_m / 2 * x
            impulse = float(m.body_mass[world.part_body_id]) * speed * t.tcp_rot[:, axis]
            qfrc = np.zeros(m.nv)
            mujoco.mj_applyFT(m, d, impulse, np.zeros(3), point, world.part_body_id, qfrc)
            dq = np.zeros(m.nv)
            mujoco.mj_solveM(m, d, dq.reshape(1, -1), qfrc.reshape(1, -1))
            a = world.part_dof_adr
            d.qvel[a : a + 6] += dq[a : a + 6]
            mujoco.mj_forward(m, d)
            return ProbeEvent(float(d.time), name)

        return off_centre_kick
    if parts[0] == "kick":
        axis, speed = AXES[parts[1]], float(parts[2])

        def kick(world: World, rng: np.random.Generator) -> ProbeEvent:
            t = world.truth()
            world.data.qvel[world.part_dof_adr : world.part_dof_adr + 3] += speed * t.tcp_rot[:, axis]
            mujoco.mj_forward(world.model, world.data)
            return ProbeEvent(float(world.data.time), name)

        return kick
    if base in ("default", "hand_set_tilt"):
        return None
    raise SystemExit(f"unknown variant {name!r}")


def _carry_fraction(name: str) -> float:
    return float(name.split("@")[1]) if "@" in name else 0.5


def _apply_pad(world: World, pad: dict[str, float]) -> None:
    m = world.model
    for key, value in pad.items():
        if key == "friction":
            m.geom_friction[world.pad_geom_ids, 0] = value
        elif key == "height":
            for g in world.pad_geom_ids:
                m.geom_size[g, 2] *= value
                m.geom_aabb[g, 5] *= value
                m.geom_rbound[g] = float(np.linalg.norm(m.geom_size[g]))
        elif key == "noslip":
            m.opt.noslip_iterations = int(value)
        elif key != "grip":
            raise SystemExit(f"unknown pad edit {key!r}: friction, height, noslip, grip")


def probe_one(world: World, seed: int, variant: str, hold_s: float) -> dict[str, Any]:
    """Stage one seed with ``variant``'s slip and measure the grip before and after it."""
    fn = _variant_slip(variant)
    frac = _carry_fraction(variant)
    rec: dict[str, Any] = {"seed": seed, "variant": variant}
    ticks: list[tuple[float, float, bool]] = []  # (time, tilt, held) after the slip
    struck: list[float] = []

    def observer(w: World) -> None:
        if struck:
            ticks.append((float(w.data.time), grip_tilt_deg(w), w.part_held()))

    committed = staging.apply_slip

    def slip(w: World, rng: np.random.Generator) -> Any:
        rec["tilt_before_deg"] = grip_tilt_deg(w)
        ev = (fn or committed)(w, rng)
        struck.append(float(w.data.time))
        rec["tilt_teleport_deg"] = grip_tilt_deg(w)  # before any physics
        rec["mode"] = getattr(ev, "mode", variant)
        return ev

    def carry(w: World, drive: JointDrive, rng: np.random.Generator, pos: np.ndarray, rot: np.ndarray,
              duration_s: float) -> tuple[int, Any]:
        out: list[Any] = []

        def on_tick(k: int, n: int) -> None:
            if w.config.disturbance == "slip" and not out and k >= max(1, round(n * frac)):
                out.append(slip(w, rng))

        return staging._move(drive, pos, rot, duration_s, on_tick=on_tick), (out[0] if out else None)

    world.tick_observers.append(observer)
    saved = staging._carry_with_slip
    staging._carry_with_slip = carry  # type: ignore[assignment]
    try:
        result = stage(world, seed)
        handoff_t = float(world.data.time)
        rec["tilt_handoff_deg"] = grip_tilt_deg(world)
        rec["axial_handoff_mm"], rec["lateral_handoff_mm"] = grip_offset_mm(world)
        drive = JointDrive(world, q_ref=result.drive_q_ref.copy())
        for _ in range(round(hold_s / world.config.ctrl_dt_s)):
            drive.tick()
        rec["tilt_hold_deg"] = grip_tilt_deg(world)
        rec["axial_hold_mm"], rec["lateral_hold_mm"] = grip_offset_mm(world)
    finally:
        staging._carry_with_slip = saved  # type: ignore[assignment]
        world.tick_observers.remove(observer)
    if not struck:
        raise SystemExit(f"seed {seed}: no slip struck (is the disturbance on?)")
    t0 = struck[0]
    rec["tilt_tick1_deg"] = ticks[0][1]
    rec["tilt_0p25s_deg"] = next(tilt for t, tilt, _ in ticks if t >= t0 + 0.25 - 1e-9)
    rec["max_tick_jump_deg"] = float(np.max(np.abs(np.diff([rec["tilt_before_deg"]] + [x[1] for x in ticks]))))
    rec["slip_to_handoff_s"] = handoff_t - t0
    rec["held_ticks_after_slip"] = sum(h for _, _, h in ticks)
    rec["ticks_after_slip"] = len(ticks)
    rec["held"] = bool(all(h for _, _, h in ticks))  # on every tick after the slip
    rec["held_at_end"] = bool(ticks[-1][2])
    return rec


KEYS = ("tilt_before_deg", "tilt_teleport_deg", "tilt_tick1_deg", "tilt_0p25s_deg", "tilt_handoff_deg",
        "tilt_hold_deg", "max_tick_jump_deg", "axial_handoff_mm", "lateral_handoff_mm", "axial_hold_mm")


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {"n": len(rows), "held": sum(r["held"] for r in rows),
                           "held_at_end": sum(r["held_at_end"] for r in rows)}
    for key in KEYS:
        v = np.array([r[key] for r in rows], dtype=float)
        out[key] = {"mean": float(v.mean()), "p5": float(np.percentile(v, 5)), "p50": float(np.median(v)),
                    "p95": float(np.percentile(v, 95)), "min": float(v.min()), "max": float(v.max())}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=64)
    ap.add_argument("--seed", type=int, default=5000, help="first seed")
    ap.add_argument("--grippers", nargs="+", default=list(GRIPPERS))
    ap.add_argument("--flow", default="pinned")
    ap.add_argument("--variants", nargs="+", default=["default"])
    ap.add_argument("--pad", nargs="*", default=[], help="probe-only model edits, e.g. friction=0.6 height=0.5")
    ap.add_argument("--hold-s", type=float, default=1.0, help="hold still this long after the hand-off")
    ap.add_argument("--out", default="/tmp/probe_slip.json")
    args = ap.parse_args(argv)
    pad = {k: float(v) for k, v in (p.split("=") for p in args.pad)}
    results: dict[str, Any] = {"args": vars(args), "cells": []}
    for variant in args.variants:
        for gripper in args.grippers:
            overrides: dict[str, Any] = {"flow": args.flow, "disturbance": "slip"}
            if variant.split("@")[0] == "hand_set_tilt":
                overrides["slip_mode"] = "hand_set_tilt"
            if "grip" in pad:
                overrides["grip_force_n"] = pad["grip"]
            world = World(default_config("gear", gripper, **overrides))
            _apply_pad(world, pad)
            rows = []
            t_start = time.perf_counter()
            for seed in range(args.seed, args.seed + args.seeds):
                rec = probe_one(world, seed, variant, args.hold_s)
                rows.append(rec)
                print(f"{variant} {gripper} seed {seed}: tilt {rec['tilt_before_deg']:.2f} -> {rec['tilt_tick1_deg']:.2f}"
                      f" -> {rec['tilt_handoff_deg']:.2f} -> {rec['tilt_hold_deg']:.2f} deg, axial "
                      f"{rec['axial_handoff_mm']:+.2f} mm, held {rec['held']} ({time.perf_counter() - t_start:.1f} s)",
                      file=sys.stderr, flush=True)
            s = summary(rows)
            results["cells"].append({"variant": variant, "gripper": gripper, "pad": pad, "summary": s, "seeds": rows})
            print(f"\n{variant} x {gripper} (flow {args.flow}, pad {pad or 'as built'}): held on every tick after the slip "
              f"{s['held']}/{s['n']}, at the end {s['held_at_end']}/{s['n']}")
            for key in KEYS:
                q = s[key]
                print(f"  {key:20s} mean {q['mean']:7.3f}  p5 {q['p5']:7.3f}  p50 {q['p50']:7.3f}  p95 {q['p95']:7.3f}"
                      f"  min {q['min']:7.3f}  max {q['max']:7.3f}")
    with open(args.out, "w") as f:
        json.dump(results, f, indent=1)
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
