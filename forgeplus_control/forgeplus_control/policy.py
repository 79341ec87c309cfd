"""The skill of an episode: the learned force-conditioned policy from a checkpoint, or the
training-only scripted expert.

The learned skill is an MLP (FORGE-plus, sec. "The skill": a 34-dim observation of
proprioception, TCP pose, F/T and the part's up axis, conditioned on the force command;
here 40: the impedance target's stretch and a fine-scale aim error are added, see below;
position deltas on the impedance controller, whose per-tick motion is bounded; an 8th
action dimension decides the release). Its observation is what the fast loop may see
(:class:`~forgeplus_sim.world.Observation`, noisy), never privileged state:

======  ====================================================================
dims    feature
======  ====================================================================
0-6     joint angles [rad]
7-13    joint velocities [rad/s]
14-16   TCP position minus the believed target (plus the aim correction) [m]
17-20   TCP orientation quaternion (w, x, y, z)
21-23   F/T force [N], 24-26 F/T torque [N m] (world frame, compensated)
27-29   the part's up axis (world)
30-32   part position minus the believed target [m]
33      F_max / 120 N (the force ceiling that conditions the network)
34-36   the impedance target minus the TCP [m] (the controller's own state)
37-39   dims 30-32 clipped to +-2 mm (the fine scale of the aim: standardized on
        their own, a 0.2 mm error is not lost in the 30 mm of the approach)
======  ====================================================================

The believed target of the current feature set is the running mean of the target's
observations since the skill started (:class:`TargetBelief`): the target is a fixed part
and its observation noise (1 mm) is drawn afresh every tick, so its mean converges (about
0.07 mm after 200 ticks) where a single observation is 1 mm off at 0.2 mm of radial
clearance (the legacy set used each tick's observation).
Dims 34-36 are what FORGE's policy sees through its previous action (the action there is
the target); here the action is a delta on the target, so without them the target was
state the network could not see: the expert's labels depend on it (its lateral servo is
toward the target, its descent stops at a 2 mm lead), and a learner once let it run
10-23 mm from a wedged gear (docs/findings-skill.md). Checkpoints of the first feature set
(34 dims, without them) still load and run, on each tick's raw target as they were trained.

Its action (8): target position delta [m] (3), target rotation delta [rad] (3), the
downward force command as a fraction of F_max (1) and a release logit (1; above 0 for
``RELEASE_CONFIRM_TICKS`` ticks in a row the gripper opens, the release latches and a
scripted retract follows). A checkpoint may carry an input-skip release head
(:class:`ReleaseHead`, trained by :mod:`forgeplus_control.release_head`): one linear layer
on raw features (of dims 0-33, the observation and F_cmd: by default the part's height over
its believed target and F_cmd) with the standardization folded
in and its own threshold; then the head alone decides the release (the mean of its logit
over its window of ticks above its threshold) and the trunk's release logit is not read.
Whatever the
network emits, the impedance controller bounds the motion per tick and the ForceClamp
saturates the force at F_max: the skill holds no force authority.

A checkpoint (``forgeplus-policy/1``) is a ``torch.save`` of plain tensors and numbers
(loaded with ``weights_only=True``): the layers' weights and biases, the standardization
of the observation and of the 7 continuous action dimensions, a ``meta`` mapping (how it
was trained) and, if it has one, the ``release_head`` (weight, bias, threshold, meta). :mod:`forgeplus_control.train_bc` writes them.
"""
from __future__ import annotations

import hashlib
import math
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from forgeplus_sim.world import Observation, World

from .clamp import GLOBAL_CAP_N
from .errors import ControlError
from .expert import ScriptedExpert
from .impedance import ImpedanceController
from .skill import SkillAction

__all__ = ["ACT_DIM", "CHECKPOINT_FORMAT", "HEAD_DIM", "HEAD_INPUTS", "HEAD_WINDOW_TICKS", "LEGACY_OBS_DIM", "OBS_DIM", "POLICY_CHOICES", "LearnedSkill", "MlpPolicy",
           "PolicyError", "ReleaseHead", "Skill", "SkillFactory", "TargetBelief", "action_vector", "load_policy", "load_skill", "observation_features",
           "policy_note",
           "skill_factory"]

OBS_DIM = 40  # the current feature set; LEGACY_OBS_DIM: the first one (no belief, stretch or fine scale)
LEGACY_OBS_DIM = 34
FEATURE_DIMS = (LEGACY_OBS_DIM, 37, OBS_DIM)  # 37: the current set without the fine scale
FINE_SCALE_M = 0.002
ACT_DIM = 8  # dpos (3), drot (3), downward force fraction of F_max (1), release logit (1)
CONTINUOUS = 7
CHECKPOINT_FORMAT = "forgeplus-policy/1"
POLICY_CHOICES = (f"learned (the registered checkpoint of the task x gripper, forgeplus_control.checkpoints), "
                  f"expert (the training-only scripted expert) or the path of a {CHECKPOINT_FORMAT} checkpoint")
