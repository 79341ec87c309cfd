"""Seeded disturbances: the in-grip slip (a displacement by default, the labelled
hand-set tilt on request, in the carry or during the skill) and the bottle's rim wedge."""
from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from forgeplus_llm import SignalHistory, SignatureEncoder
from forgeplus_sim import SLIP_DURING, SLIP_MODES, UnknownNameError, World, default_config, quat_tilt_rad
from forgeplus_sim.disturbances import ArmedSlip, apply_slip, grip_tilt_rad
from forgeplus_sim.kinematics import rotation_error
from forgeplus_sim.staging import JointDrive, descend, stage
from forgeplus_sim.world import Observation

EPISODES = 32
HAND_SET_EPISODES = 8


def _observed_grip_tilt_deg(obs: Observation) -> float:
    """The observed grip tilt as the control code computes it (episode._grip_tilt_deg)."""
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, obs.ee_quat)
    c = abs(float(np.dot(rot.reshape(3, 3)[:, 2], obs.part_up)))
    return math.degrees(math.acos(min(1.0, c)))


def test_the_default_slip_is_a_displacement_and_sets_no_rotation(gripper: str) -> None:
    world = World(default_config("gear", gripper))  # staged clean; the slip applied by hand here
    result = stage(world, 0)
    drive = JointDrive(world, q_ref=result.drive_q_ref)
    mujoco.mj_forward(world.model, world.data)  # the kinematics of the current state
    before = world.truth()
    event = apply_slip(world, np.random.default_rng(0))
    after = world.truth()
    assert event.mode == "displacement" and event.hand_set_tilt_rad is None
    # the part's frame relative to the fingers is the one before; it moved slip_m out of the palm
    assert np.allclose(after.part_in_tcp_rot, before.part_in_tcp_rot, rtol=0.0, atol=1e-12)  # up to rounding
    shift = after.part_in_tcp_pos_m - before.part_in_tcp_pos_m
    assert shift == pytest.approx([0.0, 0.0, 0.005], abs=1e-9)
    assert event.tilt_rad == pytest.approx(grip_tilt_rad(world))
    assert event.tilt_before_rad == pytest.approx(event.tilt_rad, abs=1e-6)
    drive.tick()  # the first tick: the pads' physics alone
    turned = float(np.linalg.norm(rotation_error(before.part_in_tcp_rot, world.truth().part_in_tcp_rot)))
    assert math.degrees(turned) < 0.05
    assert world.part_held()


def test_the_default_slip_mid_carry_leaves_the_displacement_and_no_tilt(gripper: str) -> None:
    world = World(default_config("gear", gripper, disturbance="slip"))
    result = stage(world, 3)
    assert result.slip is not None and result.slip.mode == "displacement" and result.slip.during == "carry"
    assert result.armed_slip is None
    assert result.slip.time_s < result.observation.time_s  # struck before the hand-off
    assert math.degrees(result.slip.tilt_rad) < 0.5  # measured, not drawn
    axial = world.truth().part_in_tcp_pos_m[2] - world.task.grip_height_m
    assert 0.004 < axial < 0.006  # friction keeps the displacement (measured: 5.0 / 5.1 mm)
    assert math.degrees(grip_tilt_rad(world)) < 0.5  # measured: under 0.03 deg
    assert world.part_held()


@pytest.mark.parametrize("flow", ["pinned", "table_pick"])
def test_the_hand_set_tilt_is_labelled_and_held(gripper: str, flow: str) -> None:
    world = World(default_config("gear", gripper, flow=flow, disturbance="slip", slip_mode="hand_set_tilt"))
    lo, hi = world.config.slip_tilt_range_rad
    for seed in range(HAND_SET_EPISODES):
        result = stage(world, seed)
        slip = result.slip
        assert slip is not None and slip.mode == "hand_set_tilt" and slip.hand_set_tilt_rad is not None
        assert lo <= abs(slip.hand_set_tilt_rad) <= hi
        assert slip.tilt_rad == pytest.approx(abs(slip.hand_set_tilt_rad), abs=math.radians(0.3))
        drive = JointDrive(world, q_ref=result.drive_q_ref)
        for _ in range(30):
            drive.tick()
        assert 7.0 <= math.degrees(grip_tilt_rad(world)) <= 10.0
        assert world.part_held()


