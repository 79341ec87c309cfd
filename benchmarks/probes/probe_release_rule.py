"""Where would a release rule fire? The release head's logit on episodes held past the seat.

    .venv/bin/python benchmarks/probes/probe_release_rule.py --gripper franka_hand --object-class abs_gear \\
        --episodes 128 --out /tmp/rule/franka_abs.npz
    .venv/bin/python benchmarks/probes/probe_release_rule.py --analyse /tmp/rule/franka_abs.npz

Until the gripper opens, the trunk moves the same whatever the release head says (the head
reads the observation, it does not drive the arm), so one episode run with the head never
firing, held ``--hold-ticks`` past the seat, tells where any rule on the head's logit
would have fired and what the part was doing then. Recorded per tick: the registered
head's logit, the part's true height over its seat, whether it stood at its seat
(``reached_seat``), and the contact force. ``--analyse`` evaluates rules on such a file: a
threshold (the head's own, or shifted) and a persistence (the window mean above the
threshold that many ticks in a row); printed per rule: early fires (the part not at its
seat on the firing tick), no fire within the recorded ticks, and the delay past the first
seated tick.

Seeds start at 600000 by default: no training (100000), validation (300000), head
(500000) or evaluation (below 100000) run uses them, so a rule read off here is not read
off the gates it is tested on.

The finding it backs: docs/findings-skill.md, section 15.
"""
from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

from forgeplus_control.budgets import default_budget_n
from forgeplus_control.episode import EpisodeSettings, run_episode
from forgeplus_control.impedance import ImpedanceController
from forgeplus_control.model import ReleaseHead
from forgeplus_control.policy import LearnedSkill, load_policy
from forgeplus_sim import World, default_config
from forgeplus_sim.outcome import task_outcome
from forgeplus_train.release_head import fire_levels

PROBE_SEED = 600_000


class _Held(LearnedSkill):
    """The learned skill with its head watching, not opening: it records the head's logit
    and the truth every tick, and opens once the part has stood seated ``hold`` ticks."""

    def __init__(self, policy, world: World, controller: ImpedanceController, f_max_n: float,
                 head: ReleaseHead, hold: int, rows: list[tuple[float, float, bool, float]]) -> None:
        super().__init__(replace(policy, release_head=None), world, controller, f_max_n)
        self.head, self.hold, self.rows = head, hold, rows
        self._seated = 0

    def wants_release(self, features: np.ndarray, action: np.ndarray) -> bool:
        at = task_outcome(self.world)
        self.rows.append((self.head.logit(features), at.height_error_m * 1000, at.reached_seat,
                          self.world.last_contact.peak_env_normal_n))
        self._seated = self._seated + 1 if at.reached_seat else 0
        return self._seated >= self.hold

    @property
    def confirm_ticks(self) -> int:
        return 1


def record(args: argparse.Namespace) -> None:
    policy = load_policy(args.policy, args.task, args.gripper)
    if policy.release_head is None:
        raise SystemExit("this checkpoint has no release head")
    cfg = default_config(args.task, args.gripper, args.object_class, flow=args.flow)
    world = World(cfg)
    f_max = args.f_max if args.f_max is not None else default_budget_n(cfg.object_class)
    episodes: list[np.ndarray] = []
    for i in range(args.episodes):
        rows: list[tuple[float, float, bool, float]] = []
        run_episode(world, args.seed + i, f_max, None, EpisodeSettings(step_cap_s=args.step_cap_s),
                    skill=lambda w, c, f: _Held(policy, w, c, f, policy.release_head, args.hold_ticks, rows))
        episodes.append(np.array(rows, dtype=float).reshape(-1, 4))
        a = episodes[-1]
        first = int(np.argmax(a[:, 2] > 0)) if a[:, 2].any() else -1
        print(f"[{i + 1}/{args.episodes}] seed {args.seed + i}: {len(a)} ticks, first seated at {first}, "
              f"lowest {a[:, 1].min():.3f} mm, peak {a[:, 3].max():.1f} N", flush=True)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(args.out, *episodes, threshold=policy.release_head.threshold,
                            window=policy.release_head.window_ticks, seed=args.seed, f_max=f_max,
                            cell=f"{args.task}/{args.gripper}/{args.object_class}/{args.flow}")


