"""Probe: the peak contact of the scripted expert's press in the 0.4 mm bore, with the
bore/shaft contact parameters edited in memory (nothing in the repo changes).

    .venv/bin/python benchmarks/probes/probe_contact.py --object-class steel_gear --f-max 100 \\
        --variants base width_0p1mm impedance_0p99 --episodes 6

Prints, per variant: seated and broken episodes (against the evaluator's per-episode
F_break draw) and every episode's peak contact [N]; with --worst, the contacts of the
substep with the largest summed normal force (geoms, normal force, penetration).

The finding it backs: docs/findings-skill.md, section 3.
"""
from __future__ import annotations

import argparse
import json
import math

import numpy as np

from forgeplus_control.episode import EpisodeSettings, run_episode
from forgeplus_eval import judge_episode
from forgeplus_sim import World, default_config, sensing

VARIANTS = ("base", "width_0p1mm", "impedance_0p99", "noslip_0", "no_tip_mesh", "capsule_shaft", "dt_half",
            "pads_width_0p1mm", "pads_stiff", "one_shaft_mesh", "pads_damped", "fingers_damped", "round_hub")


def _edit(world: World, variants: str) -> int:
    """Apply ``variants`` (names joined by +) to the model; how many bore/shaft geoms there are."""
    n = 0
    for variant in variants.split("+"):
        n = _edit_one(world, variant)
    return n


def _edit_one(world: World, variant: str) -> int:
    m = world.model
    tight = [g for g in range(m.ngeom) if abs(m.geom_solimp[g][2] - 0.001) < 1e-9
             and abs(m.geom_solref[g][0] - 0.004) < 1e-9 and ("gear" in m.geom(g).name or "shaft" in m.geom(g).name)]
    if variant in ("pads_width_0p1mm", "pads_stiff"):  # the pads' contacts reach full stiffness sooner / harder
        for g in world.pad_geom_ids:
            if variant == "pads_width_0p1mm":
                m.geom_solimp[g][2] = 0.0001
            else:
                m.geom_solref[g][0] = 0.002
    if variant == "pads_damped":  # the pads' contacts overdamped (dampratio 2): no bounce off the part
        for g in world.pad_geom_ids:
            m.geom_solref[g][1] = 2.0
    if variant == "fingers_damped":  # the finger slides' damping x5 (100 -> 500 N s/m)
        for name in ("finger_left", "finger_right"):
            j = m.joint(name).id
            m.dof_damping[m.jnt_dofadr[j]] *= 5.0
    if variant == "noslip_0":  # no noslip pass (it acts on every contact, the bore's too)
        m.opt.noslip_iterations = 0
    if variant == "no_tip_mesh":  # the shaft's chamfered tip collides with nothing
        for g in range(m.ngeom):
            if m.geom(g).name.endswith("_shaft_tip"):
                m.geom_contype[g], m.geom_conaffinity[g] = 0, 0
    if variant == "capsule_shaft":  # the shafts as capsules (analytic box-capsule contacts), the same top
        import mujoco

        from forgeplus_sim.models.gear_task import PLATE_THICKNESS_M, SHAFT_HEIGHT_M

        for g in range(m.ngeom):
            name = m.geom(g).name
            if name.endswith("_shaft_tip"):
                m.geom_contype[g], m.geom_conaffinity[g] = 0, 0
            elif name.endswith("_shaft"):
                r = float(m.geom_size[g][0])
                half = (SHAFT_HEIGHT_M - r) / 2
                m.geom_type[g] = mujoco.mjtGeom.mjGEOM_CAPSULE
                m.geom_size[g][1] = half
                m.geom_pos[g][2] = PLATE_THICKNESS_M + half
                m.geom_rbound[g] = half + r
                m.geom_aabb[g] = (0.0, 0.0, 0.0, r, r, half + r)
        mujoco.mj_forward(m, world.data)
    for g in tight:
        if variant == "width_0p1mm":  # the impedance reaches its top within 0.1 mm, not 1 mm
            m.geom_solimp[g][2] = 0.0001
        elif variant == "impedance_0p99":  # a stiffer constraint from the first contact on
            m.geom_solimp[g][0], m.geom_solimp[g][1] = 0.99, 0.995
    return len(tight)


