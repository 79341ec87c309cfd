"""Train the input-skip release head of a learned checkpoint (FORGE-plus, sec. 5: one linear
layer on the raw observation plus ``F_cmd``; the trunk and the arm outputs untouched).

    .venv/bin/python -m forgeplus_train.release_head --policy learned --task gear \\
        --gripper franka_hand --out /tmp/heads/gear_franka_hand.pt

The head is fitted on the states the checkpoint's own trunk visits, so that what it is
trained on is what it will see (the paper's traps are the requirements here):

- **Labels** (training only, from the world's geometric truth): a tick is positive once the
  part has stood at its seat (:attr:`~forgeplus_sim.outcome.TaskOutcome.reached_seat`:
  upright, on target, not above the seat tolerance; a gear pressed past it into its seat
  counts) for ``LABEL_DELAY_TICKS`` (5) ticks in a row. ``--label-margin-sigmas K`` (default
  0, as the registered heads were trained) starts the label only K standard deviations of the
  head's height estimate below the tolerance line (:func:`label_margin_m`); the ticks at the
  seat but above it are then neither positive nor fitted. With K = 2 the early releases of
  the ABS gear at the gates went from 9 to 5 of 256 on the Franka hand and stayed at 2 on
  the 2F-140 (findings section 14). The paper's 20-tick settle taught the head to
  wait while the seating press went on, and that broke parts.
- **No post-open sample**: a tick is recorded only while the gripper is still closed; what
  comes after the gripper opened carries no release decision (label poison).
- **Rounds**: round 0 opens the gripper by the label (``ORACLE_HOLD_TICKS`` after it turns
  positive, so that each episode gives positives); each later round deploys the head fitted
  so far with its threshold (the label opens only if the head has not ``FALLBACK_TICKS``
  after it turned positive), so the head's own early and late decisions are visited and
  labelled, and the data of every round is refitted together.
- **The fit**: a class-balanced, ridge-regularized logistic regression (Newton's method) on
  the standardized inputs (:data:`~forgeplus_control.policy.HEAD_INPUTS`: the part's
  height over its believed target and ``F_cmd``; the ticks between the seat and the label
  left out), then the standardization **folded into the weights**, and the
  **threshold set after folding**, on the folded weights and the raw features, in the
  deployed rule (the logit's mean over the last
  :data:`~forgeplus_control.policy.HEAD_WINDOW_TICKS` ticks above it): above every window
  ending before the seat of every episode, at the middle of the gap up to the lowest window
  that still fires after the label turned positive, and at least
  ``--threshold-margin-sigmas`` standard deviations of the head's height estimate above the
  highest pre-seat window (the floor). Without the margin, a new episode's highest pre-seat
  window tops the floor of n training episodes with a chance of about 1/n, and the ABS gear
  opened early 9 times in 256 (findings section 15).

Episodes follow :class:`HeadPlan`: the training plan (both classes, both flows, ``F_cmd``
over 5-120 N, a quarter disturbed with seeded primitives) with half of them at the class
budget instead (the budgets the head decides under), on seeds from 500000,
far from training (100000), validation (300000) and evaluation (below 100000). The output is
the checkpoint with the head (and each round's, ``<stem>.round<r>.pt``); ``<out>.json`` is the
trunk's manifest with ``release_head``: the rounds, their episodes, fits and thresholds;
``<stem>.data.npz`` keeps the recorded ticks to look into. What failed first, and why:
``docs/findings-skill.md``, sections 12 and 14.

Its length (about 350 lines) is one training procedure end to end: the data collection,
the fit, the threshold and the command that runs them in rounds.
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from forgeplus_sim import GRIPPERS, TASKS, World, WorldConfig, classes_for_task, default_config
from forgeplus_sim.errors import ForgeplusError
from forgeplus_sim.outcome import task_outcome

from forgeplus_control.checkpoint import save_checkpoint
from forgeplus_control.budgets import default_budget_n
from forgeplus_control.episode import run_episode
from forgeplus_control.impedance import ImpedanceController
from forgeplus_control.model import HEAD_DIM, HEAD_INPUTS, HEAD_WINDOW_TICKS, MlpPolicy, ReleaseHead
from forgeplus_control.policy import POLICY_CHOICES, LearnedSkill, load_policy

from forgeplus_eval.provenance import code_version, machine

from .errors import TrainError
from .plan import EpisodeSpec, TrainingPlan, episode_setup

__all__ = ["HeadData", "HeadPlan", "choose_threshold", "collect_head_data", "fire_levels", "fit_logistic", "fold", "main",
           "train_head"]

LABEL_DELAY_TICKS = 5
ORACLE_HOLD_TICKS = 10  # round 0: the label opens this many ticks after it turned positive
FALLBACK_TICKS = 40  # later rounds: the label opens if the head has not by then
HEAD_SEED = 500_000
HEIGHT_INPUT = 32  # the feature of the part's height over its believed target [m]
THRESHOLD_MARGIN_SIGMAS = 3.0  # benchmarks/probes/probe_release_rule.py on seeds 600000 on (findings section 15)


def label_margin_m(config: WorldConfig, window_ticks: int, belief_ticks: int, sigmas: float) -> float:
    """How far below the seat tolerance a positive label starts [m]: ``sigmas`` standard
    deviations of the height the head reads, the mean over its window of the part's position
    (noise ``part_pos_noise_m`` a tick) over the believed target (the mean of ``belief_ticks``
    observations, noise ``target_pos_noise_m`` each)."""
    var = config.part_pos_noise_m ** 2 / window_ticks + config.target_pos_noise_m ** 2 / max(belief_ticks, 1)
    return sigmas * math.sqrt(var)


@dataclass
class HeadData:
    """Recorded ticks (features ``x``, label ``y``, geometrically ``seated``), and the
    episode each belongs to (ticks of an episode are in order)."""

    x: list[np.ndarray] = field(default_factory=list)
    y: list[bool] = field(default_factory=list)
    seated: list[bool] = field(default_factory=list)
    episode: list[int] = field(default_factory=list)
    belief_ticks: list[int] = field(default_factory=list)  # observations of the target in its belief so far

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return (np.asarray(self.x).reshape(-1, HEAD_DIM), np.asarray(self.y, dtype=bool),
                np.asarray(self.seated, dtype=bool), np.asarray(self.episode, dtype=int))


@dataclass(frozen=True, kw_only=True)
class HeadPlan(TrainingPlan):
    """The training plan, with a share of the episodes at their class's budget: the head
    decides the release at the budgets it is deployed under, and a gear at its 10 N budget
    stalls a few tenths of a millimetre above the seat for tens of ticks, a state the plan's
    5-120 N range visits in about 4% of its episodes."""

    budget_share: float = 0.5

    def specs(self, round_: int) -> list[EpisodeSpec]:
        rng = np.random.default_rng([self.seed, round_, 2])
        return [replace(s, f_cmd_n=default_budget_n(s.object_class)) if rng.random() < self.budget_share else s
                for s in super().specs(round_)]


class _HeadCollector(LearnedSkill):
    """The learned skill whose release is decided by the label (round 0) or by a head under
    training (later rounds), recording every tick before the gripper opens."""

    def __init__(self, policy: MlpPolicy, world: World, controller: ImpedanceController, f_max_n: float,
                 data: HeadData, episode: int, head: ReleaseHead | None, label_margin_sigmas: float = 0.0) -> None:
        super().__init__(replace(policy, release_head=None), world, controller, f_max_n)
        self.data, self.episode, self.head = data, episode, head
        self.label_margin_sigmas = label_margin_sigmas
        self._seated_run = 0  # consecutive ticks the part has stood seated
        self._positive = 0  # ticks since the label turned positive
        self.opened_by = ""  # what asked the release last: "label" or "head"

    def wants_release(self, features: np.ndarray, action: np.ndarray) -> bool:
        at = task_outcome(self.world)  # training only: the geometric truth
        seated = at.reached_seat
        window = self.head.window_ticks if self.head is not None else HEAD_WINDOW_TICKS
        assert self._belief is not None  # a head extends a checkpoint of the current feature set
        line = self.world.task.seat_tolerance_m - label_margin_m(self.world.config, window, self._belief.n,
                                                                 self.label_margin_sigmas)
        self._seated_run = self._seated_run + 1 if seated and at.height_error_m <= line else 0
        label = self._seated_run >= LABEL_DELAY_TICKS
        self._positive = self._positive + 1 if label else 0
        d = self.data
        d.x.append(features[:HEAD_DIM].copy())
        d.y.append(label)
        d.seated.append(seated)
        d.episode.append(self.episode)
        d.belief_ticks.append(self._belief.n)
        if self.head is not None and self.head_says(self.head, features):
            self.opened_by = "head"
            return True
        self.opened_by = "label"
        return self._positive > (ORACLE_HOLD_TICKS if self.head is None else FALLBACK_TICKS)

    @property
    def confirm_ticks(self) -> int:
        return 1  # the head's rule is its window; the label's is its hold


def collect_head_data(policy: MlpPolicy, plan: TrainingPlan, round_: int, data: HeadData,
                      head: ReleaseHead | None = None, first_episode: int = 0,
                      progress: bool = False, label_margin_sigmas: float = 0.0) -> list[dict[str, Any]]:
    """Run one round of ``plan`` on ``policy``'s trunk, adding its ticks to ``data``."""
    worlds: dict[tuple[str, str, str], World] = {}
    records = []
    specs = plan.specs(round_)
    t0 = time.perf_counter()
    for k, spec in enumerate(specs):
        world, settings, hook = episode_setup(plan, spec, worlds)
        index = first_episode + k
        before = len(data.y)
        made: list[_HeadCollector] = []

        def skill(w: World, c: ImpedanceController, f: float, i: int = index) -> _HeadCollector:
            made.append(_HeadCollector(policy, w, c, f, data, i, head, label_margin_sigmas))
            return made[-1]

        result = run_episode(world, spec.seed, spec.f_cmd_n, hook, settings, skill=skill)
        opened_by = made[-1].opened_by if result.release_tick is not None else ""
        records.append({**asdict(spec), "seated": result.seated, "bad_release": result.bad_release,
                        "release_tick": result.release_tick, "opened_by": opened_by, "samples": len(data.y) - before,
                        "positives": int(sum(data.y[before:]))})
        if progress:
            eta = (time.perf_counter() - t0) / (k + 1) * (len(specs) - k - 1)
            print(f"    [{k + 1}/{len(specs)}] seed {spec.seed} {spec.object_class} {spec.flow} {spec.disturbance}: "
                  f"{'seated' if result.seated else 'not seated'}{' BAD RELEASE' if result.bad_release else ''}, "
                  f"opened by {opened_by or 'nothing'}, "
                  f"{records[-1]['samples']} ticks; round ETA {eta:.0f} s", flush=True)
    return records


