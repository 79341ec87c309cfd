"""Probe: how far the impedance target runs from the TCP in a skill's episodes, and at its peak contact.

    .venv/bin/python benchmarks/probes/probe_target_stretch.py robotiq_2f140 abs_gear --seed 7200 --episodes 8
    .venv/bin/python benchmarks/probes/probe_target_stretch.py robotiq_2f140 abs_gear --policy expert --episodes 4

Per episode (clean, pinned, the class budget): seated, ticks, peak contact [N]; the target's
lead below the TCP [mm] (median, 99th percentile, max; negative: above it), its largest
lateral stretch [mm]; at the tick of the peak contact, the lead then and 20 ticks before.
A learned skill acts by deltas on the target and (before the target was in its
observation) could not see it; this is how a runaway target showed up
(docs/findings-skill.md, section 8).

The finding it backs: docs/findings-skill.md, section 8.
"""
from __future__ import annotations

import argparse

import numpy as np

from forgeplus_control.budgets import default_budget_n
from forgeplus_control.episode import EpisodeSettings, TickCommand, episode_default, run_episode
from forgeplus_control.impedance import ImpedanceController
from forgeplus_control.policy import Skill, load_skill
from forgeplus_sim import World, default_config


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("gripper")
    p.add_argument("object_class")
    p.add_argument("--policy", default="learned")
    p.add_argument("--seed", type=int, default=7200)
    p.add_argument("--episodes", type=int, default=8)
    p.add_argument("--step-cap-s", type=float, default=episode_default("step_cap_s"))
    args = p.parse_args()
    factory, note = load_skill(args.policy, "gear", args.gripper)
    print(note)
    f_max = default_budget_n(args.object_class)
    world = World(default_config("gear", args.gripper, args.object_class))
    for seed in range(args.seed, args.seed + args.episodes):
        ctrls: list[ImpedanceController] = []
        rows: list[tuple[float, float, float]] = []

        def skill(w: World, c: ImpedanceController, f: float) -> Skill:
            ctrls.append(c)
            return factory(w, c, f)

        def on_tick(_: TickCommand) -> None:
            if ctrls:
                d = ctrls[-1].target_pos_m - world.truth().tcp_pos_m
                rows.append((-d[2], float(np.hypot(d[0], d[1])), world.last_contact.peak_env_normal_n))

        r = run_episode(world, seed, f_max, None, EpisodeSettings(k_max=0, step_cap_s=args.step_cap_s),
                        on_tick=on_tick, skill=skill)
        a = np.array(rows) * (1000.0, 1000.0, 1.0)
        k = int(np.argmax(a[:, 2]))
        print(f"seed {seed}: seated {r.seated}, {r.ticks} ticks, peak {r.peak_contact_n:.1f} N; lead below the TCP "
              f"p50 {np.percentile(a[:, 0], 50):.2f} / p99 {np.percentile(a[:, 0], 99):.2f} / max {a[:, 0].max():.1f} mm, "
              f"lateral max {a[:, 1].max():.1f} mm; at the peak: lead {a[k, 0]:.2f} mm, 20 ticks before "
              f"{a[max(0, k - 20), 0]:.2f} mm", flush=True)


if __name__ == "__main__":
    main()
