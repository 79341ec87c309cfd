"""Gear insertion: the Factory/FORGE GearMesh scene with a 0.4 mm diametral clearance.

Geometry (the dimensions of Isaac Lab Factory's GearMesh, which FORGE uses): a 5 mm base plate with
three shafts along its x axis at +50.75 mm (small gear), +20.25 mm (medium, the target)
and -30.25 mm (large); shafts 20 mm tall with radius 4.95 mm and a chamfered tip; the
medium gear has a 35.5 mm hub and a 5.15 mm bore radius: 0.4 mm diametral clearance.

The bore is a ring of boxes (exact flats at the bore radius, no convex decomposition
that would close the gap), the shaft a cylinder with a convex frustum tip. Bore and
shaft use margin 0 and a stiff contact (solref 0.004 1, solimp
0.95 0.99 0.001).

The gripper does not touch the bore's boxes either: their outer faces make the hub a
24-gon, and flat pads squeezing a polygon rock on its face edges (box-box contacts at the
edges alone), rattle under the bore's jolts and throw the part across the bore (contact
spikes of 0.5-21 kN in about one steel gear in four at 100 N; docs/findings-skill.md,
section 3). The gripper grips a round hub instead: a cylinder of the hub's radius that only
the gripper's geoms collide with (the same tight contact), while the boxes keep the bore.
Measured: the Franka hand and the expert, steel at 100 N, 24 episodes: 0 broken, peaks
62-87 N (the 24-gon: 7 broken, up to 3 kN).

The bore's boxes do not touch the supports (the base plate, the table): a gear resting
on one would make 4 contacts per box, 96 in all, and a tick of it costs 12-20 ms of
physics. Its footprint instead is a ring of 8 small spheres (radius 1 mm, outer edge
0.2 mm inside the hub) at its bottom face, which touch the supports alone: 8 contacts.
The clean, table-pick, slip and steel gates give the same outcomes as with the boxes
(all seated, no break) at about half the wall time.
"""
from __future__ import annotations

import math

from .mjcf import frustum_mesh, quat_axis_angle, vec
from .task import TaskModel

__all__ = [
    "BASE_POS_M",
    "PLATE_THICKNESS_M",
    "SHAFT_X_M",
    "SHAFT_HEIGHT_M",
    "SHAFT_RADIUS_M",
    "BORE_RADIUS_M",
    "HUB_RADIUS_M",
    "GEAR_HEIGHT_M",
    "BORE_SEGMENTS",
    "BURR_BODY",
    "burr_home_pos_m",
    "gear_task",
]

BASE_POS_M = (0.5, 0.0, 0.0)
PLATE_THICKNESS_M = 0.005
SHAFT_X_M = {"small": 0.05075, "medium": 0.02025, "large": -0.03025}
SHAFT_HEIGHT_M = 0.020
SHAFT_RADIUS_M = 0.00495
SHAFT_CHAMFER_M = 0.0015  # 45 deg chamfer: tip radius 3.45 mm
BORE_RADIUS_M = 0.00515
HUB_RADIUS_M = 0.03550 / 2
GEAR_HEIGHT_M = 0.025
BORE_SEGMENTS = 24
FOOT_SPHERES = 8
FOOT_RADIUS_M = 0.001
FOOT_RING_M = HUB_RADIUS_M - 0.0012  # the spheres' outer edge 0.2 mm inside the hub
NEIGHBOUR_RADIUS_M = {"small": 0.0095, "large": 0.0295}
NEIGHBOUR_HEIGHT_M = 0.010
# The stall's burr: a small box on the medium shaft's straight section, in a mocap body of its
# own (its seeded height and azimuth are the body's mocap pose, which travels in the
# integration state to a physics server), protruding radially into the bore's clearance.
BURR_BODY = "shaft_burr"
BURR_RADIAL_M = 0.0015  # the box's radial length (most of it inside the shaft)
BURR_HALF_WIDTH_M = 0.001  # tangential half width
BURR_HALF_HEIGHT_M = 0.0005  # vertical half height: a 1 mm tall, 2 mm wide raised lip