def fit_logistic(x: np.ndarray, y: np.ndarray, ridge: float = 1e-3, iters: int = 50,
                 balanced: bool = False) -> np.ndarray:
    """Weights (bias last) of a ridge-regularized logistic regression by Newton's method;
    ``balanced``: positives and negatives weigh the same in total."""
    a = np.c_[x, np.ones(len(x))]
    y = np.asarray(y, dtype=float)
    n_pos = y.sum()
    sw = np.where(y > 0, 0.5 / n_pos, 0.5 / (len(y) - n_pos)) * len(y) if balanced and 0 < n_pos < len(y) \
        else np.ones(len(y))
    w = np.zeros(a.shape[1])
    for _ in range(iters):
        p = 1.0 / (1.0 + np.exp(-np.clip(a @ w, -50, 50)))
        grad = a.T @ (sw * (p - y)) / len(y) + ridge * np.r_[w[:-1], 0.0]
        hess = (a * (sw * p * (1 - p))[:, None]).T @ a / len(y) + ridge * np.eye(len(w))
        step = np.linalg.solve(hess, grad)
        w -= step
        if np.abs(step).max() < 1e-10:
            break
    return w


def fold(w_z: np.ndarray, mean: np.ndarray, std: np.ndarray) -> tuple[np.ndarray, float]:
    """The weights and bias on raw features of a linear layer on standardized ones
    (``w . (x - mean) / std + b``)."""
    w = w_z[:-1] / std
    return w, float(w_z[-1] - w @ mean)