EXPERT_NOTE = "training-only scripted expert, not a learned policy"


class PolicyError(ControlError):
    """A policy that cannot be loaded or used."""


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


class TargetBelief:
    """The believed target position: the running mean of its observations since the
    skill started (the target is fixed; its observation noise is per tick)."""

    def __init__(self) -> None:
        self.n = 0
        self.mean_m = np.zeros(3)

    def update(self, observed_m: np.ndarray) -> np.ndarray:
        """Take one observation in; the mean so far."""
        self.n += 1
        self.mean_m += (observed_m - self.mean_m) / self.n
        return self.mean_m


def observation_features(obs: Observation, f_max_n: float, aim_correction_m: np.ndarray | None = None,
                         out: np.ndarray | None = None, target_pos_m: np.ndarray | None = None,
                         believed_target_m: np.ndarray | None = None, dim: int = OBS_DIM) -> np.ndarray:
    """The learned skill's observation (the table of the module docstring), its first
    ``dim`` features (one of :data:`FEATURE_DIMS`); the stretch is from the impedance target
    ``target_pos_m`` (none if not given). The target is ``believed_target_m`` (a
    :class:`TargetBelief`'s mean) if given, else this tick's observation of it."""
    if dim not in FEATURE_DIMS:
        raise PolicyError(f"an observation has one of {FEATURE_DIMS} features (the current set: {OBS_DIM}), not {dim}")
    x = np.empty(dim) if out is None else out
    seen = obs.target_pos_m if believed_target_m is None else believed_target_m
    target = seen if aim_correction_m is None else seen + aim_correction_m
    x[0:7] = obs.q_rad
    x[7:14] = obs.qd_rad_s
    x[14:17] = obs.ee_pos_m - target
    x[17:21] = obs.ee_quat
    x[21:24] = obs.ft_force_n
    x[24:27] = obs.ft_torque_nm
    x[27:30] = obs.part_up
    x[30:33] = obs.part_pos_m - target
    x[33] = f_max_n / GLOBAL_CAP_N
    if dim > LEGACY_OBS_DIM:
        x[34:37] = 0.0 if target_pos_m is None else target_pos_m - obs.ee_pos_m
    if dim > 37:
        np.clip(x[30:33], -FINE_SCALE_M, FINE_SCALE_M, out=x[37:40])
    return x


def action_vector(action: SkillAction, f_max_n: float) -> np.ndarray:
    """A skill action as the 8-dim action of the network (release as 1.0 or 0.0)."""
    down = max(0.0, -float(action.f_cmd_n[2])) / f_max_n if f_max_n > 0 else 0.0
    return np.array([*action.dpos_m, *action.drot_rad, down, 1.0 if action.release else 0.0])


HEAD_DIM = LEGACY_OBS_DIM  # the release head reads raw features only: the observation and F_cmd (dims 0-33)
# the ones it reads by default: the part's height over the believed target (32) and F_cmd (33).
# On all 34 the fit also weighed the arm's joints and TCP pose, which vary with the flow and the
# grasp, and no threshold lay between a gear head's pre-seat and seated ticks; with the F/T
# force it read a jam pressed at 47 N 1.2 mm above the seat as a seat (a jam presses as hard as
# a seat does, and the logit grows with the force); with the lateral offset it never fired on a
# glass bottle standing at its seat 9.4 mm off the cell's axis (the cell is wider than the
# bottle): docs/findings-skill.md, section 12
HEAD_INPUTS = (32, 33)
# the head's logit is averaged over this many ticks before it is held against the threshold:
# the part's position is observed with 0.25 mm of noise a tick, the gear's seat tolerance is
# 0.6 mm, and a gear stalled 0.93 mm up had three noisy ticks in a row cross a per-tick
# threshold; a mean of 8 has a third of the noise (67 ms at 120 Hz)
HEAD_WINDOW_TICKS = 8


