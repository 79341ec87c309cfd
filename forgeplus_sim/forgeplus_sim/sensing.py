"""Sensing: contact reports over physics substeps and the wrist F/T compensation.

Geom categories are resolved once after compile; per substep only arrays are read.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = [
    "GEOM_OTHER",
    "GEOM_PART",
    "GEOM_GRIPPER",
    "GEOM_PAD",
    "GEOM_ENV",
    "GEOM_ARM",
    "ContactReport",
    "ContactAccumulator",
    "FtCompensator",
]

GEOM_OTHER, GEOM_PART, GEOM_GRIPPER, GEOM_PAD, GEOM_ENV, GEOM_ARM = range(6)


@dataclass(frozen=True)
class ContactReport:
    """Contacts on the held part over one control tick (all physics substeps). [N]

    ``env`` means everything that is not the gripper: fixtures, table, arm links. The
    grip itself (pads and fingers on the part) is reported apart and never counts as a
    contact force on the part for breakage.
    """

    peak_env_normal_n: float  # max over substeps of the summed env normal force on the part
    mean_env_normal_n: float  # mean over substeps of that sum
    peak_single_env_normal_n: float  # largest single env contact normal force on the part
    final_env_normal_n: float  # the sum at the last substep
    grip_normal_n: float  # summed pad/finger normal force on the part, last substep
    pads_touching: int  # how many distinct pad geoms touch the part, last substep
    touching: tuple[str, ...]  # bodies (not the gripper) touching the part during the tick
    tool_env_normal_n: float  # max over substeps of env force on the gripper and, when gripped, the part


# Classes of a contact pair, looked up per (geom, geom) in a table built once.
_PAIR_IGNORED, _PAIR_ENV_ON_PART, _PAIR_GRIP_ON_PART, _PAIR_GRIPPER_ENV = range(4)
_TOOL = (GEOM_PAD, GEOM_GRIPPER)
_NOT_TOOL = (GEOM_ENV, GEOM_ARM, GEOM_OTHER)


def _pair_class(c0: int, c1: int) -> int:
    if c0 == GEOM_PART and c1 == GEOM_PART:
        return _PAIR_IGNORED
    if GEOM_PART in (c0, c1):
        other = c1 if c0 == GEOM_PART else c0
        return _PAIR_GRIP_ON_PART if other in _TOOL else _PAIR_ENV_ON_PART
    if (c0 in _TOOL and c1 in _NOT_TOOL) or (c1 in _TOOL and c0 in _NOT_TOOL):
        return _PAIR_GRIPPER_ENV
    return _PAIR_IGNORED


class ContactAccumulator:
    """Accumulates contact forces on the part over the substeps of one tick.

    Per substep it only keeps two small arrays (each contact's geom pair, and its normal
    force straight from ``efc_force``: the first row of an elliptic-cone contact is its
    normal force, what ``mj_contactForce`` returns); :meth:`report`
    classifies all of them at once with a (ngeom x ngeom) pair table and one
    ``bincount``, so the per-substep cost stays a few array reads.
    """

    def __init__(self, model: mujoco.MjModel, geom_category: np.ndarray, pad_geoms: np.ndarray) -> None:
        if model.opt.cone != mujoco.mjtCone.mjCONE_ELLIPTIC:
            raise ValueError("ContactAccumulator reads normal forces of elliptic cones; the model uses another cone")
        if np.any(model.geom_gap > 0):
            raise ValueError("ContactAccumulator assumes no geom gap (gap contacts carry no constraint row)")
        self._model = model
        ng = model.ngeom
        cat = np.asarray(geom_category)
        classes = np.array([[_pair_class(int(a), int(b)) for b in range(6)] for a in range(6)], dtype=np.intp)
        self._pair = classes[cat[:, None], cat[None, :]].reshape(-1)  # flat (ngeom * ngeom,)
        is_part = cat == GEOM_PART
        g0, g1 = np.divmod(np.arange(ng * ng), ng)
        self._other = np.where(is_part[g0], g1, g0)  # the geom of a pair that is not the part
        self._stride = np.array([ng, 1], dtype=np.int32)
        self._is_pad = np.zeros(ng, dtype=bool)
        self._is_pad[np.asarray(pad_geoms, dtype=np.intp)] = True
        self._geom_body = model.geom_bodyid.copy()
        self._body_names = [model.body(b).name for b in range(model.nbody)]
        self._index_cache: dict[tuple[int, ...], np.ndarray] = {}
        self._no_pairs = np.zeros((0, 2), dtype=np.int32)
        self._no_forces = np.zeros(0)
        self.reset()

    def reset(self) -> None:
        self._pairs: list[np.ndarray] = []
        self._forces: list[np.ndarray] = []

    def add_substep(self, data: mujoco.MjData) -> None:
        """Keep the contacts of the current substep (call after each ``mj_step``)."""
        if data.ncon:
            con = data.contact
            self._pairs.append(con.geom.copy())  # a copy: the contact buffer is reused
            self._forces.append(data.efc_force.take(con.efc_address))
        else:
            self._pairs.append(self._no_pairs)
            self._forces.append(self._no_forces)

    def report(self) -> ContactReport:
        n = len(self._pairs)
        if n == 0:
            return ContactReport(0.0, 0.0, 0.0, 0.0, 0.0, 0, (), 0.0)
        counts = [len(p) for p in self._pairs]
        pairs = np.concatenate(self._pairs) @ self._stride
        fn = np.abs(np.concatenate(self._forces))
        cls = self._pair[pairs]
        sums = np.bincount(self._substep_index(counts) * 4 + cls, weights=fn, minlength=4 * n).reshape(n, 4)
        sums = sums.astype(float, copy=False)  # bincount of no contacts at all gives integers
        env, grip = sums[:, _PAIR_ENV_ON_PART].tolist(), sums[:, _PAIR_GRIP_ON_PART].tolist()
        gripper_env = sums[:, _PAIR_GRIPPER_ENV].tolist()
        # the part belongs to the tool only while the gripper touches it
        tool_env = max(ge + (e if g > 0.0 else 0.0) for e, g, ge in zip(env, grip, gripper_env))
        on_part = cls == _PAIR_ENV_ON_PART
        names: tuple[str, ...] = ()
        peak_single = 0.0
        if on_part.any():
            peak_single = float(fn[on_part].max())
            bodies = set(self._geom_body[self._other[pairs[on_part]]].tolist())
            names = tuple(sorted(self._body_names[b] for b in bodies))
        last = pairs[len(pairs) - counts[-1]:]
        tools = self._other[last[self._pair[last] == _PAIR_GRIP_ON_PART]]
        pads = len(set(tools[self._is_pad[tools]].tolist()))
        return ContactReport(
            peak_env_normal_n=max(env),
            mean_env_normal_n=sum(env) / n,
            peak_single_env_normal_n=peak_single,
            final_env_normal_n=env[-1],
            grip_normal_n=grip[-1],
            pads_touching=pads,
            touching=names,
            tool_env_normal_n=tool_env,
        )

    def _substep_index(self, counts: list[int]) -> np.ndarray:
        """The substep of each kept contact (cached per pattern of counts)."""
        key = tuple(counts)
        idx = self._index_cache.get(key)
        if idx is None:
            idx = np.repeat(np.arange(len(counts)), counts)
            if len(self._index_cache) < 256:
                self._index_cache[key] = idx
        return idx


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of two float 3-vectors (MuJoCo's, a fraction of np.cross's overhead)."""
    out = np.empty(3)
    mujoco.mju_cross(out, a, b)
    return out