def fire_tick(logit: np.ndarray, threshold: float, window: int, persist: int) -> int:
    """The first tick at which the mean of the last ``window`` logits has been above
    ``threshold`` on each of the last ``persist`` ticks; -1 if none."""
    run = 0
    for t, level in enumerate(fire_levels(logit, np.ones(len(logit), dtype=bool), window)):
        run = run + 1 if level > threshold else 0
        if run >= persist:
            return t
    return -1


def analyse(path: Path, shifts: list[float], persists: list[int]) -> None:
    z = np.load(path)
    eps = [z[k] for k in sorted((k for k in z.files if k.startswith("arr_")), key=lambda s: int(s[4:]))]
    base, window = float(z["threshold"]), int(z["window"])
    print(f"{z['cell']}: {len(eps)} episodes, head threshold {base:.3f}, window {window}, F_max {float(z['f_max'])}")
    # each episode's highest window mean on a tick the part is not at its seat: a rule without
    # persistence fires early exactly where this is above its threshold
    top = np.array([fire_levels(a[:, 0], a[:, 2] <= 0, window).max(initial=-np.inf) for a in eps]) - base
    print("the episodes' highest window mean on a tick not at the seat (before it, or back over the line after it), "
          "over the head's threshold: "
          f"p50 {np.median(top):+.3f}, p90 {np.percentile(top, 90):+.3f}, p99 {np.percentile(top, 99):+.3f}; "
          f"the 8 highest {np.round(np.sort(top)[-8:], 3).tolist()}")
    print("| threshold | persist | early | no fire | delay past seat p50 / p95 / max [ticks] | height at fire p99 [mm] "
          "| peak contact to the fire p95 / max [N] |")
    print("|---|---|---|---|---|---|---|")
    for s in shifts:
        for p in persists:
            early = never = 0
            delays, heights, peaks = [], [], []
            for a in eps:
                t = fire_tick(a[:, 0], base + s, window, p)
                if t < 0:
                    never += 1
                    continue
                heights.append(a[t, 1])
                peaks.append(a[: t + 1, 3].max())
                if a[t, 2] <= 0:
                    early += 1
                else:
                    delays.append(t - int(np.argmax(a[:, 2] > 0)))
            d = np.array(delays) if delays else np.array([np.nan])
            print(f"| {base + s:.3f} ({s:+.2f}) | {p} | {early} | {never} | {np.median(d):.0f} / "
                  f"{np.percentile(d, 95):.0f} / {d.max():.0f} | {np.percentile(heights, 99) if heights else float('nan'):.3f} | "
                  f"{np.percentile(peaks, 95) if peaks else float('nan'):.1f} / {max(peaks, default=float('nan')):.1f} |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", default="learned")
    p.add_argument("--task", default="gear")
    p.add_argument("--gripper", default="franka_hand")
    p.add_argument("--object-class", default="abs_gear")
    p.add_argument("--flow", default="pinned")
    p.add_argument("--f-max", type=float, default=None, help="default: the class budget")
    p.add_argument("--episodes", type=int, default=64)
    p.add_argument("--seed", type=int, default=PROBE_SEED)
    p.add_argument("--hold-ticks", type=int, default=240, help="open once the part has stood seated this long")
    p.add_argument("--step-cap-s", type=float, default=15.0)
    p.add_argument("--out", type=Path)
    p.add_argument("--analyse", type=Path, help="evaluate rules on a recorded file instead")
    p.add_argument("--shifts", type=float, nargs="+", default=[0.0, 0.1, 0.2, 0.3, 0.5])
    p.add_argument("--persists", type=int, nargs="+", default=[1, 4, 8, 16, 24])
    args = p.parse_args()
    if args.analyse is not None:
        analyse(args.analyse, args.shifts, args.persists)
    elif args.out is None:
        p.error("--out is needed to record (or --analyse FILE)")
    else:
        record(args)


if __name__ == "__main__":
    main()
