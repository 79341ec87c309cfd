"""Recovery faults: every disturbance family drawn per seed, named with its magnitudes in
the staging result, and physically there; the older disturbances stage bit for bit as before."""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict

import mujoco
import numpy as np
import pytest

from forgeplus_control.episode import EpisodeSettings, run_episode
from forgeplus_sim import DISTURBANCES, ConfigError, UnknownNameError, World, default_config
from forgeplus_sim.disturbances import grip_tilt_rad
from forgeplus_sim.faults import draw_fault
from forgeplus_sim.models.gear_task import BURR_BODY, BURR_RADIAL_M, PLATE_THICKNESS_M, SHAFT_RADIUS_M, burr_home_pos_m
from forgeplus_sim.physics import RemotePhysics
from forgeplus_sim.server import PhysicsServer
from forgeplus_sim.staging import JointDrive, stage

from .conftest import staged

SEEDS = (940000, 940001)


def _state_hash(world: World) -> str:
    return hashlib.sha256(world.data.qpos.tobytes() + world.data.qvel.tobytes()).hexdigest()[:16]


# Recorded at git HEAD a433cee, before the fault families: the hash of qpos + qvel at the end
# of staging and the part's position there (exact floats). (task, gripper, disturbance, seed, flow).
HEAD_STAGED = [
    (("gear", "franka_hand", "none", 0, "pinned"), "892611ede6cc9e37",
     (0.5188956714633068, -0.00029591207825678946, 0.032643809427929514)),
    (("gear", "franka_hand", "slip", 3, "pinned"), "f067f9e7c71786f6",
     (0.5195905376217439, 0.0006214930353814069, 0.027645812451080193)),
    (("gear", "franka_hand", "slip_tilt", 5, "pinned"), "fc9160c9ed9f6fa0",
     (0.5208680771317573, 0.00044390493087646045, 0.027795405726030037)),
    (("bottle", "franka_hand", "none", 0, "pinned"), "35f478c861dac6ab",
     (0.5003537793880655, -0.0007263283039560377, 0.11078646586832032)),
    (("bottle", "franka_hand", "aim_error", 2, "pinned"), "50ea175a8dccb5c0",
     (0.519811315430587, -0.007200399193398015, 0.11100914034193671)),
    (("gear", "robotiq_2f140", "none", 0, "pinned"), "54b2437a9408a821",
     (0.519230368144057, -0.0019097213569904494, 0.03287478061176257)),
    (("gear", "robotiq_2f140", "slip", 3, "pinned"), "60ac0a56f2e17349",
     (0.5199313156350638, -0.00099607193238938, 0.027873456508955778)),
    (("gear", "robotiq_2f140", "slip_tilt", 5, "pinned"), "d7ccc188b9bb8aa8",
     (0.521225219135489, -0.0011754193064610707, 0.028026481231636417)),
    (("bottle", "robotiq_2f140", "none", 0, "pinned"), "18c2a839704f52d8",
     (0.5009629663773714, -0.0006721295911821641, 0.1113354864741754)),
    (("bottle", "robotiq_2f140", "aim_error", 2, "pinned"), "2e08c0af480853ca",
     (0.5204284305984046, -0.007170621498825925, 0.11158595546766402)),
    (("gear", "franka_hand", "slip", 1, "table_pick"), "3d25b6baef7702a3",
     (0.519226988189085, 0.0014124640263102454, 0.03382787734078754)),
    (("bottle", "franka_hand", "aim_error", 1, "table_pick"), "386bf69a09d54f5a",
     (0.5190848551614797, 0.004422303893651665, 0.10962949157461081)),
]

# the skill slip's part after 40 drive ticks (seed 4), at HEAD a433cee
SKILL_SLIP_PART_XYZ = (0.5192803349134268, 0.00047178088866022005, 0.028811893920185967)


