"""Configuration errors name the valid choices; timesteps must agree with the model."""
from __future__ import annotations

import pytest

from forgeplus_sim import ConfigError, UnknownNameError, World, WorldConfig, default_config
from forgeplus_sim.registry import world_xml


def test_unknown_task_lists_tasks() -> None:
    with pytest.raises(UnknownNameError, match=r"unknown task .peg.; valid choices: gear, bottle"):
        default_config("peg")


def test_unknown_gripper_lists_grippers() -> None:
    with pytest.raises(UnknownNameError, match=r"unknown gripper 'ur_hand'.*franka_hand, robotiq_2f140"):
        default_config("gear", "ur_hand")


def test_unknown_class_lists_classes() -> None:
    with pytest.raises(UnknownNameError, match=r"abs_gear, glass_bottle, robust_bottle, steel_gear"):
        default_config("gear", "franka_hand", "glass_gear")


def test_class_of_other_task_lists_the_task_classes() -> None:
    with pytest.raises(UnknownNameError, match=r"for task 'gear'.*abs_gear, steel_gear"):
        default_config("gear", "franka_hand", "glass_bottle")


def test_unknown_flow_and_disturbance() -> None:
    with pytest.raises(UnknownNameError, match=r"pinned, table_pick"):
        default_config("gear", flow="teleport")
    with pytest.raises(UnknownNameError, match=r"for task 'bottle'.*none, aim_error"):
        default_config("bottle", disturbance="slip")


def test_timestep_mismatch_is_an_error() -> None:
    cfg = default_config("gear")
    xml = world_xml(cfg).replace(f'timestep="{cfg.physics_dt_s:.12g}"', 'timestep="0.002"')
    with pytest.raises(ConfigError, match=r"disagrees with the model timestep 0.002"):
        World(cfg, model_xml=xml)


def test_ctrl_period_must_be_whole_substeps() -> None:
    with pytest.raises(ConfigError, match="whole multiple"):
        WorldConfig(task="gear", gripper="franka_hand", object_class="abs_gear", ctrl_dt_s=0.0085)


def test_config_is_immutable_and_validated_on_copy() -> None:
    cfg = default_config("gear")
    with pytest.raises(AttributeError, match="cannot assign to field 'task'"):
        cfg.task = "bottle"  # type: ignore[misc]
    with pytest.raises(ConfigError, match=r"grip_force_n must be in \(0, 140\] N, got -1.0"):
        cfg.with_(grip_force_n=-1.0)
    assert cfg.substeps == 8
