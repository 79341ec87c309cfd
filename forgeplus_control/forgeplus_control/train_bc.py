"""Train the learned skill from the scripted expert: demonstrations, DAgger rounds, and a
behaviour-cloning fit of the deterministic policy (FORGE-plus, sec. "Scripted experts are
permitted for training data only": expert demos, DAgger relabelling of the policy's own
visited states, BC of the mean; the expert never runs in evaluation).

Round 0 runs the expert and records, every tick it aligns, inserts or seats, the
learned skill's observation (:func:`~forgeplus_control.policy.observation_features`)
and the expert's action as the network's 8-dim action; the release is labelled on the
first ``RELEASE_LABEL_TICKS`` ticks of the expert's release and nothing after (samples
after the gripper opened carry no decision: label poison, as the paper found). Each
DAgger round then runs the current policy (the expert's action with probability
``--beta``), relabels every visited state with the expert's action, adds it to the data
and refits. Episodes have no disturbance and no recovery: the clean skill.

    .venv/bin/python -m forgeplus_control.train_bc --task gear --gripper franka_hand \\
        --episodes 16 --dagger-rounds 2 --epochs 40 --out checkpoints/gear_franka.pt
    .venv/bin/python -m forgeplus_control.gate --policy checkpoints/gear_franka.pt --episodes 16

Prints each round's samples, loss and seated episodes; writes the checkpoint (and
``<out>.json``: the rounds, to plot) after every round, so a stopped run keeps its last.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from forgeplus_sim import GRIPPERS, TASKS, World, default_config
from forgeplus_sim.errors import ForgeplusError
from forgeplus_sim.world import Observation

from .budgets import default_budget_n
from .episode import EpisodeSettings, run_episode
from .expert import ExpertPhase, ScriptedExpert
from .impedance import ImpedanceController
from .policy import ACT_DIM, CONTINUOUS, OBS_DIM, LearnedSkill, MlpPolicy, action_vector, observation_features
from .skill import SkillAction

__all__ = ["Dataset", "collect", "fit", "main"]

RELEASE_LABEL_TICKS = 5
_RECORDED = (ExpertPhase.ALIGN.value, ExpertPhase.INSERT.value, ExpertPhase.SEAT.value)


@dataclass
class Dataset:
    """Observations (n, 34) and the expert's actions (n, 8)."""

    x: list[np.ndarray] = field(default_factory=list)
    y: list[np.ndarray] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.x)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.x).reshape(-1, OBS_DIM), np.asarray(self.y).reshape(-1, ACT_DIM)


class _Labelled:
    """A skill that records the expert's label at every state it visits, and drives with
    the expert or (a DAgger round) with the learner, the expert's action with probability
    ``beta``."""

    def __init__(self, world: World, ctrl: ImpedanceController, f_max_n: float, data: Dataset,
                 learner: MlpPolicy | None, beta: float, rng: np.random.Generator) -> None:
        self.expert = ScriptedExpert(world, ctrl, f_max_n)
        self.learned = LearnedSkill(learner, world, ctrl, f_max_n) if learner is not None else None
        if self.learned is not None:
            self.learned.aim_correction_m = self.expert.aim_correction_m
        self.aim_correction_m = self.expert.aim_correction_m
        self.data, self.beta, self.rng = data, beta, rng
        self._released = 0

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
        return False  # the clean skill: no recovery while collecting

    def reset(self) -> None:
        self.expert.reset()
        if self.learned is not None:
            self.learned.reset()

    def act(self, obs: Observation | None = None) -> SkillAction:
        label = self.expert.act(obs)
        if obs is not None:
            record = label.phase in _RECORDED
            if label.phase == ExpertPhase.RELEASE.value and self._released < RELEASE_LABEL_TICKS:
                self._released += 1
                record = True
            if record:
                self.data.x.append(observation_features(obs, self.f_max_n, self.aim_correction_m))
                self.data.y.append(action_vector(label, self.f_max_n))
        if self.learned is None or self.rng.random() < self.beta:
            return label
        return self.learned.act(obs)


