"""The skill of an episode: the learned force-conditioned policy from a checkpoint, or the
training-only scripted expert.

The learned skill is an MLP (FORGE-plus, sec. "The skill": a 34-dim observation of
proprioception, TCP pose, F/T and the part's up axis, conditioned on the force command;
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
======  ====================================================================

Its action (8): target position delta [m] (3), target rotation delta [rad] (3), the
downward force command as a fraction of F_max (1) and a release logit (1; above 0 the
gripper opens, the first release latches and a scripted retract follows). Whatever the
network emits, the impedance controller bounds the motion per tick and the ForceClamp
saturates the force at F_max: the skill holds no force authority.

A checkpoint (``forgeplus-policy/1``) is a ``torch.save`` of plain tensors and numbers
(loaded with ``weights_only=True``): the layers' weights and biases, the standardization
of the observation and of the 7 continuous action dimensions, and a ``meta`` mapping
(how it was trained). :mod:`forgeplus_control.train_bc` writes them.
"""
from __future__ import annotations

import hashlib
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

__all__ = ["ACT_DIM", "CHECKPOINT_FORMAT", "OBS_DIM", "POLICY_CHOICES", "LearnedSkill", "MlpPolicy", "PolicyError",
           "Skill", "SkillFactory", "action_vector", "load_skill", "observation_features", "policy_note",
           "skill_factory"]

OBS_DIM = 34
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


def observation_features(obs: Observation, f_max_n: float, aim_correction_m: np.ndarray | None = None,
                         out: np.ndarray | None = None) -> np.ndarray:
    """The learned skill's 34-dim observation (the table of the module docstring)."""
    x = np.empty(OBS_DIM) if out is None else out
    target = obs.target_pos_m if aim_correction_m is None else obs.target_pos_m + aim_correction_m
    x[0:7] = obs.q_rad
    x[7:14] = obs.qd_rad_s
    x[14:17] = obs.ee_pos_m - target
    x[17:21] = obs.ee_quat
    x[21:24] = obs.ft_force_n
    x[24:27] = obs.ft_torque_nm
    x[27:30] = obs.part_up
    x[30:33] = obs.part_pos_m - target
    x[33] = f_max_n / GLOBAL_CAP_N
    return x


