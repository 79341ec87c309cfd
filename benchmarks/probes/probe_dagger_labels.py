"""Probe: how many of a DAgger round's labels come from the expert's own search state.

    .venv/bin/python benchmarks/probes/probe_dagger_labels.py --episodes 16

For each gripper, one round of training episodes (the training plan's, clean only, seed
200000 on) is driven twice: by the expert alone, and by the registered learned checkpoint
with the expert's action on 30% of the ticks (a DAgger round). For every labelled state it
records the expert's phase and whether its spiral search was running (its stall counter
past ``stall_ticks``: a label the observation cannot predict). Prints, per gripper and
driver, the share of labels in each phase and with the spiral on, and the seated episodes.

The finding it backs: docs/findings-skill.md, section 6.
"""
from __future__ import annotations

import argparse
from collections import Counter

from forgeplus_train import train_bc
from forgeplus_train.plan import TrainingPlan
from forgeplus_control.checkpoint import load_checkpoint
from forgeplus_control.checkpoints import checkpoint_for
from forgeplus_control.model import MlpPolicy
from forgeplus_sim import GRIPPERS


def _labels(gripper: str, episodes: int, learner: MlpPolicy | None, beta: float) -> tuple[Counter[str], int, int]:
    """Label states by phase (and 'spiral'), how many labels, how many seated."""
    counts: Counter[str] = Counter()
    original = train_bc._Labelled.act

    def act(self: train_bc._Labelled, obs: object = None) -> object:
        before = len(self.data)
        out = original(self, obs)  # type: ignore[arg-type]
        if len(self.data) > before:
            e = self.expert
            counts[e.phase.value] += 1
            if e._stall >= e.p.stall_ticks:  # noqa: SLF001 - the probe looks inside on purpose
                counts["spiral"] += 1
        return out

    train_bc._Labelled.act = act  # type: ignore[method-assign]
    try:
        plan = TrainingPlan(gripper=gripper, slip_share=0.0, episodes=episodes, seed=200_000)
        data = train_bc.Dataset()
        records = train_bc.collect(plan, 0, data, learner, beta)
    finally:
        train_bc._Labelled.act = original  # type: ignore[method-assign]
    return counts, len(data), sum(r["seated"] for r in records)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=16)
    args = p.parse_args()
    for gripper in GRIPPERS:
        learner = load_checkpoint(checkpoint_for("gear", gripper))
        for driver, policy, beta in (("expert", None, 0.0), ("learner, beta 0.3", learner, 0.3)):
            counts, n, seated = _labels(gripper, args.episodes, policy, beta)
            shares = ", ".join(f"{k} {v / n * 100:.1f}%" for k, v in sorted(counts.items()))
            print(f"{gripper}, {driver}: {seated}/{args.episodes} seated, {n} labels: {shares}", flush=True)


if __name__ == "__main__":
    main()