class FtCompensator:
    """Wrist F/T: raw sensor -> external wrench on the tool, gravity of hand and payload removed.

    MuJoCo's force/torque sensors report the interaction between the sensor body and its
    parent (the flange) in the sensor-site frame. In quasi-statics that interaction plus
    gravity of the subtree plus external contact forces sum to zero, so the external
    wrench is recovered by subtracting the known gravity of the hand subtree; a held part
    is removed by :meth:`tare`, which stores its weight and lever in the sensor frame.
    Outputs are in the world frame: force [N] on the tool, torque [N m] about the site.
    """

    def __init__(self, model: mujoco.MjModel, sensor_body: int, site: int, force_adr: int, torque_adr: int) -> None:
        self._site = site
        self._fadr = force_adr
        self._tadr = torque_adr
        self._body = sensor_body
        self._gravity = model.opt.gravity.copy()
        self._subtree_mass = float(model.body_subtreemass[sensor_body])
        self._weight = self._subtree_mass * self._gravity  # of the hand subtree [N], world
        self._payload_force_w = np.zeros(3)
        self._payload_lever_s = np.zeros(3)

    def _raw_external(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        rot = data.site_xmat[self._site]
        f_int, t_int = np.empty(3), np.empty(3)
        mujoco.mju_mulMatVec3(f_int, rot, data.sensordata[self._fadr : self._fadr + 3])
        mujoco.mju_mulMatVec3(t_int, rot, data.sensordata[self._tadr : self._tadr + 3])
        lever = data.subtree_com[self._body] - data.site_xpos[self._site]
        # The sensors read the wrench the parent (flange) exerts on the sensor body; in
        # quasi-statics it balances gravity of the subtree and the external wrench.
        f_ext = -f_int - self._weight
        t_ext = -t_int - _cross(lever, self._weight)
        return f_ext, t_ext

    def tare(self, data: mujoco.MjData) -> None:
        """Take the current external wrench as the held payload's weight (call in free space)."""
        self._payload_force_w = np.zeros(3)
        self._payload_lever_s = np.zeros(3)
        f, t = self._raw_external(data)
        rot = data.site_xmat[self._site].reshape(3, 3)
        g_hat = self._gravity / max(float(np.linalg.norm(self._gravity)), 1e-9)
        f = float(f @ g_hat) * g_hat  # a payload's weight is vertical: drop residual grip forces
        ff = float(f @ f)
        lever_w = _cross(f, t) / ff if ff > 1e-9 else np.zeros(3)
        self._payload_force_w = f.copy()
        self._payload_lever_s = rot.T @ lever_w

    def payload(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """The tared payload's weight (force [N], torque [N m] about the site), world frame."""
        lever_w = np.empty(3)
        mujoco.mju_mulMatVec3(lever_w, data.site_xmat[self._site], self._payload_lever_s)
        return self._payload_force_w.copy(), _cross(lever_w, self._payload_force_w)

    def clear_tare(self) -> None:
        self._payload_force_w = np.zeros(3)
        self._payload_lever_s = np.zeros(3)

    def external(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Compensated external (force, torque) in the world frame."""
        f, t = self._raw_external(data)
        f_pay, t_pay = self.payload(data)
        return f - f_pay, t - t_pay