def fire_levels(logit: np.ndarray, mask: np.ndarray, window: int) -> np.ndarray:
    """For each tick t with ``mask[t]``, the mean logit over the ``window`` ticks ending at
    t (the highest threshold at which the release would fire at t); -inf where fewer ticks."""
    out = np.full(len(logit), -np.inf)
    sums = np.r_[0.0, np.cumsum(logit)]
    out[window - 1:] = (sums[window:] - sums[:-window]) / window  # the window ending at each tick
    return np.where(mask, out, -np.inf)


def choose_threshold(logit: np.ndarray, y: np.ndarray, seated: np.ndarray, episode: np.ndarray,
                     window: int = HEAD_WINDOW_TICKS, margin: float = 0.0) -> dict[str, Any]:
    """The operating threshold of the rule "the mean of the last ``window`` logits above
    it" on per-tick ``logit`` s: above every level at which some episode would fire on a
    tick it is not at its seat (``floor``), at the middle of the gap up to the lowest level
    at which every episode with a positive tick still fires on one (``ceiling``, over the
    recorded ticks); just above ``floor`` if there is no gap; and at least ``margin`` above
    ``floor`` (the episodes that would then not fire within their recorded ticks are
    counted). The floor is the highest of the training episodes' pre-seat levels, and a new
    episode's own highest is above it with a chance of about one in the number of episodes,
    whatever the noise: the margin is what keeps new episodes shut (findings section 15)."""
    floor, fire = -np.inf, []
    for e in np.unique(episode):
        m = episode == e
        s, lab, seat = logit[m], y[m], seated[m]
        floor = max(floor, float(fire_levels(s, ~seat, window).max(initial=-np.inf)))
        if lab.any():
            fire.append(float(fire_levels(s, lab, window).max(initial=-np.inf)))
    fire_a = np.array(fire)
    ceiling = float(fire_a.min()) if fire else np.inf
    if not np.isfinite(floor):
        floor = float(logit.min()) - 1.0
    gap = ceiling > floor
    threshold = 0.5 * (floor + ceiling) if gap and np.isfinite(ceiling) else floor + 1e-3 * max(1.0, abs(floor))
    final = max(threshold, floor + margin)
    return {"threshold": float(final), "threshold_without_margin": float(threshold),
            "floor": floor, "ceiling": ceiling, "separable": bool(gap), "margin": float(margin),
            "episodes_with_positives": len(fire), "would_not_fire": int((fire_a <= final).sum())}


