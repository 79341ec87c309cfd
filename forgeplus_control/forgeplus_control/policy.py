"""The skill of an episode: the learned force-conditioned policy from a checkpoint, or the
training-only scripted expert.

The learned skill is an MLP on what the fast loop may see (:mod:`.features`; FORGE-plus,
sec. "The skill"), through the network (:mod:`.model`) of a checkpoint (:mod:`.checkpoint`;
the registered ones: :mod:`.checkpoints`): position deltas on the impedance controller,
whose per-tick motion is bounded, a force command, and the release (the checkpoint's
release head if it has one, else the network's 8th output). Whatever the network emits,
the impedance controller bounds the motion per tick and the ForceClamp saturates the force
at F_max: the skill holds no force authority.
"""
from __future__ import annotations

from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Protocol

import numpy as np

from forgeplus_sim.world import Observation, World

from .checkpoint import CHECKPOINT_FORMAT, load_checkpoint
from .checkpoints import checkpoint_for
from .errors import PolicyError
from .expert import ScriptedExpert
from .features import CONTINUOUS, LEGACY_OBS_DIM, TargetBelief, observation_features
from .impedance import ImpedanceController
from .model import MlpPolicy, ReleaseHead
from .skill import SkillAction

__all__ = ["EXPERT_NOTE", "POLICY_CHOICES", "LearnedSkill", "Skill", "SkillFactory", "load_policy", "load_skill",
           "policy_note", "skill_factory"]

POLICY_CHOICES = (f"learned (the registered checkpoint of the task x gripper, forgeplus_control.checkpoints), "
                  f"expert (the training-only scripted expert) or the path of a {CHECKPOINT_FORMAT} checkpoint")
EXPERT_NOTE = "training-only scripted expert, not a learned policy"


class Skill(Protocol):
    """What the episode drives each tick: an action from the last observation (``None``
    before the skill's first tick), reset after a recovery primitive."""

    f_max_n: float
    aim_correction_m: np.ndarray  # moved by recovery primitives (rotate_align)

    def act(self, obs: Observation | None = None) -> SkillAction: ...

    def reset(self) -> None: ...

    @property
    def done(self) -> bool: ...

    def detects(self, phase: str) -> bool:
        """Whether the failure detector watches ticks of this phase."""
        ...


SkillFactory = Callable[[World, ImpedanceController, float], Skill]


class LearnedSkill:
    """The learned policy driving the episode: the network's action each tick until it
    releases, then a scripted retract (the release latches)."""

    RETRACT_M = 0.06
    RETRACT_TICKS = 60
    # the release fires when the logit has been above 0 this many ticks in a row (the expert's
    # release is labelled on its first 5 ticks, so a real one lasts): one noisy tick of a
    # logit near 0 opened the gripper on a steel gear still in the bore (seed 7220)
    RELEASE_CONFIRM_TICKS = 3

    def __init__(self, policy: MlpPolicy, world: World, controller: ImpedanceController, f_max_n: float) -> None:
        self.policy = policy
        self.world = world
        self.controller = controller
        self.f_max_n = f_max_n
        self.aim_correction_m = np.zeros(3)
        self.phase = "policy"
        self.nonfinite_ticks = 0  # ticks whose network output was not finite (held instead)
        self._retract_ticks = 0
        self._release_votes = 0  # consecutive ticks with the release logit above 0
        self._head_logits: deque[float] = deque()  # the release head's last logits
        self._x = np.empty(policy.obs_dim)
        self._belief = TargetBelief() if policy.obs_dim > LEGACY_OBS_DIM else None  # the legacy set: raw

    def reset(self) -> None:
        """Back to the network after a recovery primitive (asked only while it drives)."""
        self.phase, self._retract_ticks, self._release_votes = "policy", 0, 0
        self._head_logits.clear()

    @property
    def done(self) -> bool:
        return self.phase == "done"

    def detects(self, phase: str) -> bool:
        return phase == "policy"

    def features(self, obs: Observation) -> np.ndarray:
        """This tick's observation features (taking the target's observation into the belief)."""
        believed = None if self._belief is None else self._belief.update(obs.target_pos_m)
        return observation_features(obs, self.f_max_n, self.aim_correction_m, self._x, self.controller.target_pos_m,
                                    believed, self._x.shape[0])

    @property
    def confirm_ticks(self) -> int:
        """Ticks in a row :meth:`wants_release` must say yes before the gripper opens (the
        release head's own rule already spans its window)."""
        return 1 if self.policy.release_head is not None else self.RELEASE_CONFIRM_TICKS

    def head_says(self, head: ReleaseHead, features: np.ndarray) -> bool:
        """Take this tick's logit of ``head`` in; whether the mean of its window is above
        the threshold (never before the window is full)."""
        logits = self._head_logits
        logits.append(head.logit(features))
        while len(logits) > head.window_ticks:
            logits.popleft()
        return len(logits) == head.window_ticks and sum(logits) / head.window_ticks > head.threshold

    def wants_release(self, features: np.ndarray, action: np.ndarray) -> bool:
        """Whether this tick asks for the release: the release head's rule if the checkpoint
        has one (:meth:`head_says`), else the trunk's release logit above 0."""
        head = self.policy.release_head
        return self.head_says(head, features) if head is not None else bool(action[CONTINUOUS] > 0.0)

    def act(self, obs: Observation | None = None, features: np.ndarray | None = None) -> SkillAction:
        """The action on ``obs`` (its :meth:`features` unless given: a trainer that keeps
        its own belief passes them)."""
        zero = np.zeros(3)
        if self.phase != "policy":
            self._retract_ticks += 1
            if self._retract_ticks >= self.RETRACT_TICKS:
                self.phase = "done"
            return SkillAction(np.array([0.0, 0.0, self.RETRACT_M / self.RETRACT_TICKS]), zero, zero, True, "retract")
        if obs is None:  # nothing seen yet: hold
            return SkillAction(zero, zero, zero, False, "policy")
        x = self.features(obs) if features is None else features
        with np.errstate(over="ignore", invalid="ignore"):  # a non-finite output is held, below
            a = self.policy(x)
        if not np.all(np.isfinite(a)):
            self.nonfinite_ticks += 1
            return SkillAction(zero, zero, zero, False, "policy")
        self._release_votes = self._release_votes + 1 if self.wants_release(x, a) else 0
        if self._release_votes >= self.confirm_ticks:
            self.phase = "retract"
            return SkillAction(zero, zero, zero, True, "release")
        down = min(max(float(a[6]), 0.0), 1.0) * self.f_max_n
        return SkillAction(a[0:3].copy(), a[3:6].copy(), np.array([0.0, 0.0, -down]), False, "policy")


