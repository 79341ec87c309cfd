"""Hold the part where the release head fired: would the part have reached its seat while held?

    .venv/bin/python benchmarks/release_hold.py --task gear --gripper franka_hand \\
        --object-class abs_gear --seeds 7209 7253

Each seed is run with the registered (or ``--policy``) checkpoint's release head never
firing (threshold 1e9); printed per seed: the first tick at or below the seat tolerance, the
height [mm] over the seat at ``--at-tick`` (the tick the head fired at the gate, if given)
and 60 and 240 ticks later, and the lowest height while held (findings-skill.md, sec. 14).
"""
from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from forgeplus_control.episode import EpisodeSettings, run_episode
from forgeplus_control.policy import LearnedSkill, load_policy
from forgeplus_sim import World, default_config
from forgeplus_sim.outcome import task_outcome


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", default="learned")
    p.add_argument("--task", default="gear")
    p.add_argument("--gripper", default="franka_hand")
    p.add_argument("--object-class", default="abs_gear")
    p.add_argument("--f-max", type=float, default=10.0)
    p.add_argument("--seeds", type=int, nargs="+", required=True)
    p.add_argument("--at-ticks", type=int, nargs="*", default=[], help="the gate's release tick of each seed")
    args = p.parse_args()
    policy = load_policy(args.policy, args.task, args.gripper)
    if policy.release_head is None:
        raise SystemExit("this checkpoint has no release head")
    policy = replace(policy, release_head=replace(policy.release_head, threshold=1e9))
    world = World(default_config(args.task, args.gripper, args.object_class, flow="pinned"))
    tolerance_mm = world.task.seat_tolerance_m * 1000
    for k, seed in enumerate(args.seeds):
        heights: list[float] = []

        def observe(w: World) -> None:
            heights.append(task_outcome(w).height_error_m * 1000)

        world.tick_observers.append(observe)
        result = run_episode(world, seed, args.f_max, None, EpisodeSettings(step_cap_s=15.0),
                             skill=lambda w, c, f: LearnedSkill(policy, w, c, f))
        world.tick_observers.remove(observe)
        h = np.array(heights[-result.ticks:])
        first = next((i + 1 for i, x in enumerate(h) if x <= tolerance_mm), None)
        line = f"seed {seed}: first at the seat at tick {first}, lowest {h.min():.3f} mm"
        if k < len(args.at_ticks):
            t = args.at_ticks[k]
            at = [h[min(t + dt, len(h)) - 1] for dt in (0, 60, 240)]
            line += f"; at tick {t}: {at[0]:.3f} mm, +60: {at[1]:.3f}, +240: {at[2]:.3f}"
        print(line, flush=True)


if __name__ == "__main__":
    main()
