"""Train the learned skill from the scripted expert: demonstrations, DAgger rounds, and a
behaviour-cloning fit of the deterministic policy (FORGE-plus, sec. "Scripted experts are
permitted for training data only": expert demos, DAgger relabelling of the policy's own
visited states, BC of the mean; the expert never runs in evaluation).

Every episode of a round is drawn from the training plan (:class:`TrainingPlan`): an
object class and a flow in turn, a ceiling ``F_cmd`` over ``--f-cmd-range`` (log-uniform
or uniform, half and half)
(the skill's conditioning: the expert's press follows it, :mod:`forgeplus_control.expert`),
and, for a share ``--slip-share`` of the episodes, the tilted in-grip slip (``slip_tilt``:
the physical slip leaves no tilt in this world) with the failure
detector on and a seeded recovery primitive from the menu (abort excluded) on each
detected failure, so that the states a tilted part and each primitive hand back are
visited and labelled too. Round 0 runs the expert and records, every tick it aligns,
inserts or seats, the learned skill's observation
(:func:`~forgeplus_control.policy.observation_features`) and the expert's action as the
network's 8-dim action; the release is labelled on the first ``RELEASE_LABEL_TICKS``
ticks of the expert's release and nothing after (samples after the gripper opened carry
no decision: label poison, as the paper found). Each DAgger round then runs the current
policy (the expert's action with probability ``--beta``, decaying by ``--beta-decay`` a
round), relabels every visited state
with the expert's action, adds it to the data and refits, warm-started from the last
round's weights (one basin: the lineage a weight soup can later interpolate).

    .venv/bin/python -m forgeplus_train.train_bc --task gear --gripper franka_hand \
        --episodes 48 --dagger-rounds 4 --epochs 40 --out /tmp/gear_franka_hand.pt
    .venv/bin/python -m forgeplus_eval.gate --policy /tmp/gear_franka_hand.pt --episodes 16

Prints each episode with the round's ETA, and each round's samples, loss and seated
episodes. After every round it writes that round's checkpoint (``<out stem>.round<r>.pt``),
runs a small validation gate (``--validate`` clean pinned episodes per class at the class
budget, on seeds from 300000: neither training nor evaluation seeds) and copies the round
that scores best so far (seats minus three per break) to ``--out``: DAgger's rounds do not
improve monotonically here (a last round broke 6 of 32 ABS gears where an earlier one broke
none). ``<out>.json`` has the plan, the seeds, every round's data, losses and validation,
the selected round and the checkpoint's sha256; a stopped run keeps what it finished.
Training seeds start at ``--seed`` (default 100000), far from every evaluation seed.

Its length (under 400 lines) is the teacher's labels, DAgger's collection, the fit and the
command; the plan is in :mod:`.plan`, the validation in :mod:`.validation`.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import math
import shutil
import sys
import time
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from forgeplus_sim import FLOWS, GRIPPERS, TASKS, World, classes_for_task
from forgeplus_sim.errors import ForgeplusError
from forgeplus_sim.world import Observation

from forgeplus_control.checkpoint import save_checkpoint
from forgeplus_control.episode import run_episode
from forgeplus_control.expert import ExpertParams, ExpertPhase, ScriptedExpert
from forgeplus_control.impedance import ImpedanceController
from forgeplus_control.features import (ACT_DIM, CONTINUOUS, LEGACY_OBS_DIM, OBS_DIM, TargetBelief, action_vector,
                                        observation_features)
from forgeplus_control.model import MlpPolicy
from forgeplus_control.policy import LearnedSkill
from forgeplus_control.skill import SkillAction

from forgeplus_eval.provenance import code_version, machine

from .plan import TrainingPlan, episode_setup
from .validation import describe, score, validate

__all__ = ["Dataset", "collect", "fit", "main"]

RELEASE_LABEL_TICKS = 5
_RECORDED = (ExpertPhase.ALIGN.value, ExpertPhase.INSERT.value, ExpertPhase.SEAT.value)


@dataclass
class Dataset:
    """Observations (n, OBS_DIM) and the expert's actions (n, 8)."""

    x: list[np.ndarray] = field(default_factory=list)
    y: list[np.ndarray] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.x)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.x).reshape(-1, OBS_DIM), np.asarray(self.y).reshape(-1, ACT_DIM)