def load_skill(policy: str, task: str = "gear", gripper: str = "franka_hand") -> tuple[SkillFactory, str]:
    """The skill of ``policy`` (``learned``: the registered checkpoint of ``task`` x
    ``gripper``; ``expert``; or a checkpoint path), loaded once, here, and what every
    report says of it in its header."""
    if policy == "expert":
        return (lambda world, controller, f_max_n: ScriptedExpert(world, controller, f_max_n)), EXPERT_NOTE
    loaded = load_policy(policy, task, gripper)
    note = ("registered " if policy == "learned" else "") + _note(loaded)
    return (lambda world, controller, f_max_n: LearnedSkill(loaded, world, controller, f_max_n)), note


def load_policy(policy: str, task: str = "gear", gripper: str = "franka_hand") -> MlpPolicy:
    """The network of a learned ``policy``: ``learned`` (the registered checkpoint of
    ``task`` x ``gripper``) or a checkpoint path; anything else (the expert too) is refused."""
    if policy == "learned":
        policy = str(checkpoint_for(task, gripper))
    elif not policy or not (policy.endswith((".pt", ".pth")) or Path(policy).exists()):
        raise PolicyError(f"unknown policy {policy!r}; valid policies: {POLICY_CHOICES}")
    elif not Path(policy).is_file():
        raise PolicyError(f"no policy checkpoint at {policy}; valid policies: {POLICY_CHOICES}")
    return load_checkpoint(policy)


def skill_factory(policy: str, task: str = "gear", gripper: str = "franka_hand") -> SkillFactory:
    """The skill of ``policy`` (:func:`load_skill`)."""
    return load_skill(policy, task, gripper)[0]


def policy_note(policy: str, task: str = "gear", gripper: str = "franka_hand") -> str:
    """What every report says of ``policy`` in its header (:func:`load_skill`)."""
    return load_skill(policy, task, gripper)[1]


def _note(loaded: MlpPolicy) -> str:
    m = loaded.meta
    cell = " x ".join(str(m[k]) for k in ("task", "gripper", "object_class", "flow") if m.get(k))
    release = "release head" if loaded.release_head is not None else "trunk release"
    facts = [f"sha256 {loaded.sha256[:12]}", f"hidden {loaded.hidden}", release] + [f for f in (
        str(m.get("trained", "")), f"trained on {cell}" if cell else "") if f]
    return f"learned policy {loaded.path} ({', '.join(facts)})"