def train_head(x: np.ndarray, y: np.ndarray, seated: np.ndarray, episode: np.ndarray, ridge: float = 1e-3,
               inputs: tuple[int, ...] = HEAD_INPUTS, window_ticks: int = HEAD_WINDOW_TICKS,
               margin_m: float = 0.0) -> tuple[ReleaseHead, dict[str, Any]]:
    """Fit, fold, and set the threshold on the folded weights (see the module docstring),
    at least ``margin_m`` of the part's believed height below the floor's (:func:`choose_threshold`;
    in logit, the margin times the folded weight on the height over the believed target).
    The fit leaves out the ticks between the seat and the label (at the seat, not yet
    labelled: neither a release to learn nor one to avoid); the threshold sees every tick."""
    if not y.any() or y.all():
        raise TrainError("the release head needs positive and negative ticks; the data has "
                           f"{int(y.sum())} positives of {len(y)}")
    fit_on = ~seated | y
    z = x[:, list(inputs)]
    mean, std = z[fit_on].mean(0), np.maximum(z[fit_on].std(0), 1e-9)
    w_z = fit_logistic((z[fit_on] - mean) / std, y[fit_on], ridge=ridge, balanced=True)
    weight, bias = fold(w_z, mean, std)
    head = ReleaseHead(weight, bias, 0.0, inputs=inputs, window_ticks=window_ticks)
    if margin_m > 0.0 and HEIGHT_INPUT not in inputs:
        raise TrainError(f"a threshold margin in metres needs the head to read the part's height (feature "
                         f"{HEIGHT_INPUT}); its inputs are {list(inputs)}")
    # the logit falls as the part sinks: a margin of height below the floor's is this much logit above it
    margin = margin_m * abs(float(weight[inputs.index(HEIGHT_INPUT)])) if margin_m > 0.0 else 0.0
    logit = head.logits(x)  # on the folded numbers, as deployed
    chosen = choose_threshold(logit, y, seated, episode, window_ticks, margin)
    head.threshold = chosen["threshold"]
    fit = {**chosen, "ticks": len(y), "positives": int(y.sum()), "ridge": ridge, "inputs": list(inputs),
           "window_ticks": window_ticks, "margin_m": margin_m}
    head.meta = {"fit": fit}
    return head, fit


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m forgeplus_train.release_head", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", default="learned", help=POLICY_CHOICES.replace("expert (the training-only "
                                                                               "scripted expert) or ", ""))
    p.add_argument("--task", default="gear", choices=TASKS)
    p.add_argument("--gripper", default="franka_hand", choices=GRIPPERS)
    p.add_argument("--episodes", type=int, default=48, help="per round")
    p.add_argument("--rounds", type=int, default=4, help="round 0 opens by the label; later ones by the head")
    p.add_argument("--seed", type=int, default=HEAD_SEED)
    p.add_argument("--budget-share", type=float, default=HeadPlan().budget_share,
                   help="of the episodes, those at the class budget (the rest: the training plan's F_cmd range)")
    p.add_argument("--ridge", type=float, default=1e-3)
    p.add_argument("--window-ticks", type=int, default=HEAD_WINDOW_TICKS,
                   help="the logit's running mean over this many ticks is what crosses the threshold")
    p.add_argument("--inputs", type=int, nargs="+", default=list(HEAD_INPUTS),
                   help=f"the raw features the head reads (indices 0-{HEAD_DIM - 1}; policy.py's table)")
    p.add_argument("--label-margin-sigmas", type=float, default=0.0,
                   help="start the label this many standard deviations of the head's height estimate below the "
                        "seat tolerance (0: at it, as the registered heads)")
    p.add_argument("--threshold-margin-sigmas", type=float, default=THRESHOLD_MARGIN_SIGMAS,
                   help="set the threshold at least this many standard deviations of the head's height estimate "
                        "above the highest pre-seat level of the training episodes (0: at it, as the heads "
                        f"registered before findings section 15; default {THRESHOLD_MARGIN_SIGMAS:g})")
    p.add_argument("--out", type=Path, required=True)
    return p


