"""Probe: how much of a hover signature's ``net_insert`` is the observation's noise.

    .venv/bin/python benchmarks/probes/probe_signature_noise.py --seeds 7200 7201 7202 7203

Runs slip_tilt episodes of the learned skill in this process (Franka hand, fragile gear,
10 N) and, at each recovery decision, compares the window the detector hands the encoder
(the observed part height above the observed target, one sample per tick) with the true
part height over the same ticks: the signature's ``net_insert`` (first sample minus last),
the truth's, and the window's mean and spread. Prints one line per decision.

The finding it backs: docs/findings-benchmark.md, section 5.
"""
from __future__ import annotations

import argparse

import numpy as np

from forgeplus_control.episode import EpisodeSettings, RecoveryDecision, run_episode
from forgeplus_control.policy import load_skill
from forgeplus_sim import default_config
from forgeplus_sim.world import World


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[7200, 7201, 7202, 7203])
    p.add_argument("--gripper", default="franka_hand")
    args = p.parse_args()
    skill, note = load_skill("learned", "gear", args.gripper)
    cfg = default_config("gear", args.gripper, "abs_gear", disturbance="slip_tilt")
    print(f"policy: {note}\nnoise: part position {cfg.part_pos_noise_m * 1e3:g} mm, target {cfg.target_pos_noise_m * 1e3:g} "
          "mm (std per axis, per tick)")
    world = World(cfg)
    true_z: list[float] = []
    world.tick_observers.append(lambda w: true_z.append(float(w.data.xpos[w.part_body_id][2])))
    for seed in args.seeds:
        def hook(req, seed=seed):  # type: ignore[no-untyped-def]
            h = np.asarray(req.raw.height_above_target_m) * 1e3
            z = np.asarray(true_z[-len(h):]) * 1e3
            print(f"seed {seed} attempt {req.attempt} {req.failure}: window {len(h)} ticks; net_insert observed "
                  f"{h[0] - h[-1]:+.2f} mm, true {z[0] - z[-1]:+.2f} mm; observed height sd {h.std():.2f} mm, "
                  f"mean minus true mean "
                  f"{h.mean() - (z - float(world.data.site_xpos[world.target_site_id][2]) * 1e3).mean():+.2f} mm")
            return RecoveryDecision("regrasp")
        true_z.clear()
        run_episode(world, seed, 10.0, hook, EpisodeSettings(step_cap_s=25.0), skill=skill)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
