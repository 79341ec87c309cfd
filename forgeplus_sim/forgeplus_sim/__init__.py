"""forgeplus_sim: the MuJoCo world of FORGE-plus (ROS-free core of the sim node)."""
from __future__ import annotations

from .catalog import ObjectIdentity, classes_for_task, load_catalog, object_identity
from .config import DISTURBANCES, FLOWS, GRIPPERS, SLIP_DURING, SLIP_MODES, TASKS, WorldConfig, default_config
from .errors import ConfigError, ForgeplusError, StagingError, UnknownNameError
from .identity import IdentityError, parse_identity
from .sensing import ContactReport
from .world import Observation, Truth, World, quat_tilt_rad

__all__ = [
    "DISTURBANCES",
    "FLOWS",
    "GRIPPERS",
    "SLIP_DURING",
    "SLIP_MODES",
    "TASKS",
    "ConfigError",
    "ContactReport",
    "ForgeplusError",
    "IdentityError",
    "ObjectIdentity",
    "Observation",
    "StagingError",
    "Truth",
    "UnknownNameError",
    "World",
    "WorldConfig",
    "classes_for_task",
    "default_config",
    "load_catalog",
    "object_identity",
    "parse_identity",
    "quat_tilt_rad",
]
