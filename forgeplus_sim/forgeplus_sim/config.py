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
# Recovery faults (disturbance families), each drawn per seed (forgeplus_sim.faults) and named,
# with its drawn magnitudes, in StagingResult.fault:
# - gear "slip": the physical 5 mm in-grip slip mid-carry (slip_mode below); "slip_tilt": the
#   same slip with slip_mode "hand_set_tilt", a labelled option for every tool that names
#   disturbances (the gate, the sweep, the graph): here the displacement alone leaves no tilt.
# - gear "tilt": a hand-set tilt in the grip about the grip point (the pinch axis), no slide,
#   mid-carry, its magnitude from tilt_range_rad (labelled: this world's pads do not make it).
# - gear "grasp_offset": the part pinned in the grip with the pads grasp_offset_range_m low or
#   high on the hub; whatever lean the grip then leaves is physics (the paper: pads 6 mm low
#   gave a 3.5 deg carry lean; here the pinned grip leaves none). Pinned flow only: a table
#   pick that low puts the fingertips on the table.
# - gear "aim_error": a lateral error of the observed target (the truth unchanged) from
#   gear_aim_error_range_m, in any direction: the hub lands on the shaft's chamfer or rim.
# - gear "stall": a burr on the shaft (a mocap body, in the model for this disturbance only)
#   protruding burr_protrusion_m into the clearance at a height from burr_height_range_m: a
#   jam with contact and no descent.
# - bottle "aim_error": a base-aim error toward a cell wall from aim_error_range_m (a rim
#   wedge); "rim_wedge": the same with its length from the wider rim_wedge_range_m.
# - bottle "bottle_tilt": a hand-set tilt in the grip about the grip point at the hand-off,
#   from bottle_tilt_range_rad (labelled like slip_tilt).
DISTURBANCES: dict[str, tuple[str, ...]] = {
    "gear": ("none", "slip", "slip_tilt", "tilt", "grasp_offset", "aim_error", "stall"),
    "bottle": ("none", "aim_error", "rim_wedge", "bottle_tilt"),
}
# Fault ranges, chosen by the geometry and measured with the registered learned skill
# (ABS gear at 10 N / glass bottle at 8.8 N, recovery none, seeds 941000-941001):
# - gear aim: the shaft's 45 deg chamfer spans 0.2-1.7 mm off axis (radial clearance to
#   bore radius minus tip radius), its flat tip lies under the bore's rim beyond that. At
#   0.3-0.6 mm the Franka hand's skill slides down the chamfer and seats (the 2F-140's
#   binds 5-7 mm above the seat at 0.6 mm); at 1-2 mm 4 of 12 episodes still seat, the
#   others bind in the bore, stop on the chamfer (18.5 mm over the seat) or hover; from
#   3 mm none seats: the hub sits on the rim (19.9 mm) pressing 7-32 N, or hovers.
#   1-5 mm: from the chamfer's middle to the bore's radius, the hub's rim over the tip.
GEAR_AIM_MIN_M, GEAR_AIM_MAX_M = 0.001, 0.005
# - the burr: beyond the 0.4 mm diametral clearance no lateral shift of the bore passes
#   it (Franka hand, one seed). At 0.25-0.3 mm the learned skill and the expert pass it in
#   4 of 4 ABS episodes (10 N; peaks 14-19 N), in 1 of 4 steel ones (100 N; at 92 N, the
#   others stuck at 50-54 N); at 0.4 and 0.6 mm nothing passes, the hub stuck on the
#   burr's top at peaks of 29-34 N (ABS) and 50-54 N (steel).
BURR_PROTRUSION_M = 0.0005
# - rim wedge: the cell leaves 11 mm around the bottle's base (51.5 - 3 - 37.5 mm); at
#   8 mm the Franka hand's skill seats, at 12-46 mm the base hangs on the wall's top
#   (78-80 mm over the seat) pressing 9.5-10.5 N. 12-40 mm: past the clearance, with the
#   base's centre still 8.5 mm or more inside the wall.
RIM_WEDGE_MIN_M, RIM_WEDGE_MAX_M = 0.012, 0.040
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
    Defaults follow FORGE / Isaac Lab Forge's observation noise: fingertip pose noise 0.25 mm /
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
    aim_error_range_m: tuple[float, float] = (0.016, 0.026)  # bottle aim_error
    # the families drawn from the fault stream (forgeplus_sim.faults); magnitudes, signs drawn
    tilt_range_rad: tuple[float, float] = (0.0, math.radians(12.0))  # gear tilt
    grasp_offset_range_m: tuple[float, float] = (0.002, 0.006)  # gear grasp_offset, pads low or high
    gear_aim_error_range_m: tuple[float, float] = (GEAR_AIM_MIN_M, GEAR_AIM_MAX_M)  # gear aim_error
    # gear stall: the burr's centre above the base plate, on the shaft's 18.5 mm straight part:
    # the hub 3-15 mm down the bore when it stops (well engaged, well short of its seat)
    burr_height_range_m: tuple[float, float] = (0.003, 0.015)
    burr_protrusion_m: float = BURR_PROTRUSION_M  # gear stall: into the bore clearance, radially
    rim_wedge_range_m: tuple[float, float] = (RIM_WEDGE_MIN_M, RIM_WEDGE_MAX_M)  # bottle rim_wedge
    # bottle bottle_tilt: from under to over the task's 5 deg upright tolerance
    bottle_tilt_range_rad: tuple[float, float] = (math.radians(2.0), math.radians(8.0))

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
        for name in ("slip_tilt_range_rad", "aim_error_range_m", "tilt_range_rad", "grasp_offset_range_m",
                     "gear_aim_error_range_m", "burr_height_range_m", "rim_wedge_range_m", "bottle_tilt_range_rad"):
            lo, hi = getattr(self, name)
            if not 0.0 <= lo <= hi:
                raise ConfigError(f"{name} must be (low, high) with 0 <= low <= high, got {(lo, hi)}")
        if not 0.0 < self.burr_protrusion_m < 0.002:
            raise ConfigError(f"burr_protrusion_m must be in (0, 0.002) m, got {self.burr_protrusion_m}")
        if self.disturbance == "grasp_offset" and self.flow != "pinned":
            # measured: a table pick 2-6 mm low puts the fingertips on the table (69-521 N on
            # the Franka hand) or keeps the 2F-140 from closing; the fault pins the grip instead
            raise ConfigError(f"the grasp_offset disturbance runs in the pinned flow only, not {self.flow!r}")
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
