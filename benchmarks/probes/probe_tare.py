"""Probe: how much of the held part's weight the wrist F/T tare takes, and what the rest does.

    .venv/bin/python benchmarks/probes/probe_tare.py                       # the tare of every task, gripper and class
    .venv/bin/python benchmarks/probes/probe_tare.py --episodes robotiq_2f140 glass_bottle --seeds 7300 7301 7302 7303

The tare (``forgeplus_sim.sensing.FtCompensator.tare``, called by the staging after the grip
closes and settles) takes one sample of the external force as the payload's weight. The
first table gives, per task, gripper and class, that sample as a share of the part's weight
(``body_mass * g``) at each seed, and what stays in the compensated reading in free space
(weight minus tare); ``--settle-s`` lengthens the settle before the tare (a what-if).

``--episodes GRIPPER CLASS`` then runs the bottle tilt (recovery none, the class budget, the
registered learned skill, the gate's 30 s cap) twice per seed: with the tare as it is, and with
the tare replaced by the part's true weight (a what-if, not the world), and prints the wrist
force the detector saw in free space (the median over the skill's first 2 s) and its detections.
Measurement, no tuning.

The finding it backs: docs/findings-recovery.md, section 4e.
"""
from __future__ import annotations

import argparse
import statistics
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from forgeplus_control import detector
from forgeplus_control.budgets import default_budget_n
from forgeplus_control.episode import EpisodeSettings, run_episode
from forgeplus_control.policy import load_skill
from forgeplus_sim import World, default_config, sensing, staging
from forgeplus_sim.config import GRIPPERS

TASKS = {"bottle": ("glass_bottle", "robust_bottle"), "gear": ("abs_gear", "steel_gear")}
SEEDS = (7300, 7301, 7302, 7303)
GRIP_SETTLE_S = 0.15  # the pinned staging's settle before its tare (staging._stage_pinned)


@contextmanager
def _recording_tare(taken: list[float], true_weight_n: float | None = None) -> Iterator[None]:
    """Record every tare's vertical weight [N]; with ``true_weight_n``, set the tare to it."""
    orig = sensing.FtCompensator.tare

    def tare(self: Any, data: Any) -> None:
        orig(self, data)
        taken.append(float(-self._payload_force_w[2]))
        if true_weight_n is not None:
            self._payload_force_w = np.array([0.0, 0.0, -true_weight_n])

    sensing.FtCompensator.tare = tare  # type: ignore[method-assign]
    try:
        yield
    finally:
        sensing.FtCompensator.tare = orig  # type: ignore[method-assign]


def _weight_n(world: World) -> float:
    return float(world.model.body_mass[world.part_body_id] * -world.model.opt.gravity[2])


@contextmanager
def _grip_settle(settle_s: float | None) -> Iterator[None]:
    """With ``settle_s``, the staging's settle between the grip and the tare lasts that long."""
    orig = staging._settle

    def settle(drive: Any, q: Any, seconds: float, *args: Any, **kwargs: Any) -> int:
        chosen = settle_s if settle_s is not None and seconds == GRIP_SETTLE_S else seconds
        return int(orig(drive, q, chosen, *args, **kwargs))

    staging._settle = settle  # type: ignore[assignment]
    try:
        yield
    finally:
        staging._settle = orig


def tare_table(seeds: tuple[int, ...], settle_s: float | None = None) -> list[str]:
    lines = [f"Settle between the grip and the tare: {GRIP_SETTLE_S if settle_s is None else settle_s:g} s"
             f"{'' if settle_s is None else ' (a what-if, not the world)'}.", "",
             "| task | gripper | class | weight N | tared / weight, per seed | left in the reading N |",
             "|---|---|---|---|---|---|"]
    for task, classes in TASKS.items():
        for gripper in GRIPPERS:
            for cls in classes:
                shares, left = [], []
                for seed in seeds:
                    world, taken = World(default_config(task, gripper, cls, disturbance="none")), list[float]()
                    with _recording_tare(taken), _grip_settle(settle_s):
                        staging.stage(world, seed)
                    weight = _weight_n(world)
                    shares.append(f"{taken[0] / weight:.1%}")
                    left.append(weight - taken[0])
                lines.append(f"| {task} | {gripper} | {cls} | {weight:.3f} | {' '.join(shares)} | "
                             f"{min(left):.3f}-{max(left):.3f} |")
    return lines


def _episode(gripper: str, cls: str, seed: int, true_tare: bool) -> tuple[float, list[str], bool]:
    """(median |F| the detector saw over the skill's first 2 s [N], detections, seated)."""
    world = World(default_config("bottle", gripper, cls, disturbance="bottle_tilt"))
    skill, _note = load_skill("learned", "bottle", gripper)
    seen: list[float] = []
    orig = detector.FailureDetector.update

    def update(self: Any, force: np.ndarray, height_m: float, tilt_deg: float = 0.0) -> Any:
        seen.append(float(np.linalg.norm(force)))
        return orig(self, force, height_m, tilt_deg)

    detector.FailureDetector.update = update  # type: ignore[method-assign, assignment]
    taken: list[float] = []
    try:
        with _recording_tare(taken, _weight_n(world) if true_tare else None):
            res = run_episode(world, seed, default_budget_n(cls), None, EpisodeSettings(), skill=skill)
    finally:
        detector.FailureDetector.update = orig  # type: ignore[method-assign]
    return statistics.median(seen[:240]), [str(d["failure"]) for d in res.detections], res.seated


def episode_table(gripper: str, cls: str, seeds: tuple[int, ...]) -> list[str]:
    lines = [f"bottle_tilt, {gripper}, {cls}, recovery none, budget {default_budget_n(cls):g} N, 30 s cap "
             f"(hover detector: no contact below {detector.DetectorParams().hover_contact_n:g} N)", "",
             "| seed | tare | median free-space force N | detections | seated |", "|---|---|---|---|---|"]
    for seed in seeds:
        for true_tare in (False, True):
            force, found, seated = _episode(gripper, cls, seed, true_tare)
            lines.append(f"| {seed} | {'true weight (what-if)' if true_tare else 'as staged'} | {force:.2f} | "
                         f"{', '.join(found) or 'none'} | {seated} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    p.add_argument("--settle-s", type=float, default=None,
                   help="the tare table with this settle between the grip and the tare (a what-if)")
    p.add_argument("--episodes", nargs=2, metavar=("GRIPPER", "CLASS"), default=None,
                   help=f"also run the bottle tilt with both tares (gripper: {', '.join(GRIPPERS)}; "
                        f"class: {', '.join(TASKS['bottle'])})")
    args = p.parse_args(argv)
    seeds = tuple(args.seeds)
    if args.episodes is not None and (args.episodes[0] not in GRIPPERS or args.episodes[1] not in TASKS["bottle"]):
        p.error(f"--episodes GRIPPER CLASS: gripper one of {', '.join(GRIPPERS)}, class one of {', '.join(TASKS['bottle'])}")
    print("\n".join(tare_table(seeds, args.settle_s)), flush=True)
    if args.episodes is not None:
        print("\n" + "\n".join(episode_table(args.episodes[0], args.episodes[1], seeds)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
