"""Compose the MJCF of one scene: Panda arm + gripper + task fixtures + free part.

The physics options are the ones measured to hold 0.4 mm clearances and friction grips
on MuJoCo 4.0 when this world was built: Newton solver, elliptic cone with impratio 10, noslip
iterations for zero grip creep, 1/960 s timestep (8 substeps per 120 Hz control tick).
"""
from __future__ import annotations

from .models.gripper import COLLISION_DEFAULTS_XML, GripperModel
from .models.panda import arm_actuator_xml, arm_body_xml
from .models.task import TaskModel

__all__ = ["MODEL_TIMESTEP_S", "FT_SITE", "scene_xml"]

MODEL_TIMESTEP_S = 1.0 / 960.0
FT_SITE = "ft_site"


def scene_xml(task: TaskModel, gripper: GripperModel, timestep_s: float = MODEL_TIMESTEP_S) -> str:
    """Full MJCF text of the scene (one model per task x gripper x object class)."""
    tool = (
        # The wrist F/T sensor: a body between flange and gripper whose site carries the
        # force and torque sensors (the interaction between this body and the flange).
        f'<body name="ft_sensor"><site name="{FT_SITE}" size="0.004"/>'
        '<inertial pos="0 0 0.005" mass="0.05" diaginertia="1e-5 1e-5 1e-5"/>'
        f"{gripper.body_xml}</body>"
    )
    return f"""<mujoco model="forgeplus_{task.name}_{gripper.name}">
  <compiler angle="radian" autolimits="true" balanceinertia="true"/>
  <option timestep="{timestep_s:.12g}" solver="Newton" cone="elliptic" impratio="10"
          noslip_iterations="3" integrator="implicitfast" iterations="50" ls_iterations="20"/>
  <size memory="64M"/>
  <default>
    {COLLISION_DEFAULTS_XML}
    {gripper.default_xml}
  </default>
  <asset>{task.asset_xml}</asset>
  <worldbody>
    <light pos="0.5 0 1.5" dir="0 0 -1"/>
    <geom name="table" class="support" type="plane" size="1.5 1.5 0.05" rgba="0.8 0.78 0.74 1"/>
    {arm_body_xml(tool)}
    {task.fixtures_xml}
    {task.part_xml}
  </worldbody>
  <tendon>{gripper.tendon_xml}</tendon>
  <equality>{gripper.equality_xml}</equality>
  <contact>{gripper.contact_xml}</contact>
  <actuator>
    {arm_actuator_xml()}
    {gripper.actuator_xml}
  </actuator>
  <sensor>
    <force name="ft_force" site="{FT_SITE}"/>
    <torque name="ft_torque" site="{FT_SITE}"/>
  </sensor>
</mujoco>
"""
