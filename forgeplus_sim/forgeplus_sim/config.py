"""World configuration: an immutable value per task x gripper x object class."""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from .catalog import classes_for_task, object_identity
from .errors import ConfigError, UnknownNameError
from .scene import MODEL_TIMESTEP_S

__all__ = [
    "TASKS",
    "GRIPPERS",
    "FLOWS",
    "CLOCKS",
    "DISTURBANCES",
    "SLIP_DISTURBANCES",
    "SLIP_MODES",
    "SLIP_DURING",
    "WorldConfig",
    "default_config",
]

TASKS: tuple[str, ...] = ("gear", "bottle")
GRIPPERS: tuple[str, ...] = ("franka_hand", "robotiq_2f140")
FLOWS: tuple[str, ...] = ("pinned", "table_pick")
# how a graph's sim advances: one control period per command (lockstep, the default) or on
# the wall clock with the latest command (realtime)
CLOCKS: tuple[str, ...] = ("lockstep", "realtime")
# The gear's "slip" is the physical one (slip_mode below); "slip_tilt" is the same slip with
# slip_mode "hand_set_tilt", a labelled option for every tool that names disturbances (the
# gate, the sweep, the graph): here the displacement alone leaves no tilt in the grip.
DISTURBANCES: dict[str, tuple[str, ...]] = {"gear": ("none", "slip", "slip_tilt"), "bottle": ("none", "aim_error")}
SLIP_DISTURBANCES: tuple[str, ...] = ("slip", "slip_tilt")
# How the gear's slip moves the part: "displacement" (the default) moves it slip_m along
# the approach axis and nothing else, the pads then do what they do; "hand_set_tilt" also
# rotates it by a tilt drawn from slip_tilt_range_rad (not physics: a labelled option).
SLIP_MODES: tuple[str, ...] = ("displacement", "hand_set_tilt")
# When it strikes: mid-carry in staging (the paper), or at a seeded tick of the skill.
SLIP_DURING: tuple[str, ...] = ("carry", "skill")


@dataclass(frozen=True, kw_only=True)
class WorldConfig:
    """Everything that defines one world. Times [s], lengths [m], forces [N], angles [rad].

    Noise values are standard deviations of Gaussian noise on what the fast loop sees;
    the privileged truth (for the evaluator and the scripted expert) stays noise-free.
    Defaults follow FORGE / Isaac Lab Forge (DESIGN.md): fingertip pose noise 0.25 mm /
    0.1 deg, target position noise 1 mm; the F/T noise here is the sensor's own.
    """

    task: str
    gripper: str
    object_class: str
    flow: str = "pinned"
    disturbance: str = "none"
    physics_dt_s: float = MODEL_TIMESTEP_S
    ctrl_dt_s: float = 1.0 / 120.0
    grip_force_n: float = 25.0
    ft_force_noise_n: float = 0.0
    ft_torque_noise_nm: float = 0.0
    part_pos_noise_m: float = 0.00025
    part_rot_noise_rad: float = math.radians(0.1)
    target_pos_noise_m: float = 0.001
    handoff_xy_noise_m: float = 0.0015  # radius of the uniform disk of hand-off offsets
    target_cell: int = 4  # bottle task: rack cell 0..8
    slip_m: float = 0.005
    slip_mode: str = "displacement"
    slip_during: str = "carry"
    slip_skill_window_s: float = 1.0  # slip_during "skill": strikes at a seeded tick within this
    slip_tilt_range_rad: tuple[float, float] = (math.radians(7.5), math.radians(9.5))  # hand_set_tilt only
    aim_error_range_m: tuple[float, float] = (0.016, 0.026)

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise UnknownNameError("task", self.task, TASKS)
        if self.gripper not in GRIPPERS:
            raise UnknownNameError("gripper", self.gripper, GRIPPERS)
        valid_classes = classes_for_task(self.task)
        if self.object_class not in valid_classes:
            object_identity(self.object_class)  # unknown anywhere: lists every class
            raise UnknownNameError(f"object class for task {self.task!r}", self.object_class, valid_classes)
        if self.flow not in FLOWS:
            raise UnknownNameError("flow", self.flow, FLOWS)
        if self.disturbance not in DISTURBANCES[self.task]:
            raise UnknownNameError(f"disturbance for task {self.task!r}", self.disturbance, DISTURBANCES[self.task])
        if self.slip_mode not in SLIP_MODES:
            raise UnknownNameError("slip_mode", self.slip_mode, SLIP_MODES)
        if self.slip_during not in SLIP_DURING:
            raise UnknownNameError("slip_during", self.slip_during, SLIP_DURING)
        if self.disturbance == "slip_tilt":
            object.__setattr__(self, "slip_mode", "hand_set_tilt")  # what the name says
        if not self.slip_skill_window_s >= self.ctrl_dt_s:
            raise ConfigError(f"slip_skill_window_s must be at least one tick ({self.ctrl_dt_s} s), "
                              f"got {self.slip_skill_window_s}")
        if not (self.physics_dt_s > 0 and self.ctrl_dt_s > 0):
            raise ConfigError(f"timesteps must be positive, got physics {self.physics_dt_s}, ctrl {self.ctrl_dt_s}")
        ratio = self.ctrl_dt_s / self.physics_dt_s
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ConfigError(
                f"ctrl_dt_s {self.ctrl_dt_s} must be a whole multiple of physics_dt_s {self.physics_dt_s}"
            )
        if not 0 <= self.target_cell <= 8:
            raise ConfigError(f"target_cell must be 0..8, got {self.target_cell}")
        if not 0 < self.grip_force_n <= 140:
            raise ConfigError(f"grip_force_n must be in (0, 140] N, got {self.grip_force_n}")

    @property
    def has_slip(self) -> bool:
        """The gear's in-grip slip is configured (physical or hand-set)."""
        return self.disturbance in SLIP_DISTURBANCES

    @property
    def substeps(self) -> int:
        """Physics steps per control tick."""
        return round(self.ctrl_dt_s / self.physics_dt_s)

    def with_(self, **changes: object) -> WorldConfig:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)  # type: ignore[arg-type]


_DEFAULT_CLASS = {"gear": "abs_gear", "bottle": "glass_bottle"}


def default_config(task: str, gripper: str = "franka_hand", object_class: str | None = None, **overrides: object) -> WorldConfig:
    """A fresh default configuration for one task (its fragile class unless named)."""
    if task not in TASKS:
        raise UnknownNameError("task", task, TASKS)
    cls = object_class if object_class is not None else _DEFAULT_CLASS[task]
    return WorldConfig(task=task, gripper=gripper, object_class=cls, **overrides)  # type: ignore[arg-type]
