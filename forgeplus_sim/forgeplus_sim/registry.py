"""Models by name: grippers and tasks of the registered scenes."""
from __future__ import annotations

from .catalog import object_identity
from .config import GRIPPERS, WorldConfig
from .errors import UnknownNameError
from .models.bottle_task import bottle_task
from .models.gear_task import gear_task
from .models.gripper import GripperModel
from .models.task import TaskModel
from .scene import scene_xml

__all__ = ["gripper_model", "task_model", "world_xml"]


def gripper_model(name: str) -> GripperModel:
    """The gripper model registered under ``name``."""
    if name == "franka_hand":
        from .models.franka_hand import franka_hand

        return franka_hand()
    if name == "robotiq_2f140":
        from .models.robotiq_2f140 import robotiq_2f140

        return robotiq_2f140()
    raise UnknownNameError("gripper", name, GRIPPERS)


def task_model(config: WorldConfig) -> TaskModel:
    """The task scene of ``config`` with its object class's mass."""
    mass = object_identity(config.object_class).nominal_mass_kg
    assert mass is not None  # load_catalog requires every entry's mass
    if config.task == "gear":
        return gear_task(mass, config.burr_protrusion_m if config.disturbance == "stall" else None)
    return bottle_task(mass, config.target_cell)


def world_xml(config: WorldConfig) -> str:
    """The MJCF text of the scene ``config`` describes."""
    return scene_xml(task_model(config), gripper_model(config.gripper))