class _Labelled:
    """A skill that records the expert's label at every state it visits, and drives with
    the expert or (a DAgger round) with the learner, the expert's action with probability
    ``beta``. With ``detect`` the failure detector watches whoever drives."""

    def __init__(self, world: World, ctrl: ImpedanceController, f_max_n: float, data: Dataset,
                 learner: MlpPolicy | None, beta: float, rng: np.random.Generator, detect: bool = False,
                 expert: ExpertParams | None = None) -> None:
        self.expert = ScriptedExpert(world, ctrl, f_max_n, expert)
        self.learned = LearnedSkill(learner, world, ctrl, f_max_n) if learner is not None else None
        if self.learned is not None:
            self.learned.aim_correction_m = self.expert.aim_correction_m
        self.aim_correction_m = self.expert.aim_correction_m
        self.data, self.beta, self.rng, self.detect = data, beta, rng, detect
        self._released = 0
        self._belief = TargetBelief()

    @property
    def f_max_n(self) -> float:
        return self.expert.f_max_n

    @f_max_n.setter
    def f_max_n(self, value: float) -> None:
        self.expert.f_max_n = value
        if self.learned is not None:
            self.learned.f_max_n = value

    @property
    def done(self) -> bool:
        return self.expert.done or (self.learned is not None and self.learned.done)

    def detects(self, phase: str) -> bool:
        return self.detect and phase in ("policy", ExpertPhase.ALIGN.value, ExpertPhase.INSERT.value)

    def reset(self) -> None:
        self.expert.reset()
        if self.learned is not None:
            self.learned.reset()

    def act(self, obs: Observation | None = None) -> SkillAction:
        label = self.expert.act(obs)
        x = None
        if obs is not None:  # the learner's features of this tick, with the belief of every tick so far
            x = observation_features(obs, self.f_max_n, self.aim_correction_m,
                                     target_pos_m=self.expert.controller.target_pos_m,
                                     believed_target_m=self._belief.update(obs.target_pos_m))
            record = label.phase in _RECORDED
            if label.phase == ExpertPhase.RELEASE.value and self._released < RELEASE_LABEL_TICKS:
                self._released += 1
                record = True
            if record:
                self.data.x.append(x)
                self.data.y.append(action_vector(label, self.f_max_n))
        if self.learned is None or self.rng.random() < self.beta:
            return label
        # an earlier feature set is a prefix of this one (the legacy set, on the raw target, computes its own)
        n = self.learned.policy.obs_dim
        return self.learned.act(obs, x[:n] if x is not None and n > LEGACY_OBS_DIM else None)


def collect(plan: TrainingPlan, round_: int, data: Dataset, learner: MlpPolicy | None = None,
            beta: float = 0.0, progress: bool = False) -> list[dict[str, Any]]:
    """Run the round's episodes, adding the labelled states to ``data``; one record each."""
    worlds: dict[tuple[str, str, str], World] = {}
    rng = np.random.default_rng([plan.seed, round_, 1])
    records: list[dict[str, Any]] = []
    specs = plan.specs(round_)
    t0 = time.perf_counter()
    for k, spec in enumerate(specs):
        world, settings, hook = episode_setup(plan, spec, worlds)
        slip = hook is not None
        before = len(data)
        result = run_episode(world, spec.seed, spec.f_cmd_n, hook, settings,
                             skill=lambda w, c, f: _Labelled(w, c, f, data, learner, beta, rng, detect=slip,
                                                             expert=plan.expert))
        records.append({**asdict(spec), "seated": result.seated, "ticks": result.ticks,
                        "peak_contact_n": round(result.peak_contact_n, 2), "samples": len(data) - before,
                        "actions": [d["action"] for d in result.decisions]})
        if progress:
            done_s = time.perf_counter() - t0
            eta = done_s / (k + 1) * (len(specs) - k - 1)
            print(f"    [{k + 1}/{len(specs)}] seed {spec.seed} {spec.object_class} {spec.flow} {spec.disturbance} "
                  f"F_cmd {spec.f_cmd_n:.1f} N: {'seated' if result.seated else 'not seated'}, peak "
                  f"{result.peak_contact_n:.1f} N, {len(data)} samples; round ETA {eta:.0f} s", flush=True)
    return records


