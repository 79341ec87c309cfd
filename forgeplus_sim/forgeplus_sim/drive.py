"""The joint drives' law: a stiff joint PD with the model's gravity/Coriolis compensation.

Staging and the scripted primitives move the arm on it, evaluated at every physics
substep like a robot's own joint controller (the Franka's joint impedance runs at 1 kHz
in its control box, below the 120 Hz loop). It depends only on the reference ``q_ref``
and the state, so a physics server evaluates it itself and a tick on the drives costs
one lockstep round trip, not one per substep.
"""
from __future__ import annotations

from typing import Protocol

import mujoco
import numpy as np

__all__ = ["DRIVE_KP", "DRIVE_KD", "Arm", "joint_drive_torque"]


class Arm(Protocol):
    """What the law reads of a world (:class:`~forgeplus_sim.world.World`): its state and
    where the arm's joints are in it."""

    data: mujoco.MjData
    arm_qpos_adr: np.ndarray
    arm_dof_adr: np.ndarray

DRIVE_KP = np.array([2000.0, 2000.0, 2000.0, 2000.0, 600.0, 500.0, 200.0])  # [N m / rad]
DRIVE_KD = np.array([120.0, 120.0, 100.0, 100.0, 30.0, 25.0, 12.0])  # [N m s / rad]


def joint_drive_torque(world: Arm, q_ref: np.ndarray) -> np.ndarray:
    """The 7 joint torques [N m] that pull the arm to ``q_ref`` [rad] now."""
    d = world.data
    q = d.qpos[world.arm_qpos_adr]
    qd = d.qvel[world.arm_dof_adr]
    tau: np.ndarray = DRIVE_KP * (q_ref - q) - DRIVE_KD * qd + d.qfrc_bias[world.arm_dof_adr]
    return tau