_TIGHT = 'margin="0" solref="0.004 1" solimp="0.95 0.99 0.001"'
_GRIPPER_BIT = 4  # the contype of every gripper geom (models/gripper.py, the Franka hand's and 2F-140's links)
_NOT_GRIPPER = 15 & ~_GRIPPER_BIT  # the part class's conaffinity (15) without the gripper


def _shaft(name: str, x: float) -> str:
    straight = SHAFT_HEIGHT_M - SHAFT_CHAMFER_M
    z0 = PLATE_THICKNESS_M
    return (
        f'<geom name="{name}_shaft" class="world_static" type="cylinder" {_TIGHT} '
        f'size="{SHAFT_RADIUS_M} {straight / 2}" pos="{x} 0 {z0 + straight / 2}" rgba="0.7 0.7 0.72 1"/>'
        f'<geom name="{name}_shaft_tip" class="world_static" type="mesh" mesh="shaft_tip" {_TIGHT} '
        f'pos="{x} 0 {z0 + straight}" rgba="0.7 0.7 0.72 1"/>'
    )


def _gear_part(mass_kg: float) -> str:
    radial_half = (HUB_RADIUS_M - BORE_RADIUS_M) / 2
    tangential_half = HUB_RADIUS_M * math.tan(math.pi / BORE_SEGMENTS)
    centre_r = BORE_RADIUS_M + radial_half
    geoms = []
    for k in range(BORE_SEGMENTS):
        a = 2 * math.pi * k / BORE_SEGMENTS
        q = quat_axis_angle((0.0, 0.0, 1.0), a)
        pos = (centre_r * math.cos(a), centre_r * math.sin(a), GEAR_HEIGHT_M / 2)
        geoms.append(
            f'<geom name="gear_seg{k}" class="part" contype="64" conaffinity="{_NOT_GRIPPER}" type="box" {_TIGHT} '
            f'size="{radial_half:.9g} {tangential_half:.9g} {GEAR_HEIGHT_M / 2}" '
            f'pos="{vec(pos)}" quat="{vec(q)}" rgba="0.85 0.55 0.15 1"/>'
        )
    for k in range(FOOT_SPHERES):
        a = 2 * math.pi * (k + 0.5) / FOOT_SPHERES
        pos = (FOOT_RING_M * math.cos(a), FOOT_RING_M * math.sin(a), FOOT_RADIUS_M)
        geoms.append(
            f'<geom name="gear_foot{k}" class="part" contype="128" conaffinity="16" type="sphere" {_TIGHT} '
            f'size="{FOOT_RADIUS_M}" pos="{vec(pos)}" rgba="0.85 0.55 0.15 1" group="3"/>'
        )
    geoms.append(  # what the gripper grips: the round hub (the gripper's geoms have contype 4)
        f'<geom name="gear_hub_grip" class="part" type="cylinder" contype="0" conaffinity="{_GRIPPER_BIT}" {_TIGHT} '
        f'size="{HUB_RADIUS_M} {GEAR_HEIGHT_M / 2}" pos="0 0 {GEAR_HEIGHT_M / 2}" rgba="0.85 0.55 0.15 1" group="3"/>'
    )
    r2 = BORE_RADIUS_M**2 + HUB_RADIUS_M**2
    izz = mass_kg * r2 / 2
    ixx = mass_kg * (3 * r2 + GEAR_HEIGHT_M**2) / 12
    return (
        f'<body name="part" pos="0 0 0.5">'
        f'<freejoint name="part_free"/>'
        f'<inertial pos="0 0 {GEAR_HEIGHT_M / 2}" mass="{mass_kg}" diaginertia="{ixx:.9g} {ixx:.9g} {izz:.9g}"/>'
        + "".join(geoms)
        + '<site name="part_origin" size="0.002"/>'
        "</body>"
    )