def _xml(variant: str, cfg: object, grip: dict[str, float]) -> str | None:
    """A scene of its own for the variants that change the model's text (None: the shipped one)."""
    import re

    from forgeplus_sim.models.gear_task import PLATE_THICKNESS_M, SHAFT_CHAMFER_M, SHAFT_HEIGHT_M, SHAFT_RADIUS_M
    from forgeplus_sim.models.mjcf import vec
    from forgeplus_sim.registry import gripper_model, task_model
    from forgeplus_sim.scene import scene_xml

    names = variant.split("+")
    if not {"dt_half", "one_shaft_mesh", "round_hub"} & set(names):
        return None
    if "dt_half" in names:  # 16 physics steps per control tick instead of 8
        grip["physics_dt_s"] = 1.0 / 1920.0
        cfg = default_config("gear", cfg.gripper, cfg.object_class, **grip)  # type: ignore[attr-defined]
    xml = scene_xml(task_model(cfg), gripper_model(cfg.gripper), timestep_s=cfg.physics_dt_s)  # type: ignore[attr-defined]
    if "one_shaft_mesh" in names:  # the medium shaft and its chamfered tip as one convex mesh (no junction)
        verts: list[float] = []
        n = 48
        for z, r in ((0.0, SHAFT_RADIUS_M), (SHAFT_HEIGHT_M - SHAFT_CHAMFER_M, SHAFT_RADIUS_M),
                     (SHAFT_HEIGHT_M, SHAFT_RADIUS_M - SHAFT_CHAMFER_M)):
            for k in range(n):
                a = 2 * math.pi * k / n
                verts += [r * math.cos(a), r * math.sin(a), z]
        xml = xml.replace("</asset>", f'<mesh name="shaft_whole" vertex="{vec(verts)}"/></asset>', 1)
        shaft = re.search(r'<geom name="medium_shaft" [^>]*/>', xml)
        tip = re.search(r'<geom name="medium_shaft_tip" [^>]*/>', xml)
        assert shaft is not None and tip is not None
        x = re.search(r'pos="([-0-9.e]+) 0 ', tip.group(0))
        assert x is not None
        whole = (tip.group(0).replace('name="medium_shaft_tip"', 'name="medium_shaft"')
                 .replace('mesh="shaft_tip"', 'mesh="shaft_whole"')
                 .replace(x.group(0), f'pos="{x.group(1)} 0 ').replace(re.search(r'pos="[^"]*"', tip.group(0)).group(0),
                                                                  f'pos="{x.group(1)} 0 {PLATE_THICKNESS_M}"'))
        xml = xml.replace(shaft.group(0), whole).replace(tip.group(0), "")
    if "round_hub" in names:  # the pads grip a round hub (a cylinder only the gripper touches), not the 24-gon
        from forgeplus_sim.models.gear_task import GEAR_HEIGHT_M, HUB_RADIUS_M

        xml = xml.replace('class="part" contype="64" type="box"', 'class="part" contype="64" conaffinity="11" type="box"')
        hub = (f'<geom name="gear_hub_grip" class="part" type="cylinder" contype="0" conaffinity="4" margin="0" '
               f'solref="0.004 1" solimp="0.95 0.99 0.001" size="{HUB_RADIUS_M} {GEAR_HEIGHT_M / 2}" '
               f'pos="0 0 {GEAR_HEIGHT_M / 2}" group="3"/>')
        xml = xml.replace('<site name="part_origin"', hub + '<site name="part_origin"', 1)
    return xml


def _watch_worst(world: World) -> list[object]:
    """Keep the substep with the largest summed contact normal force."""
    worst: list[object] = [0.0, None]
    original = sensing.ContactAccumulator.add_substep
    m = world.model

    def add(self: sensing.ContactAccumulator, data: object) -> None:
        original(self, data)
        if data.ncon:  # type: ignore[attr-defined]
            fn = np.abs(data.efc_force.take(data.contact.efc_address))  # type: ignore[attr-defined]
            if fn.sum() > float(worst[0]):  # type: ignore[arg-type]
                top = [(m.geom(data.contact[i].geom[0]).name, m.geom(data.contact[i].geom[1]).name,  # type: ignore[attr-defined]
                        round(float(fn[i]), 1), round(float(data.contact[i].dist) * 1000, 3))  # type: ignore[attr-defined]
                       for i in np.argsort(-fn)[:8]]
                worst[:] = [float(fn.sum()), top]

    sensing.ContactAccumulator.add_substep = add  # type: ignore[method-assign]
    return worst


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--object-class", default="steel_gear")
    p.add_argument("--gripper", default="franka_hand")
    p.add_argument("--f-max", type=float, default=100.0)
    p.add_argument("--episodes", type=int, default=6)
    p.add_argument("--seed", type=int, default=7200)
    p.add_argument("--variants", nargs="+", default=list(VARIANTS),
                   help=f"each one of {', '.join(VARIANTS)}, or several joined by + (e.g. dt_half+pads_stiff)")
    p.add_argument("--grip-force", type=float, default=None, help="grip force [N] (default: the config's)")
    p.add_argument("--worst", action="store_true", help="print the contacts of the worst substep")
    args = p.parse_args()
    for v in args.variants:
        bad = [x for x in v.split("+") if x not in VARIANTS]
        if bad:
            p.error(f"unknown variant {bad[0]!r}; valid: {', '.join(VARIANTS)}")
    for variant in args.variants:
        grip = {"grip_force_n": args.grip_force} if args.grip_force is not None else {}
        xml = _xml(variant, default_config("gear", args.gripper, args.object_class, **grip), grip)  # may set the step
        world = World(default_config("gear", args.gripper, args.object_class, **grip), model_xml=xml)
        n = _edit(world, variant)
        worst = _watch_worst(world) if args.worst else None
        rows = []
        for seed in range(args.seed, args.seed + args.episodes):
            r = run_episode(world, seed, args.f_max, None, EpisodeSettings(k_max=0, step_cap_s=8.0))
            v = judge_episode(args.object_class, seed, r.peak_contact_n, args.f_max)
            rows.append({"seed": seed, "seated": r.seated, "broken": v.broken, "peak_contact_n": round(r.peak_contact_n, 1),
                         "peak_command_n": round(r.peak_command_n, 1)})
        print(json.dumps({"variant": variant, "geoms_edited": n, "object_class": args.object_class, "f_max_n": args.f_max,
                          "seated": sum(r["seated"] for r in rows), "broken": sum(r["broken"] for r in rows),
                          "peaks_n": [r["peak_contact_n"] for r in rows]}))
        if worst is not None and worst[1] is not None:
            print(f"  worst substep: summed normal {float(worst[0]):.0f} N; top contacts (geom, geom, N, dist mm):")
            for row in worst[1]:  # type: ignore[union-attr]
                print("   ", row)


if __name__ == "__main__":
    main()
