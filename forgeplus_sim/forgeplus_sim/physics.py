"""Where a world's physics integrates: in this process, or in a physics server (lockstep).

:class:`LocalPhysics` is the plain loop. :class:`RemotePhysics` keeps the world as a
mirror and sends each step to a :class:`PhysicsServer` elsewhere (another process, the
sim node of the graph): the mirror's full integration state (so resets and part
placements travel with it) and the controls the mirror's law chose; the server steps
its own copy of the model and answers with the state before the tick's last physics
step, the state after it and the tick's contact report. The mirror then recomputes
the derived quantities of that last pre-step state (``mj_forward``, as ``mj_step`` does
internally) and takes the post-step state on top. The mirror ends every tick with the
very numbers the in-process loop would hold, so a seed gives the same episode either
way; the server alone sees the contacts. A tick on the joint drives
(:mod:`.drive`) is one round trip too: the mirror sets the first substep's torques, the
server evaluates the same law at the other substeps on its own (identical) data.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

import mujoco
import numpy as np

from .drive import joint_drive_torque
from .sensing import ContactAccumulator, ContactReport

if TYPE_CHECKING:
    from .config import WorldConfig
    from .world import ArmTorqueLaw, World

__all__ = ["STATE_SPEC", "Physics", "LocalPhysics", "RemotePhysics", "PhysicsServer", "get_state", "set_state"]

STATE_SPEC = int(mujoco.mjtState.mjSTATE_INTEGRATION)  # everything mj_step reads


def get_state(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    state = np.empty(mujoco.mj_stateSize(model, STATE_SPEC))
    mujoco.mj_getState(model, data, state, STATE_SPEC)
    return state


def set_state(model: mujoco.MjModel, data: mujoco.MjData, state: np.ndarray) -> None:
    mujoco.mj_setState(model, data, np.asarray(state, dtype=float), STATE_SPEC)


class Physics(Protocol):
    def tick(self, world: World, torque_law: ArmTorqueLaw, hold: bool) -> ContactReport: ...

    def drive_tick(self, world: World, q_ref: np.ndarray) -> ContactReport: ...


def _held_tick(model: mujoco.MjModel, data: mujoco.MjData, acc: ContactAccumulator, substeps: int,
               apply: Callable[[], None] | None = None, keep_pre: bool = False) -> np.ndarray | None:
    """One tick with the controls held, the same sequence in this process and in the server:
    ``mj_step1`` (the current state's kinematics), ``apply`` (the law sets the controls),
    ``mj_step2``, then the other substeps; every substep's contacts into ``acc``. With
    ``keep_pre``, returns the integration state before the last substep."""
    pre = get_state(model, data) if keep_pre and substeps == 1 else None
    mujoco.mj_step1(model, data)
    if apply is not None:
        apply()
    mujoco.mj_step2(model, data)
    acc.add_substep(data)
    for i in range(1, substeps):
        if keep_pre and i == substeps - 1:
            pre = get_state(model, data)
        mujoco.mj_step(model, data)
        acc.add_substep(data)
    return pre


class LocalPhysics:
    """The physics of one control tick in this process."""

    def tick(self, world: World, torque_law: ArmTorqueLaw, hold: bool) -> ContactReport:
        m, d, acc = world.model, world.data, world.contacts
        acc.reset()
        if hold:
            _held_tick(m, d, acc, world.config.substeps, lambda: world.apply_torque(torque_law))
        else:
            for _ in range(world.config.substeps):
                world.apply_torque(torque_law)
                mujoco.mj_step(m, d)
                acc.add_substep(d)
        return acc.report()

    def drive_tick(self, world: World, q_ref: np.ndarray) -> ContactReport:
        return self.tick(world, lambda w: joint_drive_torque(w, q_ref), hold=False)


# A request to the server and its answer: (kind, state, substep, substeps, params) ->
# (state before the last step, state after it, the sensor readings of the last step, the
# tick's report or None mid-tick).
Answer = tuple[np.ndarray, np.ndarray, np.ndarray, ContactReport | None]
Link = Callable[[tuple[Any, ...]], Answer]


class RemotePhysics:
    """Steps through ``link`` (a request/answer callable to a :class:`PhysicsServer`)."""

    def __init__(self, link: Link) -> None:
        self.link = link

    def tick(self, world: World, torque_law: ArmTorqueLaw, hold: bool) -> ContactReport:
        m, d = world.model, world.data
        n = world.config.substeps
        report: ContactReport | None = None
        if hold:
            mujoco.mj_step1(m, d)  # the law sees the kinematics of the current state
            world.apply_torque(torque_law)
            pre, post, sensors, report = self.link(("hold", get_state(m, d), 0, n, _NO_PARAMS))
            _adopt(m, d, pre, post, sensors)
        else:
            for i in range(n):
                world.apply_torque(torque_law)
                pre, post, sensors, report = self.link(("substep", get_state(m, d), i, n, _NO_PARAMS))
                _adopt(m, d, pre, post, sensors)
        return _reported(report)

    def drive_tick(self, world: World, q_ref: np.ndarray) -> ContactReport:
        m, d = world.model, world.data
        world.apply_torque(lambda w: joint_drive_torque(w, q_ref))  # the first substep, as the local loop
        pre, post, sensors, report = self.link(("drive", get_state(m, d), 0, world.config.substeps, q_ref))
        _adopt(m, d, pre, post, sensors)
        return _reported(report)


_NO_PARAMS = np.zeros(0)


def _reported(report: ContactReport | None) -> ContactReport:
    if report is None:
        raise RuntimeError("the physics server ended a tick without a contact report")
    return report


def _adopt(model: mujoco.MjModel, data: mujoco.MjData, pre: np.ndarray, post: np.ndarray,
           sensors: np.ndarray) -> None:
    """Leave ``data`` as the server's ``mj_step`` left its own: the post state, with what
    the control side reads of the pre state's forward pass recomputed (kinematics, com
    frames, bias forces: the same functions on the same inputs, so the same bits) and
    the sensors taken from the server (they need the constraint solve, which is not
    repeated here: in contact-heavy ticks it costs as much as a physics substep)."""
    set_state(model, data, pre)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    mujoco.mj_comVel(model, data)
    mujoco.mj_rne(model, data, 0, data.qfrc_bias)
    data.sensordata[:] = sensors
    set_state(model, data, post)


class PhysicsServer:
    """The server side: its own world of the same configuration, stepped on request."""

    def __init__(self, config: WorldConfig) -> None:
        from .world import World

        self.world = World(config)
        self.ticks = 0  # ticks completed (the sim's tick number)

    def handle(self, request: tuple[Any, ...]) -> Answer:
        pre, post, report = self._step(request)
        if report is not None:
            self.ticks += 1
        return pre, post, self.world.data.sensordata.copy(), report

    def _step(self, request: tuple[Any, ...]) -> tuple[np.ndarray, np.ndarray, ContactReport | None]:
        kind, state, substep, substeps, params = request
        world = self.world
        m, d, acc = world.model, world.data, world.contacts
        set_state(m, d, state)
        if kind == "hold":
            acc.reset()
            pre = _held_tick(m, d, acc, substeps, keep_pre=True)  # the controls came with the state
            assert pre is not None
            return pre, get_state(m, d), acc.report()
        if kind == "drive":  # the first substep's torques came with the state
            acc.reset()
            q_ref = np.asarray(params, dtype=float)
            pre = state
            for i in range(substeps):
                if i > 0:
                    world.apply_torque(lambda w: joint_drive_torque(w, q_ref))
                    pre = get_state(m, d) if i == substeps - 1 else pre
                mujoco.mj_step(m, d)
                acc.add_substep(d)
            return np.asarray(pre, dtype=float), get_state(m, d), acc.report()
        if kind == "substep":
            if substep == 0:
                acc.reset()
            mujoco.mj_step(m, d)
            acc.add_substep(d)
            return state, get_state(m, d), acc.report() if substep == substeps - 1 else None
        raise ValueError(f"unknown physics request {kind!r}; valid: hold, drive, substep")