def burr_home_pos_m() -> tuple[float, float, float]:
    """World position [m] of the burr body's origin at height 0: the medium shaft's axis at
    the top of the base plate (the burr sits at +x of it in the body frame)."""
    bx, by, bz = BASE_POS_M
    return (bx + SHAFT_X_M["medium"], by, bz + PLATE_THICKNESS_M)


def _burr(protrusion_m: float) -> str:
    """The burr's mocap body (at mid height of the straight shaft until staging places it)."""
    x0, y0, z0 = burr_home_pos_m()
    centre = SHAFT_RADIUS_M + protrusion_m - BURR_RADIAL_M / 2
    z = (SHAFT_HEIGHT_M - SHAFT_CHAMFER_M) / 2
    return (
        f'<body name="{BURR_BODY}" mocap="true" pos="{vec((x0, y0, z0 + z))}">'
        f'<geom name="burr" class="world_static" type="box" {_TIGHT} '
        f'size="{vec((BURR_RADIAL_M / 2, BURR_HALF_WIDTH_M, BURR_HALF_HEIGHT_M))}" pos="{centre:.9g} 0 0" '
        'rgba="0.85 0.2 0.2 1"/></body>'
    )


def gear_task(part_mass_kg: float, burr_protrusion_m: float | None = None) -> TaskModel:
    """The GearMesh scene with the medium gear of mass ``part_mass_kg`` as the part.

    ``burr_protrusion_m`` (the stall disturbance only) adds the burr: a mocap body whose
    box protrudes that far [m] radially from the medium shaft's surface into the bore's
    0.2 mm radial clearance; staging places it at its seeded height and azimuth.
    """
    bx, by, bz = BASE_POS_M
    neighbours = "".join(
        f'<geom name="{n}_gear" class="world_static" type="cylinder" '
        f'size="{NEIGHBOUR_RADIUS_M[n]} {NEIGHBOUR_HEIGHT_M / 2}" '
        f'pos="{SHAFT_X_M[n]} 0 {PLATE_THICKNESS_M + NEIGHBOUR_HEIGHT_M / 2}" rgba="0.3 0.5 0.8 1"/>'
        for n in ("small", "large")
    )
    fixtures = (
        f'<body name="gear_base" pos="{bx} {by} {bz}">'
        f'<geom name="base_plate" class="support" type="box" size="0.07 0.04 {PLATE_THICKNESS_M / 2}" '
        f'pos="0 0 {PLATE_THICKNESS_M / 2}" rgba="0.35 0.35 0.4 1"/>'
        + _shaft("small", SHAFT_X_M["small"])
        + _shaft("medium", SHAFT_X_M["medium"])
        + _shaft("large", SHAFT_X_M["large"])
        + neighbours
        + f'<site name="target" pos="{SHAFT_X_M["medium"]} 0 {PLATE_THICKNESS_M}" size="0.003"/>'
        "</body>"
    )
    if burr_protrusion_m is not None:
        fixtures += _burr(burr_protrusion_m)
    asset = frustum_mesh("shaft_tip", SHAFT_RADIUS_M, SHAFT_RADIUS_M - SHAFT_CHAMFER_M, SHAFT_CHAMFER_M)
    return TaskModel(
        name="gear",
        asset_xml=asset,
        fixtures_xml=fixtures,
        part_xml=_gear_part(part_mass_kg),
        part_height_m=GEAR_HEIGHT_M,
        grip_height_m=GEAR_HEIGHT_M / 2,
        grip_width_m=2 * HUB_RADIUS_M,
        seat_tolerance_m=0.0006,
        upright_tolerance_rad=math.radians(3.0),
        lateral_tolerance_m=0.001,
        handoff_clearance_m=0.008,
        entrance_height_m=SHAFT_HEIGHT_M,
        pick_xy_m=(0.42, -0.18),
    )
