"""Recovery faults: the disturbance families drawn per seed, and the record that names them.

Every family added after the slip and the bottle's aim error draws its parameters from a
stream of its own, ``np.random.default_rng([seed, FAULT_STREAM])``, so that the draws of
the older disturbances (the staging streams 1-3) stay exactly as they were. A
:class:`FaultDraw` holds what was drawn; :func:`fault_record` turns it, with what staging
measured, into the plain JSON-able dict of ``StagingResult.fault``.

The families (config.DISTURBANCES): gear ``tilt`` (hand-set grip tilt mid-carry),
``grasp_offset`` (pads low or high on the hub), ``aim_error`` (observed target offset
onto the shaft's chamfer or rim), ``stall`` (a burr on the shaft); bottle ``rim_wedge``
(the aim error over a wider range) and ``bottle_tilt`` (hand-set grip tilt at the
hand-off).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from .config import WorldConfig
from .disturbances import SlipEvent, draw_aim_error
from .models.gear_task import BURR_BODY, burr_home_pos_m
from .world import World

__all__ = ["FAULT_STREAM", "TILT_FAMILIES", "FaultDraw", "draw_fault", "fault_record", "place_burr"]

FAULT_STREAM = 5  # the seed stream of the fault draws (staging uses 1-3)
TILT_FAMILIES = ("tilt", "bottle_tilt")


@dataclass(frozen=True)
class FaultDraw:
    """The drawn parameters of one episode's fault (zero / None where the family has none)."""

    family: str
    tilt_rad: float = 0.0  # tilt, bottle_tilt: signed, about the TCP y (pinch) axis
    grasp_offset_m: float = 0.0  # grasp_offset: the pads' shift along the part's up axis (+ high, - low)
    aim_m: np.ndarray = field(default_factory=lambda: np.zeros(3))  # gear aim_error, rim_wedge: (3,) world
    burr_height_m: float | None = None  # stall: the burr's centre above the base plate
    burr_azimuth_rad: float | None = None  # stall: about the shaft axis, from world +x


def _sign(rng: np.random.Generator) -> float:
    return 1.0 if rng.random() < 0.5 else -1.0


def draw_fault(world: World, seed: int) -> FaultDraw:
    """The fault of ``seed`` for the world's configured disturbance (from its own stream)."""
    cfg = world.config
    family = cfg.disturbance
    rng = np.random.default_rng([seed, FAULT_STREAM])
    if family == "tilt" or family == "bottle_tilt":
        lo, hi = cfg.tilt_range_rad if family == "tilt" else cfg.bottle_tilt_range_rad
        return FaultDraw(family, tilt_rad=float(rng.uniform(lo, hi)) * _sign(rng))
    if family == "grasp_offset":
        lo, hi = cfg.grasp_offset_range_m
        return FaultDraw(family, grasp_offset_m=float(rng.uniform(lo, hi)) * _sign(rng))
    if family == "aim_error" and cfg.task == "gear":
        lo, hi = cfg.gear_aim_error_range_m
        length, angle = float(rng.uniform(lo, hi)), float(rng.uniform(0.0, 2 * np.pi))  # the shaft is round
        return FaultDraw(family, aim_m=np.array([length * np.cos(angle), length * np.sin(angle), 0.0]))
    if family == "rim_wedge":
        return FaultDraw(family, aim_m=draw_aim_error(world, rng, cfg.rim_wedge_range_m))
    if family == "stall":
        lo, hi = cfg.burr_height_range_m
        return FaultDraw(family, burr_height_m=float(rng.uniform(lo, hi)),
                         burr_azimuth_rad=float(rng.uniform(0.0, 2 * np.pi)))
    return FaultDraw(family)  # none, the slips, the bottle's aim_error: drawn on the staging streams


def place_burr(world: World, fault: FaultDraw) -> None:
    """Put the stall's burr (a mocap body: its pose is in the integration state) where drawn.

    Call after every world reset of the staging (a reset puts it back at the model's pose).
    """
    if fault.burr_height_m is None or fault.burr_azimuth_rad is None:
        return
    m = world.model
    mocap = int(m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, BURR_BODY)])
    x, y, z = burr_home_pos_m()
    world.data.mocap_pos[mocap] = (x, y, z + fault.burr_height_m)
    half = fault.burr_azimuth_rad / 2
    world.data.mocap_quat[mocap] = (math.cos(half), 0.0, 0.0, math.sin(half))
    mujoco.mj_forward(m, world.data)


def _r(x: float, digits: int = 3) -> float:
    return round(float(x), digits)


def _aim(aim_m: np.ndarray) -> dict[str, object]:
    return {"aim_mm": _r(np.hypot(aim_m[0], aim_m[1]) * 1000), "direction_deg": _r(math.degrees(math.atan2(aim_m[1], aim_m[0])))}


def fault_record(cfg: WorldConfig, fault: FaultDraw, *, aim_m: np.ndarray, slip: SlipEvent | None,
                 slip_at_tick: int | None, grip_tilt_end_rad: float) -> dict[str, object]:
    """``StagingResult.fault``: the family, what was drawn and what staging measured.

    ``aim_m`` is the observed-target offset, ``slip`` the carry's slip, ``slip_at_tick``
    the skill slip's tick, ``grip_tilt_end_rad`` the grip tilt at the hand-off (truth,
    unsigned: ``grip_tilt_handoff_deg``). Lengths [mm], angles [deg], plain floats.
    """
    family = cfg.disturbance
    rec: dict[str, object] = {"family": family}
    if family in ("slip", "slip_tilt"):
        rec.update({"slip_mode": cfg.slip_mode, "during": cfg.slip_during, "slide_mm": _r(cfg.slip_m * 1000)})
        if slip is not None:
            rec.update({"tilt_before_deg": _r(math.degrees(slip.tilt_before_rad)), "tilt_deg": _r(math.degrees(slip.tilt_rad))})
            if slip.hand_set_tilt_rad is not None:
                rec["hand_set_tilt_deg"] = _r(math.degrees(slip.hand_set_tilt_rad))
        if slip_at_tick is not None:
            rec["at_tick"] = slip_at_tick  # the skill slip strikes at this tick after the hand-off
    elif family in ("aim_error", "rim_wedge"):
        rec.update(_aim(aim_m))
    elif family in TILT_FAMILIES:
        rec["tilt_deg"] = _r(math.degrees(fault.tilt_rad))  # signed, about the TCP y (pinch) axis
        rec["hand_set"] = True  # labelled: not physics
    elif family == "grasp_offset":
        rec["offset_mm"] = _r(fault.grasp_offset_m * 1000)
    elif family == "stall":
        assert fault.burr_height_m is not None and fault.burr_azimuth_rad is not None
        rec.update({"burr_height_mm": _r(fault.burr_height_m * 1000),
                    "burr_azimuth_deg": _r(math.degrees(fault.burr_azimuth_rad)),
                    "burr_protrusion_mm": _r(cfg.burr_protrusion_m * 1000)})
    if family != "none":
        rec["grip_tilt_handoff_deg"] = _r(math.degrees(grip_tilt_end_rad))  # measured, every family
    return rec