def fit(x: np.ndarray, y: np.ndarray, hidden: tuple[int, ...] = (256, 256), epochs: int = 40, lr: float = 1e-3,
        batch: int = 256, seed: int = 0, meta: dict[str, Any] | None = None,
        init: MlpPolicy | None = None) -> tuple[MlpPolicy, list[float]]:
    """Behaviour cloning: standardized MSE on the 7 continuous dims, BCE on the release,
    Adam at ``lr`` decaying to zero over the fit (cosine).

    With ``init`` (same layer sizes) the network starts from its weights, re-expressed for
    this data's standardization, so that it computes the same function at the start."""
    import torch

    if len(x) == 0:
        raise ValueError("no samples to fit")
    torch.manual_seed(seed)
    obs_mean, obs_std = x.mean(0), np.maximum(x.std(0), 1e-3)
    act_mean, act_std = y[:, :CONTINUOUS].mean(0), np.maximum(y[:, :CONTINUOUS].std(0), 1e-6)
    xs = torch.tensor((x - obs_mean) / obs_std, dtype=torch.float32)
    ys = torch.tensor((y[:, :CONTINUOUS] - act_mean) / act_std, dtype=torch.float32)
    rel = torch.tensor(y[:, CONTINUOUS], dtype=torch.float32)
    positives = float(rel.sum())
    pos_weight = torch.tensor(min(100.0, (len(rel) - positives) / positives) if positives else 1.0)
    sizes = [OBS_DIM, *hidden, ACT_DIM]
    layers: list[torch.nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(torch.nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(torch.nn.ELU())
    net = torch.nn.Sequential(*layers)
    if init is not None:
        _warm_start([m for m in net if isinstance(m, torch.nn.Linear)], init, obs_mean, obs_std, act_mean, act_std)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    # the rate decays to zero over the fit (cosine): a fit that stops at a constant rate stops at
    # a noisy point of its last steps, and the rounds' closed-loop skills swung with it
    steps = max(1, epochs * math.ceil(len(xs) / batch))
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda k: 0.5 * (1.0 + math.cos(math.pi * min(k, steps) / steps)))
    bce = torch.nn.BCEWithLogitsLoss(pos_weight=pos_weight)
    losses = []
    for _ in range(epochs):
        order = torch.randperm(len(xs))
        total = 0.0
        for start in range(0, len(xs), batch):
            idx = order[start:start + batch]
            out = net(xs[idx])
            loss = torch.nn.functional.mse_loss(out[:, :CONTINUOUS], ys[idx]) + bce(out[:, CONTINUOUS], rel[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += loss.item() * len(idx)
        losses.append(total / len(xs))
    linears = [m for m in net if isinstance(m, torch.nn.Linear)]
    policy = MlpPolicy.from_layers([(m.weight.detach().numpy(), m.bias.detach().numpy()) for m in linears],
                                   obs_mean, obs_std, act_mean, act_std, meta)
    return policy, losses


def _warm_start(linears: list[Any], init: MlpPolicy, obs_mean: np.ndarray, obs_std: np.ndarray,
                act_mean: np.ndarray, act_std: np.ndarray) -> None:
    """Load ``init``'s weights into ``linears``, folded so that the new standardization of
    inputs and outputs gives the same outputs as ``init`` did."""
    import torch

    if [w.shape for w in init.weights] != [tuple(m.weight.shape) for m in linears]:
        raise ValueError(f"warm start needs the same layers: {init.hidden} vs {[m.out_features for m in linears[:-1]]}")
    folded = init.restandardized(obs_mean, obs_std, act_mean, act_std)
    with torch.no_grad():
        for m, w, b in zip(linears, folded.weights, folded.biases):
            m.weight.copy_(torch.tensor(w, dtype=torch.float32))
            m.bias.copy_(torch.tensor(b, dtype=torch.float32))


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m forgeplus_train.train_bc", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    d = TrainingPlan()
    p.add_argument("--task", default="gear", choices=TASKS)
    p.add_argument("--gripper", default="franka_hand", choices=GRIPPERS)
    p.add_argument("--object-classes", nargs="+", default=None, help="default: every class of the task")
    p.add_argument("--flows", nargs="+", default=list(d.flows), choices=FLOWS)
    p.add_argument("--f-cmd-range", type=float, nargs=2, default=list(d.f_cmd_range_n), metavar=("LO", "HI"),
                   help="ceilings [N] drawn per episode, log-uniform or uniform, half and half (default: %(default)s)")
    p.add_argument("--slip-share", type=float, default=d.slip_share,
                   help="share of episodes with the in-grip slip and seeded recovery (default: %(default)s)")
    p.add_argument("--expert-param", action="append", default=[], metavar="NAME=VALUE",
                   help="a parameter of the teacher (forgeplus_control.expert.ExpertParams), repeatable; "
                        "recorded with the checkpoint")
    p.add_argument("--episodes", type=int, default=d.episodes, help="per round")
    p.add_argument("--seed", type=int, default=d.seed, help="first training seed (rounds take the next ones)")
    p.add_argument("--dagger-rounds", type=int, default=4)
    p.add_argument("--beta", type=float, default=0.3,
                   help="DAgger: in round 1 the expert drives a tick with this probability (default: %(default)s)")
    p.add_argument("--beta-decay", type=float, default=0.6,
                   help="and in round r with beta x decay^(r-1) (default: %(default)s): the learner's own fixed "
                        "points (a hover the expert's ticks would nudge it out of) get visited and labelled")
    p.add_argument("--epochs", type=int, default=40, help="round 0; later rounds warm-start with --dagger-epochs")
    p.add_argument("--dagger-epochs", type=int, default=15)
    p.add_argument("--hidden", type=int, nargs="+", default=[256, 256])
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--threads", type=int, default=1, help="torch threads for the fits")
    p.add_argument("--validate", type=int, default=8,
                   help="after each round, this many clean pinned episodes per class at the class budget; the "
                        "checkpoint written to --out is the round that scores best (seats - 3 x breaks); 0: the last")
    p.add_argument("--validate-seed", type=int, default=300_000, help="first validation seed")
    p.add_argument("--out", type=Path, required=True, help="the checkpoint to write (.pt)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if (args.episodes < 1 or args.dagger_rounds < 0 or args.epochs < 1 or not 0.0 <= args.beta <= 1.0
            or not 0.0 <= args.beta_decay <= 1.0):
        print("error: --episodes and --epochs are >= 1, --dagger-rounds >= 0, --beta and --beta-decay in [0, 1]",
              file=sys.stderr)
        return 2
    import torch

    torch.set_num_threads(args.threads)
    try:
        plan = TrainingPlan(task=args.task, gripper=args.gripper,
                            object_classes=tuple(args.object_classes or classes_for_task(args.task)),
                            flows=tuple(args.flows), f_cmd_range_n=tuple(args.f_cmd_range),
                            slip_share=args.slip_share, episodes=args.episodes, seed=args.seed,
                            expert=expert_params(args.expert_param))
        return _train(plan, args)
    except (ForgeplusError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


def expert_params(overrides: list[str]) -> ExpertParams:
    """The teacher's parameters with ``NAME=VALUE`` overrides; the error names the valid names."""
    valid = {f.name: f for f in fields(ExpertParams)}
    changes: dict[str, Any] = {}
    for item in overrides:
        name, sep, value = item.partition("=")
        if not sep or name not in valid:
            raise ValueError(f"--expert-param takes NAME=VALUE with NAME one of {', '.join(valid)}; got {item!r}")
        kind = type(getattr(ExpertParams(), name))
        try:
            if kind is bool:
                if value.lower() not in ("true", "false", "1", "0"):
                    raise ValueError(value)
                changes[name] = value.lower() in ("true", "1")
            else:
                changes[name] = kind(float(value)) if kind is int else kind(value)
        except ValueError as err:
            raise ValueError(f"--expert-param {name} takes a {kind.__name__}, got {value!r}") from err
    return replace(ExpertParams(), **changes)


def _train(plan: TrainingPlan, args: argparse.Namespace) -> int:
    data, learner, rounds = Dataset(), None, []
    start = time.perf_counter()
    for r in range(args.dagger_rounds + 1):
        beta = args.beta * args.beta_decay ** max(0, r - 1)
        who = "expert" if learner is None else f"policy of round {r - 1} (beta {beta:.3g})"
        print(f"round {r}/{args.dagger_rounds}: {plan.episodes} episodes driven by the {who}", flush=True)
        episodes = collect(plan, r, data, learner, beta, progress=True)
        x, y = data.arrays()
        meta = {"trained": f"BC + {r} DAgger round(s) on {len(x)} expert-labelled states",
                "task": plan.task, "gripper": plan.gripper, "object_classes": list(plan.object_classes),
                "flows": list(plan.flows), "f_cmd_range_n": list(plan.f_cmd_range_n), "rounds": r,
                "samples": len(x), "seeds": [plan.seed, plan.seed + (r + 1) * plan.episodes]}
        epochs = args.epochs if learner is None else args.dagger_epochs
        learner, losses = fit(x, y, tuple(args.hidden), epochs, args.lr, seed=r, meta=meta, init=learner)
        seated = sum(e["seated"] for e in episodes)
        rounds.append({"round": r, "driver": who, "seated": seated, "episodes": episodes,
                       "samples": len(x), "loss_first": losses[0], "loss_last": losses[-1], "losses": losses,
                       "wall_s": time.perf_counter() - start})
        round_path = save_checkpoint(learner, args.out.with_name(f"{args.out.stem}.round{r}.pt"))
        check = validate(learner, plan, args.validate, args.validate_seed) if args.validate > 0 else None
        rounds[-1]["validation"] = check
        best = max(range(len(rounds)), key=lambda k: (score(rounds[k]["validation"]) if args.validate > 0 else 0, k))
        shutil.copyfile(args.out.with_name(f"{args.out.stem}.round{best}.pt"), args.out)
        sha = hashlib.sha256(args.out.read_bytes()).hexdigest()
        args.out.with_suffix(".json").write_text(json.dumps(
            {"args": vars(args) | {"out": str(args.out)}, "plan": asdict(plan), "sha256": sha,
             "expert_params": asdict(plan.expert), "obs_dim": OBS_DIM, "code": code_version(), "machine": machine(),
             "selected_round": best, "rounds": rounds}, indent=1))
        elapsed = time.perf_counter() - start
        eta = elapsed / (r + 1) * (args.dagger_rounds - r)
        print(f"round {r}: {seated}/{len(episodes)} seated by the {who}; {len(x)} samples, "
              f"loss {losses[0]:.4f} -> {losses[-1]:.4f}; wrote {round_path}"
              + (f"; validation {describe(check)}" if check else "")
              + f"; {args.out} is round {best}; {elapsed:.0f} s so far, ETA {eta:.0f} s", flush=True)
    print(f"trained {args.out} (round {best}) in {time.perf_counter() - start:.0f} s", flush=True)
    return 0



if __name__ == "__main__":
    sys.exit(main())
