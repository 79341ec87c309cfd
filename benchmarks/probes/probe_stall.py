"""Probe: where the registered learned skill stalls in the bore (ABS, 10 N, seeds 7200-7205).

    .venv/bin/python benchmarks/probes/probe_stall.py robotiq_2f140

A tick is stalled when the part, in contact and not seated, is within 0.2 mm of its
height 30 ticks before. Prints per seed: seated, ticks, peak contact, stalled ticks and,
over them, the part's height above the seat [mm] (10/50/90th percentiles), its lateral
offset from the (believed) shaft [mm], its tilt [deg] and the contact [N] (medians).

The finding it backs: docs/findings-skill.md, section 6.
"""
import sys
import numpy as np
from forgeplus_sim import World, default_config, quat_tilt_rad
from forgeplus_control.episode import run_episode, EpisodeSettings
from forgeplus_control.policy import load_skill
g = sys.argv[1]
skill = load_skill("learned", "gear", g)[0]
for seed in range(7200, 7206):
    world = World(default_config("gear", g, "abs_gear"))
    rows = []
    def on_tick(c):
        t = world.truth()
        lateral = np.linalg.norm(t.part_pos_m[:2] - t.target_pos_m[:2] - world.target_offset_m[:2])
        rows.append((t.part_pos_m[2] - t.target_pos_m[2], lateral, np.degrees(quat_tilt_rad(t.part_up)),
                     world.last_contact.peak_env_normal_n, c.force_applied_n[2]))
    r = run_episode(world, seed, 10.0, None, EpisodeSettings(k_max=0, step_cap_s=15.0), on_tick=on_tick,
                    skill=skill)
    a = np.array(rows[r.staging_ticks:]) if len(rows) > r.staging_ticks else np.array(rows)
    a = a.reshape(-1, 5)
    dz = a[:, 0] * 1000
    # ticks spent within 0.2 mm of their value 30 ticks before, while in contact
    stalled = [(dz[k], a[k, 1] * 1000, a[k, 2], a[k, 3]) for k in range(30, len(dz))
               if abs(dz[k] - dz[k - 30]) < 0.2 and a[k, 3] > 0.5 and dz[k] > 0.6]
    st = np.array(stalled) if stalled else np.zeros((0, 4))
    print(g, seed, "seated", r.seated, "ticks", r.ticks, "peak", round(r.peak_contact_n, 1), "stalled ticks", len(st),
          "at dz mm", np.round(np.percentile(st[:, 0], [10, 50, 90]), 2) if len(st) else "-",
          "lateral mm", np.round(np.median(st[:, 1]), 2) if len(st) else "-",
          "tilt", np.round(np.median(st[:, 2]), 2) if len(st) else "-",
          "contact N", np.round(np.median(st[:, 3]), 1) if len(st) else "-")