def collect(task: str, gripper: str, object_class: str | None, flow: str, seeds: range, data: Dataset,
            learner: MlpPolicy | None = None, beta: float = 0.0, step_cap_s: float = 15.0,
            progress: bool = False) -> list[bool]:
    """Run one episode per seed, adding the labelled states to ``data``; which seated."""
    config = default_config(task, gripper, object_class, flow=flow)
    f_max = default_budget_n(config.object_class)
    settings = EpisodeSettings(k_max=0, step_cap_s=step_cap_s)
    rng = np.random.default_rng(seeds.start)
    seated = []
    for seed in seeds:
        world = World(config)
        result = run_episode(world, seed, f_max, None, settings,
                             skill=lambda w, c, f: _Labelled(w, c, f, data, learner, beta, rng))
        seated.append(result.seated)
        if progress:
            print(f"    seed {seed}: {'seated' if result.seated else 'not seated'}, {result.ticks} ticks, "
                  f"peak {result.peak_contact_n:.1f} N; {len(data)} samples", flush=True)
    return seated


def fit(x: np.ndarray, y: np.ndarray, hidden: tuple[int, ...] = (256, 256), epochs: int = 40, lr: float = 1e-3,
        batch: int = 256, seed: int = 0, meta: dict[str, Any] | None = None) -> tuple[MlpPolicy, list[float]]:
    """Behaviour cloning: standardized MSE on the 7 continuous dims, BCE on the release."""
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
    opt = torch.optim.Adam(net.parameters(), lr=lr)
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
            total += loss.item() * len(idx)
        losses.append(total / len(xs))
    linears = [m for m in net if isinstance(m, torch.nn.Linear)]
    policy = MlpPolicy.from_layers([(m.weight.detach().numpy(), m.bias.detach().numpy()) for m in linears],
                                   obs_mean, obs_std, act_mean, act_std, meta)
    return policy, losses


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m forgeplus_control.train_bc", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="gear", choices=TASKS)
    p.add_argument("--gripper", default="franka_hand", choices=GRIPPERS)
    p.add_argument("--object-class", default=None, help="default: the task's fragile class")
    p.add_argument("--flow", default="pinned")
    p.add_argument("--episodes", type=int, default=16, help="per round")
    p.add_argument("--seed", type=int, default=1000, help="first seed (rounds take the next ones)")
    p.add_argument("--dagger-rounds", type=int, default=2)
    p.add_argument("--beta", type=float, default=0.0, help="DAgger: the expert drives a tick with this probability")
    p.add_argument("--epochs", type=int, default=40)
    p.add_argument("--hidden", type=int, nargs="+", default=[256, 256])
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--step-cap-s", type=float, default=15.0)
    p.add_argument("--out", type=Path, required=True, help="the checkpoint to write (.pt)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.episodes < 1 or args.dagger_rounds < 0 or args.epochs < 1 or not 0.0 <= args.beta <= 1.0:
        print("error: --episodes and --epochs are >= 1, --dagger-rounds >= 0, --beta in [0, 1]", file=sys.stderr)
        return 2
    import torch

    torch.set_num_threads(2)
    data, learner, rounds = Dataset(), None, []
    start = time.perf_counter()
    try:
        for r in range(args.dagger_rounds + 1):
            seeds = range(args.seed + r * args.episodes, args.seed + (r + 1) * args.episodes)
            who = "expert" if learner is None else f"policy of round {r - 1} (beta {args.beta:g})"
            print(f"round {r}: {args.episodes} episodes driven by the {who}", flush=True)
            seated = collect(args.task, args.gripper, args.object_class, args.flow, seeds, data, learner,
                             args.beta, args.step_cap_s, progress=True)
            x, y = data.arrays()
            meta = {"trained": f"BC + {r} DAgger round(s) on {len(x)} expert-labelled states",
                    "task": args.task, "gripper": args.gripper,
                    "object_class": args.object_class or default_config(args.task, args.gripper).object_class,
                    "flow": args.flow, "rounds": r, "samples": len(x), "seeds": [args.seed, seeds.stop]}
            learner, losses = fit(x, y, tuple(args.hidden), args.epochs, args.lr, seed=r, meta=meta)
            rounds.append({"round": r, "driver": who, "seated": sum(seated), "episodes": len(seated),
                           "samples": len(x), "loss_first": losses[0], "loss_last": losses[-1], "losses": losses,
                           "wall_s": time.perf_counter() - start})
            learner.save(args.out)
            args.out.with_suffix(".json").write_text(json.dumps({"args": vars(args) | {"out": str(args.out)},
                                                                  "rounds": rounds}, indent=1))
            print(f"round {r}: {sum(seated)}/{len(seated)} seated by the {who}; {len(x)} samples, "
                  f"loss {losses[0]:.4f} -> {losses[-1]:.4f}; wrote {args.out}", flush=True)
    except (ForgeplusError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