@dataclass
class ReleaseHead:
    """The input-skip release head: ``logit = weight . x[inputs] + bias`` on the raw
    (unstandardized) features; the gripper opens once the logit's mean over the last
    ``window_ticks`` ticks is above ``threshold``, which was set on these very numbers
    (after the standardization was folded in) under that rule."""

    weight: np.ndarray  # (len(inputs),)
    bias: float
    threshold: float
    meta: dict[str, Any] = field(default_factory=dict)
    inputs: tuple[int, ...] = HEAD_INPUTS  # feature indices, all below HEAD_DIM
    window_ticks: int = HEAD_WINDOW_TICKS  # the logit's running mean over this many ticks is what crosses

    def __post_init__(self) -> None:
        self.weight = np.asarray(self.weight, dtype=float)
        self.inputs = tuple(int(i) for i in self.inputs)
        if not self.inputs or len(set(self.inputs)) != len(self.inputs) or not all(
                0 <= i < HEAD_DIM for i in self.inputs):
            raise PolicyError(f"a release head reads distinct raw features (indices 0-{HEAD_DIM - 1}), "
                              f"not {self.inputs}")
        if self.weight.shape != (len(self.inputs),) or not np.all(np.isfinite(self.weight)) or not (
                math.isfinite(self.bias) and math.isfinite(self.threshold)):
            raise PolicyError(f"a release head is one finite weight per input ({len(self.inputs)}), a finite "
                              f"bias and threshold; got weights of shape {self.weight.shape}")
        if int(self.window_ticks) < 1:
            raise PolicyError(f"a release head averages its logit over at least 1 tick, not {self.window_ticks}")
        self.window_ticks = int(self.window_ticks)
        self._index = np.array(self.inputs)

    def logit(self, features: np.ndarray) -> float:
        return float(self.weight @ features[self._index]) + self.bias

    def logits(self, features: np.ndarray) -> np.ndarray:
        """The logit of each row of ``features`` (n, >= HEAD_DIM)."""
        return features[:, self._index] @ self.weight + self.bias


