"""Staging flows: the fully physical table pick and the drives' safety rules."""
from __future__ import annotations

import numpy as np
import pytest

from forgeplus_sim import StagingError, World, default_config
from forgeplus_sim.staging import JointDrive, descend, stage


@pytest.mark.parametrize("task", ["gear", "bottle"])
def test_table_pick_lifts_by_friction_and_hands_off(task: str, gripper: str) -> None:
    world = World(default_config(task, gripper, flow="table_pick"))
    assert world.model.neq == 0 or not any(
        world.model.eq_obj1id[i] == world.part_body_id or world.model.eq_obj2id[i] == world.part_body_id
        for i in range(world.model.neq)
    ), "nothing may attach the part"
    result = stage(world, 0)
    assert world.part_held()
    assert result.grip_pos_error_m < 0.002
    assert np.degrees(result.grip_angle_error_rad) < 2.0
    tcp = world.truth().tcp_pos_m
    assert np.linalg.norm(tcp[:2] - result.handoff_tcp_pos_m[:2]) < 0.002
    # the part hangs above its entrance, not resting anywhere
    assert world.last_contact.final_env_normal_n == 0.0


def test_pinned_flow_starts_at_the_seat_window() -> None:
    world = World(default_config("gear"))
    result = stage(world, 1)
    part = world.truth().part_pos_m
    target = world.truth().target_pos_m
    assert np.linalg.norm(part[:2] - target[:2]) <= world.config.handoff_xy_noise_m + 0.0005
    gap = part[2] - (target[2] + world.task.entrance_height_m)
    assert 0.004 < gap < 0.012
    assert result.grip_pos_error_m < 0.001


def test_drives_refuse_to_engage_in_contact() -> None:
    world = World(default_config("gear"))
    result = stage(world, 0)
    drive = JointDrive(world, q_ref=result.drive_q_ref)
    drive.engage()  # free space: fine
    descend(drive, depth_m=0.02, duration_s=0.4, stop_contact_n=1.0)  # onto the shaft tip
    assert world.last_contact.tool_env_normal_n > 0.5
    with pytest.raises(StagingError, match="refuse to engage"):
        drive.engage()


def test_a_paced_move_is_timed_by_its_length_and_stays_under_the_joint_speed_limits() -> None:
    """A paced drive (the regrasp's) times a move by how far it goes: a short one takes its
    floor instead of the fixed duration and its hold ends on convergence, no joint's
    reference outruns its share of the Panda's published limit, and it still arrives; the
    unpaced drive keeps the fixed duration."""
    from forgeplus_sim.staging import PANDA_JOINT_SPEED_LIMIT_RAD_S, Pace, _move, _settle

    ticks = {}
    for pace in (None, Pace()):
        world = World(default_config("gear"))
        result = stage(world, 0)
        drive = JointDrive(world, q_ref=result.drive_q_ref.copy(), pace=pace)
        pos, rot = world.tcp_pose()
        speeds: list[np.ndarray] = []
        last = drive.q_ref.copy()

        def on_tick(k: int, n: int) -> None:
            nonlocal last
            speeds.append(np.abs(drive.q_ref - last) / world.config.ctrl_dt_s)
            last = drive.q_ref.copy()

        ticks[pace is None] = _move(drive, pos + np.array([0.0, 0.0, 0.03]), rot, 0.8, settle_s=0.2, on_tick=on_tick)
        assert np.all(np.max(speeds, axis=0) <= Pace().joint_speed_share * PANDA_JOINT_SPEED_LIMIT_RAD_S + 1e-9)
        assert np.linalg.norm(world.tcp_pose()[0] - (pos + np.array([0.0, 0.0, 0.03]))) < 0.001
        if pace is not None:  # the hold has converged: a settle ends at once
            assert _settle(drive, world.arm_q(), 0.2) < round(0.2 / world.config.ctrl_dt_s)
    n_fixed = round(0.8 / (1 / 120)) + round(0.2 / (1 / 120))
    assert ticks[True] == n_fixed
    assert round(Pace().min_move_s * 120) < ticks[False] < n_fixed - 12
