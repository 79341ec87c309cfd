"""Shared fixtures: worlds are cheap to build (one compile), so each test builds its own."""
from __future__ import annotations

import numpy as np
import pytest

from forgeplus_sim import World, default_config
from forgeplus_sim.config import GRIPPERS
from forgeplus_sim.staging import JointDrive, StagingResult, stage

GRIPPER_NAMES = GRIPPERS  # forgeplus_sim.config's


def staged(task: str, gripper: str, seed: int = 0, **overrides: object) -> tuple[World, StagingResult, JointDrive]:
    """A world staged to its hand-off, with the drive that holds it there."""
    world = World(default_config(task, gripper, **overrides))
    result = stage(world, seed)
    return world, result, JointDrive(world, q_ref=result.drive_q_ref.copy())


@pytest.fixture(params=GRIPPER_NAMES)
def gripper(request: pytest.FixtureRequest) -> str:
    return str(request.param)


def finite(*arrays: np.ndarray) -> bool:
    return all(bool(np.all(np.isfinite(a))) for a in arrays)