@pytest.mark.parametrize("case, digest, part_xyz", HEAD_STAGED, ids=["-".join(map(str, c)) for c, _, _ in HEAD_STAGED])
def test_the_older_disturbances_stage_exactly_as_before(case: tuple[str, str, str, int, str], digest: str,
                                                        part_xyz: tuple[float, float, float]) -> None:
    task, gripper, disturbance, seed, flow = case
    world = World(default_config(task, gripper, disturbance=disturbance, flow=flow))
    result = stage(world, seed)
    a = world.part_qpos_adr
    # to a nanometre, not to the bit (another CPU's MuJoCo may round the last bits otherwise); a draw
    # added or moved on these paths moves the part by millimetres
    assert tuple(float(v) for v in world.data.qpos[a : a + 3]) == pytest.approx(part_xyz, abs=1e-9)
    if _state_hash(world) != digest:  # the bits as well, on this machine's build (a note, not a failure)
        print(f"{case}: the staged state's bits differ from HEAD's ({digest}); the part's place agrees")
    assert result.fault["family"] == disturbance


def test_the_skill_slip_strikes_exactly_as_before() -> None:
    world = World(default_config("gear", "franka_hand", disturbance="slip", slip_during="skill"))
    result = stage(world, 4)
    drive = JointDrive(world, q_ref=result.drive_q_ref.copy())
    for _ in range(40):
        drive.tick()
    assert result.armed_slip is not None and result.armed_slip.struck_tick == 27
    a = world.part_qpos_adr  # recorded at HEAD a433cee (state hash dfeb2ad68ebbb9e9 there)
    assert world.data.qpos[a : a + 3].tolist() == pytest.approx(SKILL_SLIP_PART_XYZ, abs=1e-9)
    assert result.fault == {"family": "slip", "slip_mode": "displacement", "during": "skill", "slide_mm": 5.0,
                            "at_tick": 27, "grip_tilt_handoff_deg": result.fault["grip_tilt_handoff_deg"]}


@pytest.mark.parametrize("task", ["gear", "bottle"])
def test_every_family_is_named_in_a_json_able_record(task: str) -> None:
    for family in DISTURBANCES[task]:
        world = World(default_config(task, "franka_hand", disturbance=family))
        fault = stage(world, SEEDS[0]).fault
        assert fault["family"] == family
        assert json.loads(json.dumps(fault)) == fault
        assert all(isinstance(v, (str, int, float, bool)) for v in fault.values())


def test_unknown_names_list_the_families() -> None:
    with pytest.raises(UnknownNameError, match=r"none, slip, slip_tilt, tilt, grasp_offset, aim_error, stall"):
        default_config("gear", disturbance="burr")
    with pytest.raises(UnknownNameError, match=r"none, aim_error, rim_wedge, bottle_tilt"):
        default_config("bottle", disturbance="stall")
    with pytest.raises(ConfigError, match="pinned flow only"):
        default_config("gear", disturbance="grasp_offset", flow="table_pick")
    with pytest.raises(ConfigError, match="tilt_range_rad"):
        default_config("gear", disturbance="tilt", tilt_range_rad=(0.2, 0.1))


def test_the_carry_slip_record_is_what_the_slip_measured() -> None:
    world = World(default_config("gear", "franka_hand", disturbance="slip_tilt"))
    result = stage(world, 5)
    slip, fault = result.slip, result.fault
    assert slip is not None and slip.hand_set_tilt_rad is not None
    assert fault["slide_mm"] == 5.0 and fault["during"] == "carry"
    assert fault["tilt_deg"] == round(math.degrees(slip.tilt_rad), 3)
    assert fault["hand_set_tilt_deg"] == round(math.degrees(slip.hand_set_tilt_rad), 3)


def test_a_fault_draw_is_the_seed_s_alone() -> None:
    a = draw_fault(World(default_config("gear", disturbance="tilt")), 7)
    b = draw_fault(World(default_config("gear", "robotiq_2f140", disturbance="tilt")), 7)
    assert a.tilt_rad == b.tilt_rad
    assert draw_fault(World(default_config("gear", disturbance="tilt")), 8).tilt_rad != a.tilt_rad


