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

__all__ = ["STATE_SPEC", "Answer", "Physics", "PhysicsWorld", "LocalPhysics", "RemotePhysics", "TorqueLaw", "get_state",
           "held_tick", "set_state"]

TorqueLaw = Callable[[Any], np.ndarray]  # the world's arm torque law (world.ArmTorqueLaw)


class PhysicsWorld(Protocol):
    """What the physics of a tick needs of its world (:class:`~forgeplus_sim.world.World`)."""

    model: mujoco.MjModel
    data: mujoco.MjData
    config: WorldConfig

    @property
    def contacts(self) -> ContactAccumulator: ...

    def apply_torque(self, torque_law: TorqueLaw) -> None: ...

STATE_SPEC = int(mujoco.mjtState.mjSTATE_INTEGRATION)  # everything mj_step reads


def get_state(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    state = np.empty(mujoco.mj_stateSize(model, STATE_SPEC))
    mujoco.mj_getState(model, data, state, STATE_SPEC)
    return state


def set_state(model: mujoco.MjModel, data: mujoco.MjData, state: np.ndarray) -> None:
    mujoco.mj_setState(model, data, np.asarray(state, dtype=float), STATE_SPEC)


class Physics(Protocol):
    def tick(self, world: PhysicsWorld, torque_law: TorqueLaw, hold: bool) -> ContactReport: ...

    def drive_tick(self, world: PhysicsWorld, q_ref: np.ndarray) -> ContactReport: ...


def held_tick(model: mujoco.MjModel, data: mujoco.MjData, acc: ContactAccumulator, substeps: int,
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

    def tick(self, world: PhysicsWorld, torque_law: TorqueLaw, hold: bool) -> ContactReport:
        m, d, acc = world.model, world.data, world.contacts
        acc.reset()
        if hold:
            held_tick(m, d, acc, world.config.substeps, lambda: world.apply_torque(torque_law))
        else:
            for _ in range(world.config.substeps):
                world.apply_torque(torque_law)
                mujoco.mj_step(m, d)
                acc.add_substep(d)
        return acc.report()

    def drive_tick(self, world: PhysicsWorld, q_ref: np.ndarray) -> ContactReport:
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

    def tick(self, world: PhysicsWorld, torque_law: TorqueLaw, hold: bool) -> ContactReport:
        m, d = world.model, world.data
        n = world.config.substeps
        report: ContactReport | None = None
        if hold:
            mujoco.mj_step1(m, d)  # the law sees the kinematics of the current state
            world.apply_torque(torque_law)
            pre, post, sensors, report = self.link(("hold", get_state(m, d), 0, n, _NO_PARAMS))
            adopt_step(m, d, pre, post, sensors)
        else:
            for i in range(n):
                world.apply_torque(torque_law)
                pre, post, sensors, report = self.link(("substep", get_state(m, d), i, n, _NO_PARAMS))
                adopt_step(m, d, pre, post, sensors)
        return _reported(report)

    def drive_tick(self, world: PhysicsWorld, q_ref: np.ndarray) -> ContactReport:
        m, d = world.model, world.data
        world.apply_torque(lambda w: joint_drive_torque(w, q_ref))  # the first substep, as the local loop
        pre, post, sensors, report = self.link(("drive", get_state(m, d), 0, world.config.substeps, q_ref))
        adopt_step(m, d, pre, post, sensors)
        return _reported(report)


_NO_PARAMS = np.zeros(0)


def _reported(report: ContactReport | None) -> ContactReport:
    if report is None:
        raise RuntimeError("the physics server ended a tick without a contact report")
    return report


def adopt_step(model: mujoco.MjModel, data: mujoco.MjData, pre: np.ndarray, post: np.ndarray,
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
