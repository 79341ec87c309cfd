"""The learned skill's observation features and action vector (FORGE-plus, sec. "The
skill": a 34-dim observation of proprioception, TCP pose, F/T and the part's up axis,
conditioned on the force command; here 40: the impedance target's stretch and a fine-scale
aim error are added, see below). The observation is what the fast loop may see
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
scripted retract follows).
"""
from __future__ import annotations

import numpy as np

from forgeplus_sim.world import Observation

from .clamp import GLOBAL_CAP_N
from .errors import PolicyError
from .skill import SkillAction

__all__ = ["ACT_DIM", "CONTINUOUS", "FEATURE_DIMS", "FINE_SCALE_M", "LEGACY_OBS_DIM", "OBS_DIM", "TargetBelief",
           "action_vector", "observation_features"]

OBS_DIM = 40  # the current feature set; LEGACY_OBS_DIM: the first one (no belief, stretch or fine scale)
LEGACY_OBS_DIM = 34
FEATURE_DIMS = (LEGACY_OBS_DIM, 37, OBS_DIM)  # 37: the current set without the fine scale
FINE_SCALE_M = 0.002
ACT_DIM = 8  # dpos (3), drot (3), downward force fraction of F_max (1), release logit (1)
CONTINUOUS = 7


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