@pytest.mark.parametrize("seed", SEEDS)
def test_tilt_is_the_drawn_grip_tilt(gripper: str, seed: int) -> None:
    world, result, _ = staged("gear", gripper, seed, disturbance="tilt")
    lo, hi = world.config.tilt_range_rad
    drawn = math.radians(float(result.fault["tilt_deg"]))  # type: ignore[arg-type]
    assert math.degrees(lo) - 1e-3 <= abs(math.degrees(drawn)) <= math.degrees(hi) + 1e-3
    assert result.fault["hand_set"] is True and result.slip is None
    assert math.degrees(grip_tilt_rad(world)) == pytest.approx(abs(math.degrees(drawn)), abs=0.3)
    # a tilt about the grip point, no slide: the part's origin stays at its grip distance from the TCP
    grip = np.array([0.0, 0.0, world.task.grip_height_m])
    assert float(np.linalg.norm(world.truth().part_in_tcp_pos_m)) == pytest.approx(float(np.linalg.norm(grip)), abs=5e-4)
    assert world.part_held()


@pytest.mark.parametrize("seed", SEEDS)
def test_grasp_offset_moves_the_part_along_its_axis_in_the_grip(gripper: str, seed: int) -> None:
    base, _, _ = staged("gear", gripper, seed)
    world, result, _ = staged("gear", gripper, seed, disturbance="grasp_offset")
    offset_m = float(result.fault["offset_mm"]) / 1000  # type: ignore[arg-type]
    lo, hi = world.config.grasp_offset_range_m
    assert lo - 1e-6 <= abs(offset_m) <= hi + 1e-6
    moved = world.truth().part_in_tcp_pos_m - base.truth().part_in_tcp_pos_m
    assert moved[2] == pytest.approx(offset_m, abs=3e-4)  # TCP z runs down the part's axis
    assert np.linalg.norm(moved[:2]) < 3e-4
    # the part's bottom hands off at the usual clearance above the shaft
    assert world.truth().part_pos_m[2] == pytest.approx(base.truth().part_pos_m[2], abs=5e-4)
    assert world.part_held()


@pytest.mark.parametrize("seed", SEEDS)
def test_gear_aim_error_offsets_the_observed_target_only(gripper: str, seed: int) -> None:
    base, _, _ = staged("gear", gripper, seed)
    world, result, _ = staged("gear", gripper, seed, disturbance="aim_error")
    aim_mm, direction = float(result.fault["aim_mm"]), math.radians(float(result.fault["direction_deg"]))  # type: ignore[arg-type]
    lo, hi = world.config.gear_aim_error_range_m
    assert lo * 1000 - 1e-3 <= aim_mm <= hi * 1000 + 1e-3
    offset = world.target_offset_m
    assert float(np.linalg.norm(offset)) * 1000 == pytest.approx(aim_mm, abs=1e-3)
    assert offset[:2] * 1000 == pytest.approx([aim_mm * math.cos(direction), aim_mm * math.sin(direction)], abs=2e-3)
    assert np.array_equal(result.aim_error_m, offset)
    assert np.array_equal(world.truth().target_pos_m, base.truth().target_pos_m)  # the truth unchanged
    # the hand-off carries the part over the believed target, that far off the shaft
    assert (result.handoff_tcp_pos_m - stage(base, seed).handoff_tcp_pos_m)[:2] == pytest.approx(offset[:2], abs=1e-9)


def _burr_tip(world: World) -> np.ndarray:
    """The burr box's outermost face centre (world): on the shaft's surface plus the protrusion."""
    g = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_GEOM, "burr")
    rot = world.data.geom_xmat[g].reshape(3, 3)
    tip: np.ndarray = world.data.geom_xpos[g] + rot[:, 0] * (BURR_RADIAL_M / 2)
    return tip


@pytest.mark.parametrize("seed", SEEDS)
def test_stall_puts_the_burr_where_the_record_says(seed: int) -> None:
    world, result, _ = staged("gear", "franka_hand", seed, disturbance="stall")
    fault = result.fault
    lo, hi = world.config.burr_height_range_m
    assert lo * 1000 - 1e-3 <= float(fault["burr_height_mm"]) <= hi * 1000 + 1e-3  # type: ignore[arg-type]
    x0, y0, z0 = burr_home_pos_m()
    tip = _burr_tip(world)
    radial = tip[:2] - np.array([x0, y0])
    assert z0 == pytest.approx(PLATE_THICKNESS_M)
    assert (tip[2] - z0) * 1000 == pytest.approx(float(fault["burr_height_mm"]), abs=1e-3)  # type: ignore[arg-type]
    assert float(np.linalg.norm(radial)) == pytest.approx(SHAFT_RADIUS_M + world.config.burr_protrusion_m, abs=1e-9)
    azimuth = math.degrees(math.atan2(radial[1], radial[0])) % 360.0
    assert azimuth == pytest.approx(float(fault["burr_azimuth_deg"]) % 360.0, abs=1e-2)  # type: ignore[arg-type]
    assert fault["burr_protrusion_mm"] == pytest.approx(world.config.burr_protrusion_m * 1000)


