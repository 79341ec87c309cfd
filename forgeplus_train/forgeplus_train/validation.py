"""Validation of a trained network on seeds neither training nor evaluation uses: clean
episodes of each class (and flow) at its class budget, breakage judged by the evaluator's
per-episode draw; and the score that picks a round or a soup from it."""
from __future__ import annotations

import math

import numpy as np

from forgeplus_sim import World, default_config

from forgeplus_control.budgets import default_budget_n
from forgeplus_control.episode import EpisodeSettings, run_episode
from forgeplus_control.model import MlpPolicy
from forgeplus_control.policy import LearnedSkill
from forgeplus_eval.judge import judge_episode

from .plan import TrainingPlan

__all__ = ["describe", "score", "validate"]


def validate(policy: MlpPolicy, plan: TrainingPlan, episodes: int, seed: int,
             flows: tuple[str, ...] = ("pinned",)) -> dict[str, dict[str, float]]:
    """Clean episodes of each class (and each of ``flows``: a key ``class/flow`` for any but
    the pinned one) at its class budget, on validation seeds (neither training nor
    evaluation seeds): seated, broken (the evaluator's per-episode draw), bad releases, peak."""
    out: dict[str, dict[str, float]] = {}
    for cls, flow in ((c, f) for c in plan.object_classes for f in flows):
        world = World(default_config(plan.task, plan.gripper, cls, flow=flow))
        f_max = default_budget_n(cls)
        seated = broken = bad = 0
        peaks = []
        for i in range(episodes):
            r = run_episode(world, seed + i, f_max, None, EpisodeSettings(k_max=0, step_cap_s=plan.step_cap_s),
                            skill=lambda w, c, f: LearnedSkill(policy, w, c, f))
            seated += int(r.seated)
            broken += int(judge_episode(cls, seed + i, r.peak_contact_n, f_max).broken)
            bad += int(r.bad_release)
            peaks.append(r.peak_contact_n)
        out[cls if flow == "pinned" else f"{cls}/{flow}"] = {
                    "episodes": episodes, "seated": seated, "broken": broken, "bad_releases": bad,
                    "f_max_n": f_max, "peak_max_n": round(max(peaks), 1),
                    "peak_p95_n": round(float(np.percentile(peaks, 95)), 1)}
    return out


def score(check: dict[str, dict[str, float]] | None) -> float:
    """Seats minus three per break, over the classes (higher is better). The trunk's own
    release is not scored: the release head fitted after it decides the release of the
    registered checkpoint (scored, it picked a Franka round-2 trunk over round 7 for the
    bad releases of a logit the head replaces)."""
    if not check:
        return -math.inf
    return sum(v["seated"] - 3 * v["broken"] for v in check.values())


def describe(check: dict[str, dict[str, float]]) -> str:
    return ", ".join(f"{c} {v['seated']}/{v['episodes']} seated {v['broken']} broken "
                     f"{v.get('bad_releases', 0)} bad releases" for c, v in check.items())