def window_sigma_m(config: WorldConfig, belief_ticks: np.ndarray, y: np.ndarray, window_ticks: int) -> float:
    """One standard deviation of the height the head reads where it decides: its window's
    mean of the part's position over the believed target, at the median number of target
    observations in the belief (``belief_ticks``, per tick) on the labelled ticks ``y``
    (:func:`label_margin_m`)."""
    return label_margin_m(config, window_ticks, int(np.median(belief_ticks[y] if y.any() else belief_ticks)), 1.0)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.policy == "expert":
            raise TrainError("a release head extends a learned checkpoint, not the scripted expert")
        trunk = load_policy(args.policy, args.task, args.gripper)
        if args.rounds < 1 or args.episodes < 1:
            raise TrainError("--rounds and --episodes must be at least 1")
    except ForgeplusError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    plan = HeadPlan(task=args.task, gripper=args.gripper, object_classes=classes_for_task(args.task),
                    episodes=args.episodes, seed=args.seed, budget_share=args.budget_share)
    data, deployed, rounds = HeadData(), None, list[dict[str, Any]]()
    report: dict[str, Any] = {"trunk": trunk.path, "trunk_sha256": trunk.sha256, "plan": asdict(plan),
                              "inputs": list(args.inputs), "ridge": args.ridge, "window_ticks": args.window_ticks,
                              "label_delay_ticks": LABEL_DELAY_TICKS,
                              "label_margin_sigmas": args.label_margin_sigmas,
                              "threshold_margin_sigmas": args.threshold_margin_sigmas,
                              "oracle_hold_ticks": ORACLE_HOLD_TICKS,
                              "fallback_ticks": FALLBACK_TICKS, "rounds": rounds}
    config = default_config(args.task, args.gripper)  # the observation noise the margin is measured in
    t0 = time.perf_counter()
    for r in range(args.rounds):
        print(f"round {r}: {'the label opens' if deployed is None else 'the head opens'}", flush=True)
        records = collect_head_data(trunk, plan, r, data, deployed, first_episode=r * args.episodes, progress=True,
                                    label_margin_sigmas=args.label_margin_sigmas)
        x, y, seated, episode = data.arrays()
        margin_m = args.threshold_margin_sigmas * window_sigma_m(config, np.asarray(data.belief_ticks), y,
                                                                 args.window_ticks)
        head, fit = train_head(x, y, seated, episode, ridge=args.ridge, inputs=tuple(args.inputs),
                               window_ticks=args.window_ticks, margin_m=margin_m)
        # the next round opens at the threshold without the margin: held longer in the rounds,
        # gears flickering at the line raised the floor and turned the fit's F_cmd weight
        # negative, and the steel gear was then pressed until it broke (findings section 15)
        deployed = replace(head, threshold=fit["threshold_without_margin"])
        rounds.append({"round": r, "episodes": records, "fit": fit,
                       "bad_releases": sum(bool(e["bad_release"]) for e in records),
                       "seated": sum(bool(e["seated"]) for e in records),
                       "opened_by_head": sum(e["opened_by"] == "head" for e in records)})
        print(f"round {r}: {rounds[-1]['seated']}/{len(records)} seated, {rounds[-1]['bad_releases']} bad releases, "
              f"{rounds[-1]['opened_by_head']} opened by the head; "
              f"fit on {fit['ticks']} ticks ({fit['positives']} positive): threshold {fit['threshold']:.3f} "
              f"(floor {fit['floor']:.3f}, ceiling {fit['ceiling']:.3f}, margin {fit['margin']:.3f} = "
              f"{margin_m * 1000:.3f} mm), {fit['would_not_fire']} would not fire within their recorded ticks "
              f"(which end where the head without the margin opened); "
              f"{time.perf_counter() - t0:.0f} s", flush=True)
        _save(trunk, head, args, report, time.perf_counter() - t0, r)
        # the ticks, to look into (not a checkpoint)
        np.savez_compressed(args.out.with_suffix(".data.npz"), x=x, y=y, seated=seated, episode=episode)
    return 0


def _save(trunk: MlpPolicy, head: ReleaseHead, args: argparse.Namespace, report: dict[str, Any], wall_s: float,
          round_: int) -> None:
    """Write the checkpoint with the head after each round: ``--out`` and ``<stem>.round<r>.pt``."""
    head.meta.update({"trunk_sha256": trunk.sha256, "rounds": len(report["rounds"]), "seed": args.seed,
                      "episodes_per_round": args.episodes})
    extended = replace(trunk, release_head=head, meta={**trunk.meta, "release_head": "input-skip"})
    save_checkpoint(extended, args.out)
    shutil.copyfile(args.out, args.out.with_suffix(f".round{round_}.pt"))
    report.update(wall_s=round(wall_s, 1), code=code_version(), machine=machine())
    side = Path(trunk.path).with_suffix(".json")  # the trunk's manifest (its training), with the head's
    base = json.loads(side.read_text()) if side.is_file() else {}
    args.out.with_suffix(".json").write_text(json.dumps({**base, "release_head": report}, indent=1))


if __name__ == "__main__":
    sys.exit(main())