@dataclass
class MlpPolicy:
    """The network in numpy (a few matrix products a tick; torch only to train and load)."""

    weights: list[np.ndarray]  # (out, in) per layer
    biases: list[np.ndarray]
    obs_mean: np.ndarray
    obs_std: np.ndarray
    act_mean: np.ndarray  # of the 7 continuous action dimensions
    act_std: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)
    path: str = ""
    sha256: str = ""
    release_head: ReleaseHead | None = None  # if set, it alone decides the release

    def __post_init__(self) -> None:
        dims = [w.shape for w in self.weights]
        if not dims or dims[0][1] not in FEATURE_DIMS or dims[-1][0] != ACT_DIM or any(
                a[0] != b[1] for a, b in zip(dims, dims[1:])) or [b.shape[0] for b in self.biases] != [d[0] for d in dims]:
            raise PolicyError(f"a policy maps {OBS_DIM} observation dims (or an earlier set's: {FEATURE_DIMS}) to "
                              f"{ACT_DIM} action dims through consistent layers; these layers are {dims}")
        if not all(np.all(np.isfinite(a)) for a in (*self.weights, *self.biases)):
            raise PolicyError("a policy's weights and biases are finite numbers")
        obs_dim = dims[0][1]
        for name, v, n in (("obs_mean", self.obs_mean, obs_dim), ("obs_std", self.obs_std, obs_dim),
                           ("act_mean", self.act_mean, CONTINUOUS), ("act_std", self.act_std, CONTINUOUS)):
            if v.shape != (n,) or not np.all(np.isfinite(v)):
                raise PolicyError(f"{name} must be {n} finite numbers, not shape {v.shape}")
        if np.any(self.obs_std <= 0) or np.any(self.act_std <= 0):
            raise PolicyError("the standard deviations of a policy are positive")

    @property
    def obs_dim(self) -> int:
        """How many observation features it reads (:data:`FEATURE_DIMS`)."""
        return int(self.weights[0].shape[1])

    @property
    def hidden(self) -> list[int]:
        return [w.shape[0] for w in self.weights[:-1]]

    def __call__(self, features: np.ndarray) -> np.ndarray:
        """The 8-dim action for one observation (continuous dims in SI units)."""
        h = (features - self.obs_mean) / self.obs_std
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = w @ h + b
            if i < last:
                h = np.where(h > 0.0, h, np.expm1(np.minimum(h, 0.0)))  # ELU
        out = np.empty(ACT_DIM)
        out[:CONTINUOUS] = h[:CONTINUOUS] * self.act_std + self.act_mean
        out[CONTINUOUS] = h[CONTINUOUS]
        return out

    def restandardized(self, obs_mean: np.ndarray, obs_std: np.ndarray, act_mean: np.ndarray,
                       act_std: np.ndarray) -> MlpPolicy:
        """The same function with other standardizations of its input and its 7 continuous
        outputs: the first layer and the last one absorb the change (a warm start, a soup)."""
        weights, biases = [w.copy() for w in self.weights], [b.copy() for b in self.biases]
        # input: h = (x - m0) / s0 = ((x - m1) / s1 * s1 + m1 - m0) / s0
        biases[0] = biases[0] + weights[0] @ ((obs_mean - self.obs_mean) / self.obs_std)
        weights[0] = weights[0] * (obs_std / self.obs_std)[None, :]
        # output (continuous dims): y = h_old * s0 + m0 = h_new * s1 + m1
        k = self.act_std / act_std
        weights[-1][:CONTINUOUS] *= k[:, None]
        biases[-1][:CONTINUOUS] = biases[-1][:CONTINUOUS] * k + (self.act_mean - act_mean) / act_std
        return MlpPolicy(weights, biases, np.array(obs_mean, float), np.array(obs_std, float),
                         np.array(act_mean, float), np.array(act_std, float), dict(self.meta),
                         release_head=self.release_head)  # on the raw features: unchanged

    # ---- checkpoints ------------------------------------------------------------------
    def save(self, path: Path) -> Path:
        import torch

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        t = lambda a: torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32))  # noqa: E731
        raw: dict[str, Any] = {"format": CHECKPOINT_FORMAT, "obs_dim": self.obs_dim, "act_dim": ACT_DIM,
                               "weights": [t(w) for w in self.weights], "biases": [t(b) for b in self.biases],
                               "obs_mean": t(self.obs_mean), "obs_std": t(self.obs_std),
                               "act_mean": t(self.act_mean), "act_std": t(self.act_std), "meta": dict(self.meta)}
        head = self.release_head
        if head is not None:  # float64: the threshold was set on exactly these numbers
            raw["release_head"] = {"weight": torch.from_numpy(np.asarray(head.weight, dtype=np.float64)),
                                   "bias": float(head.bias), "threshold": float(head.threshold),
                                   "inputs": list(head.inputs), "window_ticks": head.window_ticks,
                                   "meta": dict(head.meta)}
        torch.save(raw, path)
        return path

    @classmethod
    def load(cls, path: Path | str) -> MlpPolicy:
        import torch

        path = Path(path)
        if not path.is_file():
            raise PolicyError(f"no policy checkpoint at {path}; valid policies: {POLICY_CHOICES}")
        try:
            raw = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as err:  # noqa: BLE001 - any unreadable file is the same refusal
            raise PolicyError(f"{path} is not a {CHECKPOINT_FORMAT} checkpoint: {err}") from err
        if not isinstance(raw, Mapping) or raw.get("format") != CHECKPOINT_FORMAT:
            found = raw.get("format") if isinstance(raw, Mapping) else type(raw).__name__
            raise PolicyError(f"{path} is not a {CHECKPOINT_FORMAT} checkpoint (format: {found!r})")
        try:
            n = lambda v: v.detach().cpu().numpy().astype(float)  # noqa: E731
            policy = cls([n(w) for w in raw["weights"]], [n(b) for b in raw["biases"]], n(raw["obs_mean"]),
                         n(raw["obs_std"]), n(raw["act_mean"]), n(raw["act_std"]), dict(raw.get("meta", {})))
            head = raw.get("release_head")
            if head is not None:
                policy.release_head = ReleaseHead(n(head["weight"]), float(head["bias"]), float(head["threshold"]),
                                                  dict(head.get("meta", {})), tuple(head["inputs"]),
                                                  int(head["window_ticks"]))
        except (KeyError, AttributeError, TypeError) as err:
            raise PolicyError(f"{path}: a {CHECKPOINT_FORMAT} checkpoint lacks or mistypes {err}") from err
        policy.path, policy.sha256 = str(path.resolve()), hashlib.sha256(path.read_bytes()).hexdigest()
        return policy

    @classmethod
    def from_layers(cls, layers: Sequence[tuple[np.ndarray, np.ndarray]], obs_mean: np.ndarray, obs_std: np.ndarray,
                    act_mean: np.ndarray, act_std: np.ndarray, meta: Mapping[str, Any] | None = None) -> MlpPolicy:
        return cls([np.asarray(w, float) for w, _ in layers], [np.asarray(b, float) for _, b in layers],
                   np.asarray(obs_mean, float), np.asarray(obs_std, float), np.asarray(act_mean, float),
                   np.asarray(act_std, float), dict(meta or {}))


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
        from .checkpoints import checkpoint_for

        policy = str(checkpoint_for(task, gripper))
    elif not policy or not (policy.endswith((".pt", ".pth")) or Path(policy).exists()):
        raise PolicyError(f"unknown policy {policy!r}; valid policies: {POLICY_CHOICES}")
    return MlpPolicy.load(policy)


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