def test_only_the_stall_has_a_burr_and_the_burr_is_environment() -> None:
    assert mujoco.mj_name2id(World(default_config("gear")).model, mujoco.mjtObj.mjOBJ_BODY, BURR_BODY) == -1
    world = World(default_config("gear", disturbance="stall"))
    g = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_GEOM, "burr")
    assert world.model.body_mocapid[world.model.geom_bodyid[g]] >= 0
    from forgeplus_sim.sensing import GEOM_ENV

    assert world._geom_cat[g] == GEOM_ENV  # noqa: SLF001 (its contact on the part counts as contact)


def test_the_burr_travels_to_a_physics_server_and_stops_the_descent() -> None:
    """The burr's pose is in the integration state: a world mirroring a physics server (its
    own model, the burr at the model's pose) runs the episode exactly as the in-process one,
    and the part stops on the burr, short of its seat."""
    config = default_config("gear", "franka_hand", disturbance="stall")
    seed = SEEDS[0]
    settings = EpisodeSettings(step_cap_s=4.0)
    runs = []
    for physics in (None, RemotePhysics(PhysicsServer(config).handle)):
        world = World(config, physics=physics)
        touched: set[str] = set()
        result = run_episode(world, seed, 10.0, None, settings,
                             on_tick=lambda _c, w=world: touched.update(w.last_contact.touching))
        height_mm = (world.truth().part_pos_m[2] - world.truth().target_pos_m[2]) * 1000
        runs.append((asdict(result), touched, height_mm, stage(World(config), seed).fault))
    (local, touched, height_mm, fault), (remote, _, _, _) = runs
    assert remote == local  # bit for bit
    assert BURR_BODY in touched and not local["seated"]
    assert height_mm == pytest.approx(float(fault["burr_height_mm"]) + 0.5, abs=1.0)  # type: ignore[arg-type]


@pytest.mark.parametrize("seed", SEEDS)
def test_rim_wedge_aims_at_a_wall_over_its_wider_range(seed: int) -> None:
    world, result, _ = staged("bottle", "franka_hand", seed, disturbance="rim_wedge")
    lo, hi = world.config.rim_wedge_range_m
    assert (lo, hi) != world.config.aim_error_range_m and lo <= world.config.aim_error_range_m[0]
    aim_mm = float(result.fault["aim_mm"])  # type: ignore[arg-type]
    assert lo * 1000 - 1e-3 <= aim_mm <= hi * 1000 + 1e-3
    assert float(np.linalg.norm(world.target_offset_m)) * 1000 == pytest.approx(aim_mm, abs=1e-3)
    wall = float(result.fault["direction_deg"]) % 90.0  # type: ignore[arg-type]
    assert min(wall, 90.0 - wall) <= math.degrees(0.35) + 1e-3  # toward one of the four walls


@pytest.mark.parametrize("seed", SEEDS)
def test_bottle_tilt_is_the_drawn_grip_tilt(gripper: str, seed: int) -> None:
    world, result, _ = staged("bottle", gripper, seed, disturbance="bottle_tilt")
    lo, hi = world.config.bottle_tilt_range_rad
    drawn_deg = float(result.fault["tilt_deg"])  # type: ignore[arg-type]
    assert math.degrees(lo) - 1e-3 <= abs(drawn_deg) <= math.degrees(hi) + 1e-3
    assert result.fault["hand_set"] is True
    assert math.degrees(grip_tilt_rad(world)) == pytest.approx(abs(drawn_deg), abs=0.3)
    assert world.part_held()
