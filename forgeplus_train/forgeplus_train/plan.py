"""What a training run visits: the plan (classes, flows, the F_cmd range, the disturbed
share, seeds), its episodes round by round, and each episode's world, settings and
recovery hook (a seeded menu action, so that the states every primitive hands back are
visited). Recorded with every checkpoint."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from forgeplus_sim import World, default_config

from forgeplus_control.clamp import GLOBAL_CAP_N
from forgeplus_control.episode import DecisionRequest, EpisodeSettings, RecoveryDecision, RecoveryHook
from forgeplus_control.expert import ExpertParams
from forgeplus_control.primitives import MENU

__all__ = ["TRAINING_DISTURBANCE", "EpisodeSpec", "TrainingPlan", "episode_setup"]

# the disturbed share of each task's episodes: the tilted in-grip slip of the gear, the rim
# wedge (the base aimed beside the cell) of the bottle; detection and recovery on
TRAINING_DISTURBANCE = {"gear": "slip_tilt", "bottle": "aim_error"}


@dataclass(frozen=True)
class EpisodeSpec:
    """One training episode: what the world is and the ceiling that conditions the skill."""

    seed: int
    object_class: str
    flow: str
    disturbance: str
    f_cmd_n: float


@dataclass(frozen=True, kw_only=True)
class TrainingPlan:
    """What a training run visits; recorded with the checkpoint."""

    task: str = "gear"
    gripper: str = "franka_hand"
    object_classes: tuple[str, ...] = ("abs_gear", "steel_gear")
    flows: tuple[str, ...] = ("pinned", "table_pick")
    f_cmd_range_n: tuple[float, float] = (5.0, 120.0)  # covers every budget asked of it
    # F_cmd per episode: log-uniform over the range with this probability, else uniform. Log-uniform
    # alone left 85-115 N to about 10% of the episodes, and the first checkpoints hovered there.
    f_cmd_log_share: float = 0.5
    # of the episodes: the task's disturbance (TRAINING_DISTURBANCE: on the gear the in-grip slip
    # with the hand-set tilt, slip_tilt, since the physical slip leaves no tilt here,
    # docs/findings-skill.md; on the bottle the rim wedge), with detection and recovery
    slip_share: float = 0.25
    episodes: int = 48  # per round
    seed: int = 100_000  # first training seed; round r, episode i: seed + r * episodes + i
    step_cap_s: float = 15.0  # clean episodes
    slip_step_cap_s: float = 30.0  # slip episodes (recoveries take time)
    k_max: int = 3
    expert: ExpertParams = field(default_factory=ExpertParams)  # the teacher (--expert-param)

    def __post_init__(self) -> None:
        lo, hi = self.f_cmd_range_n
        if not 0.0 < lo <= hi <= GLOBAL_CAP_N:
            raise ValueError(f"f_cmd_range_n must be within (0, {GLOBAL_CAP_N:g}] N and ordered, got {self.f_cmd_range_n}")
        if not 0.0 <= self.slip_share <= 1.0 or not 0.0 <= self.f_cmd_log_share <= 1.0 or self.episodes < 1:
            raise ValueError("slip_share and f_cmd_log_share are within [0, 1], episodes at least 1")

    def specs(self, round_: int) -> list[EpisodeSpec]:
        """The episodes of one round (a pure function of the plan and the round)."""
        rng = np.random.default_rng([self.seed, round_])
        lo_n, hi_n = self.f_cmd_range_n
        lo, hi = np.log(lo_n), np.log(hi_n)
        n_slip = round(self.slip_share * self.episodes)
        out = []
        for i in range(self.episodes):
            slip = i >= self.episodes - n_slip  # the round's last n_slip episodes
            out.append(EpisodeSpec(seed=self.seed + round_ * self.episodes + i,
                                   object_class=self.object_classes[i % len(self.object_classes)],
                                   flow=self.flows[(i // len(self.object_classes)) % len(self.flows)],
                                   disturbance=TRAINING_DISTURBANCE[self.task] if slip else "none",
                                   f_cmd_n=round(float(np.exp(rng.uniform(lo, hi)) if rng.random() < self.f_cmd_log_share
                                                       else rng.uniform(lo_n, hi_n)), 3)))
        return out


def _training_recovery(seed: int) -> RecoveryHook:
    """A seeded menu action (abort excluded) for each detected failure: the states every
    primitive hands back get visited."""
    rng = np.random.default_rng([seed, 7])
    menu = [a for a in MENU if a != "abort"]

    def hook(request: DecisionRequest) -> RecoveryDecision:
        del request
        return RecoveryDecision(str(menu[int(rng.integers(len(menu)))]), {}, source="training:seeded-menu")

    return hook


def episode_setup(plan: TrainingPlan, spec: EpisodeSpec, worlds: dict[tuple[str, str, str], World]
                  ) -> tuple[World, EpisodeSettings, RecoveryHook | None]:
    """The world (one per class, flow and disturbance, kept in ``worlds``), the settings and
    the recovery hook of a training episode: a disturbed one detects and recovers."""
    key = (spec.object_class, spec.flow, spec.disturbance)
    if key not in worlds:
        worlds[key] = World(default_config(plan.task, plan.gripper, spec.object_class, flow=spec.flow,
                                           disturbance=spec.disturbance))
    slip = spec.disturbance != "none"
    settings = EpisodeSettings(k_max=plan.k_max if slip else 0,
                               step_cap_s=plan.slip_step_cap_s if slip else plan.step_cap_s)
    return worlds[key], settings, _training_recovery(spec.seed) if slip else None
