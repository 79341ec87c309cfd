"""The learned skill's network in numpy (a few matrix products a tick; torch only to train
and to read checkpoints, :mod:`.checkpoint`), and its input-skip release head.

A checkpoint may carry an input-skip release head
(:class:`ReleaseHead`, trained by :mod:`forgeplus_train.release_head`): one linear layer
on raw features (of dims 0-33, the observation and F_cmd: by default the part's height over
its believed target and F_cmd) with the standardization folded
in and its own threshold; then the head alone decides the release (the mean of its logit
over its window of ticks above its threshold) and the trunk's release logit is not read.
Whatever the
network emits, the impedance controller bounds the motion per tick and the ForceClamp
saturates the force at F_max: the skill holds no force authority.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import PolicyError
from .features import ACT_DIM, CONTINUOUS, FEATURE_DIMS, LEGACY_OBS_DIM, OBS_DIM

__all__ = ["HEAD_DIM", "HEAD_INPUTS", "HEAD_WINDOW_TICKS", "MlpPolicy", "ReleaseHead"]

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
        out: np.ndarray = features[:, self._index] @ self.weight + self.bias
        return out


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

    @classmethod
    def from_layers(cls, layers: Sequence[tuple[np.ndarray, np.ndarray]], obs_mean: np.ndarray, obs_std: np.ndarray,
                    act_mean: np.ndarray, act_std: np.ndarray, meta: Mapping[str, Any] | None = None) -> MlpPolicy:
        return cls([np.asarray(w, float) for w, _ in layers], [np.asarray(b, float) for _, b in layers],
                   np.asarray(obs_mean, float), np.asarray(obs_std, float), np.asarray(act_mean, float),
                   np.asarray(act_std, float), dict(meta or {}))
