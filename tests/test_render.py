"""render: a real episode's bag (one episode on the composed graph) becomes an H.264 video
whose frame count, size and rate are what the renderer said and the episode's length at
--fps implies, whose force gauge follows the recorded contact force, whose phase badge and
decision card follow the recorded phases and decisions; the HUD alone (a pure function)
draws the gauge, the markers, the badge and the card from its state; a closed grip puts the
pads at the task's grip width; a bag that cannot be rendered is named with what it lacks."""
from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from forgeplus_eval import hud, render
from forgeplus_eval.episode_bag import Decision, RenderError, frame_indices, read_episode
from forgeplus_eval.hud import (CARD_BORDER_RGB, FILL_RGB, GAUGE_BG_RGB, LEARNED_RGB, OVER_F_MAX_RGB, SCRIPTED_RGB,
                                BROKEN_RGB, HudState)
from forgeplus_eval.recording import EpisodeRecorder, find_interface_msgs
from forgeplus_eval.render import RenderOptions
from forgeplus_sim import World, default_config

W, H, FPS, HOLD_S = 320, 240, 4.0, 0.5
DECISION = Decision(tick=10, attempt=1, failure="jam", action="wiggle_search", backend="reasoned",
                    signature="JAM peak_axial=3.4N net_insert=-2.8mm axial=flat lateral=none")


# ---- a real episode, rendered ------------------------------------------------------------
@pytest.fixture(scope="module")
def episode_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One slip episode with the supervisor on the composed graph (a recovery decision, contact)."""
    pytest.importorskip("rclpy")
    from forgeplus_bringup.config import GraphConfig
    from forgeplus_bringup.graph import Graph

    out = tmp_path_factory.mktemp("render") / "run"
    config = GraphConfig(compose=True, disturbance="slip_tilt", recovery="supervisor", k_max=2, step_cap_s=30.0,
                         out_dir=str(out))
    with Graph(config) as graph:
        result = graph.run_episode(seed=0)
    return out / result["verdict"]["bag"]


@pytest.fixture(scope="module")
def rendered(episode_bag: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The CLI run as a user runs it (MUJOCO_GL unset), its summary, sidecar and decoded frames."""
    import av

    video = tmp_path_factory.mktemp("video") / "episode.mp4"
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    out = subprocess.run([sys.executable, "-m", "forgeplus_eval.render", str(episode_bag), "--out", str(video),
                          "--width", str(W), "--height", str(H), "--fps", str(FPS), "--hold-s", str(HOLD_S)],
                         capture_output=True, text=True, timeout=300, env=env)
    assert out.returncode == 0, out.stdout + out.stderr
    with av.open(str(video)) as container:
        stream = container.streams.video[0]
        meta = {"rate": stream.average_rate, "codec": stream.codec_context.name, "pix_fmt": stream.codec_context.pix_fmt}
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    return {"stdout": out.stdout, "frames": frames, "meta": meta,
            "sidecar": json.loads(video.with_suffix(".json").read_text())}