@pytest.mark.parametrize("field, valid", [("slip_mode", SLIP_MODES), ("slip_during", SLIP_DURING)])
def test_unknown_slip_options_name_the_valid_choices(field: str, valid: tuple[str, ...]) -> None:
    with pytest.raises(UnknownNameError) as err:
        default_config("gear", disturbance="slip", **{field: "sideways"})
    assert all(name in str(err.value) for name in valid) and "sideways" in str(err.value)


def test_slip_during_the_skill_is_applied_by_the_world_and_seen_as_a_tilt_jump() -> None:
    world = World(default_config("gear", "franka_hand", disturbance="slip", slip_mode="hand_set_tilt", slip_during="skill"))
    result = stage(world, 4)
    armed = result.armed_slip
    assert result.slip is None and armed is not None and armed.event is None  # nothing in the carry
    assert armed in world.tick_observers and 1 <= armed.at_tick <= 120
    assert math.degrees(grip_tilt_rad(world)) < 0.5
    # the "skill": anything that ticks the world (here the drives hold the hand-off pose)
    drive = JointDrive(world, q_ref=result.drive_q_ref)
    forces, heights, tilts = [], [], []
    for _ in range(armed.at_tick + 10):
        obs = drive.tick()
        forces.append(obs.ft_force_n)
        heights.append(obs.part_pos_m[2] - obs.target_pos_m[2])
        tilts.append(_observed_grip_tilt_deg(obs))
    assert armed.event is not None and armed.event.during == "skill" and armed.event.mode == "hand_set_tilt"
    assert armed.event.time_s > result.observation.time_s  # after the hand-off
    jumps = np.abs(np.diff(tilts))
    assert int(np.argmax(jumps)) + 1 == armed.at_tick - 1  # the jump shows in the tick the slip struck
    signature = SignatureEncoder().encode(SignalHistory(np.array(forces), np.array(heights), np.array(tilts)))
    assert signature.slip_events == 1
    assert world.part_held()
    # a second staging drops the old slip and arms a new one
    again = stage(world, 4)
    assert sum(isinstance(o, ArmedSlip) for o in world.tick_observers) == 1 and again.armed_slip is not armed


def test_a_reset_disarms_a_pending_skill_slip() -> None:
    world = World(default_config("gear", "franka_hand", disturbance="slip", slip_during="skill"))
    armed = stage(world, 1).armed_slip
    assert armed is not None
    world.reset(2)
    world.step_drive(world.arm_q())
    assert armed.disarmed and armed.event is None


def test_slip_is_reproducible() -> None:
    a = stage(World(default_config("gear", disturbance="slip")), 5)
    b = stage(World(default_config("gear", disturbance="slip")), 5)
    assert a.slip == b.slip
    assert np.array_equal(a.observation.part_pos_m, b.observation.part_pos_m)


def test_no_slip_without_the_disturbance() -> None:
    world = World(default_config("gear"))
    result = stage(world, 0)
    assert result.slip is None and result.armed_slip is None
    assert np.degrees(quat_tilt_rad(world.truth().part_up)) < 1.0


def test_aim_error_lands_the_bottle_on_the_rim(gripper: str) -> None:
    world = World(default_config("bottle", gripper, disturbance="aim_error"))
    rim = 0
    for seed in range(EPISODES):
        result = stage(world, seed)
        assert 0.016 <= float(np.linalg.norm(result.aim_error_m)) <= 0.026
        drive = JointDrive(world, q_ref=result.drive_q_ref)
        descend(drive, depth_m=0.12, duration_s=2.0, stop_contact_n=2.0)
        touching = world.last_contact.touching
        bottom_z = world.truth().part_pos_m[2]
        rim += "rack" in touching and bottom_z > 0.02
    assert rim >= 0.9 * EPISODES
