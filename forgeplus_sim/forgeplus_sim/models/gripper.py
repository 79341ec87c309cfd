"""What every gripper model provides to the scene and the world."""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["GripperModel", "COLLISION_DEFAULTS_XML"]

# Collision bits shared by every model (contype / conaffinity):
#   1 static world (fixtures, rack), 2 arm links, 4 gripper, 8 parts, 16 supports (the
#   table, the gear's base plate), 64 a part's walls that skip the supports, 128 a
#   part's footprint that touches the supports alone. The gear's bore boxes also skip the
#   gripper, which grips a round hub (gear_task.py) that only the gripper touches.
# The arm and the gripper never collide with themselves or each other; parts hit all.
COLLISION_DEFAULTS_XML = """
<default class="world_static"><geom contype="1" conaffinity="14" condim="3" friction="0.8 0.005 0.0001"/></default>
<default class="arm"><geom contype="2" conaffinity="9" condim="3" group="1" rgba="0.92 0.92 0.95 1"/></default>
<default class="gripper"><geom contype="4" conaffinity="9" condim="3" group="1" rgba="0.25 0.25 0.28 1"/></default>
<default class="pad"><geom contype="4" conaffinity="9" condim="4" friction="1.2 0.01 0.0001" solref="0.004 1"
  solimp="0.95 0.99 0.001" group="1" rgba="0.1 0.1 0.1 1"/></default>
<default class="support"><geom contype="16" conaffinity="14" condim="3" friction="0.8 0.005 0.0001"/></default>
<default class="part"><geom contype="8" conaffinity="15" condim="4" friction="0.9 0.005 0.0001" group="2"/></default>
"""


@dataclass(frozen=True)
class GripperModel:
    """MJCF fragments and the names the world needs to drive and sense one gripper.

    The root body ``gripper_base`` is placed by the scene inside the arm's flange body,
    behind the wrist force/torque sensor site. All lengths in [m], forces in [N].
    """

    name: str
    body_xml: str  # body "gripper_base" and its children, in the flange frame
    default_xml: str  # <default> classes used by body_xml
    tendon_xml: str
    equality_xml: str
    actuator_xml: str  # exactly one actuator, named "grip"
    contact_xml: str  # <exclude> pairs etc.
    tcp_site: str  # site at the centre between the pads; z along the approach direction
    pad_sites: tuple[str, str]  # sites on the two pad contact faces (opening = distance)
    pad_geoms: tuple[str, ...]  # geoms that pinch the part
    stroke_m: float  # full opening of the jaws
    ctrl_per_grip_newton: float  # actuator ctrl per newton of pad normal force (closing)
    open_ctrl: float  # actuator ctrl that drives the jaws open
    max_grip_n: float  # datasheet grip force limit
    # joint positions [m or rad] of the fully open jaws; joints not named open at 0
    open_qpos: tuple[tuple[str, float], ...] = ()

    def grip_ctrl(self, force_n: float) -> float:
        """Actuator ctrl that squeezes with ``force_n`` per pad (clamped to the datasheet)."""
        f = min(max(force_n, 0.0), self.max_grip_n)
        return f * self.ctrl_per_grip_newton