def _bag_facts(bag: Path) -> dict[str, Any]:
    """What the bag says, read here directly: contact force per tick, times, decisions, F_break."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    force, stamps, events, private = {}, [], {}, []
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        wanted = [c for c in reader.connections if c.topic in ("/forgeplus/contact", "/forgeplus/episode_events",
                                                                "/forgeplus/evaluator/private")]
        for conn, _, raw in reader.messages(connections=wanted):
            msg: Any = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/forgeplus/contact":
                force[int(msg.tick)] = float(msg.peak_env_normal_n)
                stamps.append(msg.header.stamp.sec + msg.header.stamp.nanosec / 1e9)
            elif conn.topic == "/forgeplus/episode_events":
                events[msg.event] = json.loads(msg.detail_json)
            else:
                private.append(json.loads(msg.data))
    return {"force": force, "duration_s": max(stamps) - min(stamps),
            "decisions": [d["action"] for d in events["ended"]["result"]["decisions"]],
            "f_break_n": next(p["f_break_n"] for p in private if "f_break_n" in p and "verdict" not in p)}


def _fill_px(frame: np.ndarray, box: hud.Box) -> int:
    """The length of the bright run (the fill) from the bar's left end, on its middle row."""
    row = frame[(box.y0 + box.y1) // 2, box.x0:box.x1].astype(float)
    luma = row @ np.array([0.299, 0.587, 0.114])
    dark = np.flatnonzero(luma < 100)
    return int(dark[0]) if dark.size else box.x1 - box.x0


def _near(pixels: np.ndarray, rgb: tuple[int, int, int], tol: float = 60.0) -> np.ndarray:
    return np.linalg.norm(pixels.astype(float) - np.array(rgb, dtype=float), axis=-1) < tol


@pytest.mark.xdist_group("ros_graph")
def test_the_video_has_the_frames_the_size_and_the_rate_it_says(rendered: dict[str, Any], episode_bag: Path):
    match = re.search(rf"rendered (\d+) frames \(([\d.]+) s at {FPS:g} fps, {W}x{H}\)", rendered["stdout"])
    assert match, rendered["stdout"]
    frames, car = int(match.group(1)), rendered["sidecar"]
    assert len(rendered["frames"]) == frames == car["frames"] == len(car["frame_ticks"])
    assert float(match.group(2)) == pytest.approx(frames / FPS, abs=0.01)
    assert {f.shape for f in rendered["frames"]} == {(H, W, 3)}
    assert rendered["meta"] == {"rate": FPS, "codec": "h264", "pix_fmt": "yuv420p"}
    facts = _bag_facts(episode_bag)
    implied = math.floor(facts["duration_s"] * FPS + 1e-9) + 1  # one per 1/fps of sim time, the first tick's on
    held = round(HOLD_S * FPS)
    assert frames - held in (implied, implied + 1)  # (+1: the last tick when it falls between two)
    ticks = car["frame_ticks"]
    assert ticks[0] == min(facts["force"]) and ticks[-held - 1:] == [max(facts["force"])] * (held + 1)
    assert all(0 < b - a <= 120 / FPS + 1 for a, b in zip(ticks[:-held - 1], ticks[1:-held]))
    # every frame's force is the bag's at its tick
    assert car["frame_contact_n"] == [facts["force"][t] for t in ticks]


@pytest.mark.xdist_group("ros_graph")
def test_the_gauge_badge_and_card_follow_the_recorded_episode(rendered: dict[str, Any], episode_bag: Path):
    car, frames, facts = rendered["sidecar"], rendered["frames"], _bag_facts(episode_bag)
    forces = np.array(car["frame_contact_n"])
    low, high = int(np.argmin(forces)), int(np.argmax(forces))
    assert forces[low] == 0.0 and forces[high] > 2.0, "the episode should start free and press on the part"
    box = hud.gauge_box(W, H)
    episode = read_episode(episode_bag)
    scale = hud.gauge_scale_n(episode)
    assert episode.f_break_n == facts["f_break_n"] and scale >= facts["f_break_n"]
    expected = hud.gauge_x(float(forces[high]), scale, box) - box.x0
    assert expected > 10
    assert _fill_px(frames[low], box) <= 2
    assert abs(_fill_px(frames[high], box) - expected) <= 3
    # the phase badge: the first frame is staging (SCRIPTED), some later frame is the learned skill
    x, y = hud.badge_corner(W, H)
    assert _near(frames[0][y + 2, x + 2], SCRIPTED_RGB)
    phase = dict(zip(episode.timeline.tick.tolist(), episode.timeline.phase))
    learned = [k for k, t in enumerate(car["frame_ticks"]) if phase[t] == "learned"]
    assert learned and _near(frames[learned[len(learned) // 2]][y + 2, x + 2], LEARNED_RGB)
    # the decision card: the recorded decisions, drawn from the first one's tick on
    assert [d["action"] for d in car["decisions"]] == facts["decisions"] != []
    first = car["decisions"][0]["tick"]
    card = hud.card_box(W, H)
    border = [float(np.mean(_near(f[card.y0, card.x0 + 3:card.x1 - 3], CARD_BORDER_RGB))) for f in frames]
    before = [b for b, t in zip(border, car["frame_ticks"]) if t < first]
    after = [b for b, t in zip(border, car["frame_ticks"]) if t >= first]
    assert before and after and max(before) < 0.2 and min(after) > 0.8


# ---- the HUD alone -----------------------------------------------------------------------
def _state(**changes: Any) -> HudState:
    base: dict[str, Any] = dict(label="gear | franka_hand | abs_gear", time_s=1.0, tick=120, phase="learned", attempt=0,
                                contact_n=0.0, peak_n=0.0, f_max_n=10.0, f_break_n=28.0, scale_n=32.0)
    return HudState(**{**base, **changes})


def _gauge_colors(frame: np.ndarray) -> list[tuple[int, int, int]]:
    box = hud.gauge_box(frame.shape[1], frame.shape[0])
    return [tuple(int(v) for v in p) for p in frame[(box.y0 + box.y1) // 2, box.x0:box.x1]]


def test_the_gauge_fills_to_the_force_and_colours_the_ceilings():
    blank = np.zeros((H, W, 3), dtype=np.uint8)
    box = hud.gauge_box(W, H)
    for force, color in ((0.0, FILL_RGB), (6.0, FILL_RGB), (12.0, OVER_F_MAX_RGB), (30.0, BROKEN_RGB)):
        out = hud.draw_hud(blank, _state(contact_n=force, peak_n=force))
        row = _gauge_colors(out)
        end = hud.gauge_x(force, 32.0, box) - box.x0
        if force < 10.0:  # below the markers: the fill alone
            assert row[:end] == [color] * end
        else:  # the markers it passed drawn over it
            assert set(row[:end]) <= {color, hud.F_MAX_RGB, BROKEN_RGB} and row[:end].count(color) >= end - 6
        assert set(row[end:]) - {hud.F_MAX_RGB, hud.F_BREAK_RGB, BROKEN_RGB} == {GAUGE_BG_RGB}
    assert not blank.any(), "the frame handed in is left untouched"
    f_break_x = hud.gauge_x(28.0, 32.0, box)
    intact = hud.draw_hud(blank, _state(contact_n=5.0, peak_n=20.0))
    broken = hud.draw_hud(blank, _state(contact_n=5.0, peak_n=29.0))  # the peak went over F_break earlier
    marker = (box.y0 + box.y1) // 2, f_break_x
    assert tuple(intact[marker]) == hud.F_BREAK_RGB and tuple(broken[marker]) == BROKEN_RGB
    unknown = hud.draw_hud(blank, _state(f_break_n=math.nan))  # no draw in the bag: no marker
    assert hud.F_BREAK_RGB not in _gauge_colors(unknown)


@pytest.mark.parametrize("phase, rgb", [("learned", LEARNED_RGB), ("scripted", SCRIPTED_RGB), ("staging", SCRIPTED_RGB),
                                        ("await_decision", SCRIPTED_RGB), ("expert", SCRIPTED_RGB)])
def test_the_badge_says_learned_or_scripted(phase: str, rgb: tuple[int, int, int]):
    out = hud.draw_hud(np.zeros((H, W, 3), dtype=np.uint8), _state(phase=phase))
    x, y = hud.badge_corner(W, H)
    assert tuple(out[y + 2, x + 2]) == rgb
    assert hud.phase_kind(phase) == ("LEARNED" if phase == "learned" else "SCRIPTED")


def test_the_card_shows_a_decision_and_the_outcome_its_banner():
    blank = np.full((H, W, 3), 128, dtype=np.uint8)
    card = hud.card_box(W, H)
    plain = hud.draw_hud(blank, _state())
    shown = hud.draw_hud(blank, _state(decision=DECISION))
    top = slice(card.x0 + 3, card.x1 - 3)
    assert not _near(plain[card.y0, top], CARD_BORDER_RGB, 1).any()
    assert _near(shown[card.y0, top], CARD_BORDER_RGB, 1).all()
    assert (shown[card.y0 + 4:card.y0 + 40, card.x0 + 4:card.x1 - 4] != 128).any(axis=-1).mean() > 0.5
    done = hud.draw_hud(blank, _state(outcome="SEATED | intact", outcome_ok=True))
    failed = hud.draw_hud(blank, _state(outcome="NOT SEATED | BROKEN"))
    assert _near(done, LEARNED_RGB, 1).sum() > _near(plain, LEARNED_RGB, 1).sum() + 200
    assert _near(failed, BROKEN_RGB, 1).sum() > 200
    with pytest.raises(RenderError, match=r"\(h, w, 3\) uint8"):
        hud.draw_hud(np.zeros((H, W), dtype=np.uint8), _state())


# ---- frames, fingers, options, errors ---------------------------------------------------------
def test_frames_are_taken_at_the_rate_of_sim_time():
    times = np.arange(1, 1201) / 120.0  # ticks of 10 s
    picked = frame_indices(times, 30.0)
    assert len(picked) == math.floor((times[-1] - times[0]) * 30 + 1e-9) + 1 + 1  # the last tick added
    assert picked[0] == 0 and picked[-1] == 1199 and set(np.diff(picked[:-1])) == {4}
    assert frame_indices(times, 30.0, every=100) == [*range(0, 1200, 100), 1199]
    few = frame_indices(times, 30.0, max_frames=7)
    assert len(few) == 7 and few[0] == 0 and few[-1] == 1199 and sorted(few) == few
    assert frame_indices(np.array([]), 30.0) == []


@pytest.mark.parametrize("task", ["gear", "bottle"])
@pytest.mark.parametrize("gripper", ["franka_hand", "robotiq_2f140"])
def test_a_closed_grip_puts_the_pads_at_the_grip_width(task: str, gripper: str):
    import mujoco

    world = World(default_config(task, gripper))
    world.reset(0)
    openings = {}
    for closed in (False, True):
        for adr, value in render.finger_qpos(world, world.task.grip_width_m if closed else None):
            world.data.qpos[adr] = value
        mujoco.mj_kinematics(world.model, world.data)
        openings[closed] = world.gripper_opening_m()
    assert openings[True] == pytest.approx(world.task.grip_width_m, abs=2e-4)
    assert openings[False] > world.task.grip_width_m + 0.02


def test_options_are_checked():
    with pytest.raises(RenderError, match="even.*321x240"):
        RenderOptions(width=321, height=240)
    with pytest.raises(RenderError, match="fps"):
        RenderOptions(fps=0)
    with pytest.raises(RenderError, match="every and max_frames"):
        RenderOptions(every=0)


def test_a_bag_that_cannot_be_rendered_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    with pytest.raises(RenderError, match=f"no such bag: {re.escape(str(tmp_path / 'nope'))}"):
        render.render_bag(tmp_path / "nope", tmp_path / "x.mp4")
    assert render.main([str(tmp_path / "nope"), "--out", str(tmp_path / "x.mp4")]) == 2
    assert "no such bag" in capsys.readouterr().err
    (tmp_path / "run" / "ep_0001").mkdir(parents=True)
    (tmp_path / "run" / "ep_0001" / "metadata.yaml").write_text("")
    with pytest.raises(RenderError, match=r"not an episode bag \(no metadata.yaml\); bags under it: .*ep_0001"):
        render.render_bag(tmp_path / "run", tmp_path / "x.mp4")
    if find_interface_msgs() is None:
        pytest.skip("forgeplus_interfaces not built (./dev setup)")
    rec = EpisodeRecorder(tmp_path / "rec")
    ts = rec.typestore
    header = ts.types["std_msgs/msg/Header"](stamp=ts.types["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="")
    contact = ts.types["forgeplus_interfaces/msg/ContactReport"](
        header=header, tick=1, peak_env_normal_n=1.0, mean_env_normal_n=0.0, peak_single_env_normal_n=0.0,
        final_env_normal_n=0.0, grip_normal_n=0.0, pads_touching=0, touching=[], tool_env_normal_n=0.0)
    bag = rec.begin("ep_0001_seed0")
    rec.write_message("/forgeplus/contact", "forgeplus_interfaces/msg/ContactReport", 0, contact)
    rec.end()
    with pytest.raises(RenderError, match=r"has no /forgeplus/joint_states, /forgeplus/part_pose, .* messages "
                                          r"\(it has: /forgeplus/contact x1\)"):
        render.render_bag(bag, tmp_path / "x.mp4")
    assert not (tmp_path / "x.mp4").exists() and not list(tmp_path.glob("x.*"))