def action_vector(action: SkillAction, f_max_n: float) -> np.ndarray:
    """A skill action as the 8-dim action of the network (release as 1.0 or 0.0)."""
    down = max(0.0, -float(action.f_cmd_n[2])) / f_max_n if f_max_n > 0 else 0.0
    return np.array([*action.dpos_m, *action.drot_rad, down, 1.0 if action.release else 0.0])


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

    def __post_init__(self) -> None:
        dims = [w.shape for w in self.weights]
        if not dims or dims[0][1] != OBS_DIM or dims[-1][0] != ACT_DIM or any(
                a[0] != b[1] for a, b in zip(dims, dims[1:])) or [b.shape[0] for b in self.biases] != [d[0] for d in dims]:
            raise PolicyError(f"a policy maps {OBS_DIM} observation dims to {ACT_DIM} action dims through "
                              f"consistent layers; these layers are {dims}")
        if not all(np.all(np.isfinite(a)) for a in (*self.weights, *self.biases)):
            raise PolicyError("a policy's weights and biases are finite numbers")
        for name, v, n in (("obs_mean", self.obs_mean, OBS_DIM), ("obs_std", self.obs_std, OBS_DIM),
                           ("act_mean", self.act_mean, CONTINUOUS), ("act_std", self.act_std, CONTINUOUS)):
            if v.shape != (n,) or not np.all(np.isfinite(v)):
                raise PolicyError(f"{name} must be {n} finite numbers, not shape {v.shape}")
        if np.any(self.obs_std <= 0) or np.any(self.act_std <= 0):
            raise PolicyError("the standard deviations of a policy are positive")

    @property
    def hidden(self) -> list[int]:
        return [w.shape[0] for w in self.weights[:-1]]

    def __call__(self, features: np.ndarray) -> np.ndarray:
        """The 8-dim action for one 34-dim observation (continuous dims in SI units)."""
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

    # ---- checkpoints ------------------------------------------------------------------
    def save(self, path: Path) -> Path:
        import torch

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        t = lambda a: torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32))  # noqa: E731
        torch.save({"format": CHECKPOINT_FORMAT, "obs_dim": OBS_DIM, "act_dim": ACT_DIM,
                    "weights": [t(w) for w in self.weights], "biases": [t(b) for b in self.biases],
                    "obs_mean": t(self.obs_mean), "obs_std": t(self.obs_std),
                    "act_mean": t(self.act_mean), "act_std": t(self.act_std), "meta": dict(self.meta)}, path)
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

    def __init__(self, policy: MlpPolicy, world: World, controller: ImpedanceController, f_max_n: float) -> None:
        self.policy = policy
        self.world = world
        self.controller = controller
        self.f_max_n = f_max_n
        self.aim_correction_m = np.zeros(3)
        self.phase = "policy"
        self.nonfinite_ticks = 0  # ticks whose network output was not finite (held instead)
        self._retract_ticks = 0
        self._x = np.empty(OBS_DIM)

    def reset(self) -> None:
        """Back to the network after a recovery primitive (asked only while it drives)."""
        self.phase, self._retract_ticks = "policy", 0

    @property
    def done(self) -> bool:
        return self.phase == "done"

    def detects(self, phase: str) -> bool:
        return phase == "policy"

    def act(self, obs: Observation | None = None) -> SkillAction:
        zero = np.zeros(3)
        if self.phase != "policy":
            self._retract_ticks += 1
            if self._retract_ticks >= self.RETRACT_TICKS:
                self.phase = "done"
            return SkillAction(np.array([0.0, 0.0, self.RETRACT_M / self.RETRACT_TICKS]), zero, zero, True, "retract")
        if obs is None:  # nothing seen yet: hold
            return SkillAction(zero, zero, zero, False, "policy")
        with np.errstate(over="ignore", invalid="ignore"):  # a non-finite output is held, below
            a = self.policy(observation_features(obs, self.f_max_n, self.aim_correction_m, self._x))
        if not np.all(np.isfinite(a)):
            self.nonfinite_ticks += 1
            return SkillAction(zero, zero, zero, False, "policy")
        if a[CONTINUOUS] > 0.0:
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
    registered = policy == "learned"
    if registered:
        from .checkpoints import checkpoint_for

        policy = str(checkpoint_for(task, gripper))
    elif not policy or not (policy.endswith((".pt", ".pth")) or Path(policy).exists()):
        raise PolicyError(f"unknown policy {policy!r}; valid policies: {POLICY_CHOICES}")
    loaded = MlpPolicy.load(policy)
    note = ("registered " if registered else "") + _note(loaded)
    return (lambda world, controller, f_max_n: LearnedSkill(loaded, world, controller, f_max_n)), note


def skill_factory(policy: str, task: str = "gear", gripper: str = "franka_hand") -> SkillFactory:
    """The skill of ``policy`` (:func:`load_skill`)."""
    return load_skill(policy, task, gripper)[0]


def policy_note(policy: str, task: str = "gear", gripper: str = "franka_hand") -> str:
    """What every report says of ``policy`` in its header (:func:`load_skill`)."""
    return load_skill(policy, task, gripper)[1]


def _note(loaded: MlpPolicy) -> str:
    m = loaded.meta
    cell = " x ".join(str(m[k]) for k in ("task", "gripper", "object_class", "flow") if m.get(k))
    facts = [f"sha256 {loaded.sha256[:12]}", f"hidden {loaded.hidden}"] + [f for f in (
        str(m.get("trained", "")), f"trained on {cell}" if cell else "") if f]
    return f"learned policy {loaded.path} ({', '.join(facts)})"
