"""The physics server: a world of its own, stepped on request (the sim node's side of
:class:`~forgeplus_sim.physics.RemotePhysics`)."""
from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from .config import WorldConfig
from .drive import joint_drive_torque
from .physics import Answer, get_state, held_tick, set_state
from .sensing import ContactReport
from .world import World

__all__ = ["PhysicsServer"]


class PhysicsServer:
    """The server side: its own world of the same configuration, stepped on request."""

    def __init__(self, config: WorldConfig) -> None:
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
            pre = held_tick(m, d, acc, substeps, keep_pre=True)  # the controls came with the state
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
