"""``render``: one recorded episode as a video, from its bag alone, with a HUD.

    .venv/bin/python -m forgeplus_eval.render results/quick/<cell>/ep_0001_seed0 --out episode.mp4
    .venv/bin/python -m forgeplus_eval.render BAG --out preview.mp4 --width 320 --height 240 --max-frames 90

The bag (a folder with ``metadata.yaml``, :mod:`.recording`) is read with ``rosbags``; the
world the episode ran in (task x gripper x object class, from the ``started`` event) is
rebuilt, and every frame sets the arm's joints (``/forgeplus/joint_states``) and the part's
free joint (``/forgeplus/part_pose``) and renders offscreen (``MUJOCO_GL=egl`` unless set).
Finger joints are not recorded: the jaws are drawn open, or closed at the task's grip width,
from the command's ``grip_closed``. Frames are taken at ``--fps`` of sim time (``--every N``:
every N-th tick instead; ``--max-frames``: at most that many, evenly spread, the video then
faster than sim time) and the last frame is held ``--hold-s`` with the outcome.

The HUD: the phase, LEARNED (green) or SCRIPTED (orange: staging, scripted primitives,
await_decision, the expert), the raw phase and the attempt; a gauge of the tick's contact
force on the part (``peak_env_normal_n``, what breakage is judged on) against F_max (white
marker) and the evaluator's hidden F_break (pink, red once the peak exceeded it), the peak
so far a small triangle above; the latest recovery decision (failure, action, backend,
signature token) from its tick on; the episode's label; the outcome at the end.
Writes H.264 MP4 (yuv420p) and, beside it, the same name with ``.json``: the options, the
label, the decisions, the outcome and every frame's tick and contact force.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

# mujoco picks its GL backend when first imported: offscreen EGL unless the caller chose one.
# ``python -m`` imports the package, and mujoco with it, before this module: __main__ then
# starts again with the variable set.
_GL_CHOSEN_TOO_LATE = "MUJOCO_GL" not in os.environ and "mujoco" in sys.modules
os.environ.setdefault("MUJOCO_GL", "egl")
import av  # noqa: E402
import mujoco  # noqa: E402

from forgeplus_sim import ForgeplusError, World, default_config  # noqa: E402

from .episode_bag import Episode, EpisodeLabel, RenderError, Timeline, frame_indices, read_episode  # noqa: E402
from .hud import draw_hud, gauge_scale_n, hud_state  # noqa: E402

__all__ = ["RenderOptions", "RenderResult", "finger_qpos", "main", "render_bag"]

# the driving joint first (its range spans closed..open); the sign of each joint's value
_FINGERS: dict[str, tuple[tuple[str, float], ...]] = {
    "franka_hand": (("finger_left", 1.0), ("finger_right", 1.0)),
    "robotiq_2f140": (("rq_outer_knuckle_l", 1.0), ("rq_outer_knuckle_r", 1.0), ("rq_inner_knuckle_l", 1.0),
                      ("rq_inner_knuckle_r", 1.0), ("rq_inner_finger_l", -1.0), ("rq_inner_finger_r", -1.0)),
}


# ---- values --------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class RenderOptions:
    """Frame size [px] (even: yuv420p), playback rate [frames/s], which ticks, the camera."""

    width: int = 640
    height: int = 480
    fps: float = 30.0
    every: int | None = None  # every N-th tick instead of --fps of sim time
    max_frames: int | None = None
    hold_s: float = 1.0  # the last frame (with the outcome) held this long
    shadows: bool = False  # about 6x slower on a software renderer
    azimuth_deg: float = 200.0
    elevation_deg: float = -18.0
    distance_m: float | None = None  # None: from the part's height (0.5 m for the gear, 1.16 m for the bottle)

    def __post_init__(self) -> None:
        if self.width < 16 or self.height < 16 or self.width % 2 or self.height % 2:
            raise RenderError(f"width and height must be even and at least 16 px (yuv420p), got {self.width}x{self.height}")
        if not self.fps > 0 or not self.hold_s >= 0 or not (self.distance_m is None or self.distance_m > 0):
            raise RenderError(f"fps and distance_m must be positive, hold_s not negative; got fps {self.fps}, "
                              f"hold_s {self.hold_s}, distance_m {self.distance_m}")
        if (self.every is not None and self.every < 1) or (self.max_frames is not None and self.max_frames < 1):
            raise RenderError(f"every and max_frames must be at least 1, got {self.every} and {self.max_frames}")


@dataclass(frozen=True)
class RenderResult:
    """What was written."""

    path: Path
    frames: int
    seconds: float  # of video
    frame_ticks: tuple[int, ...]  # the tick of every frame, held ones included


# ---- the scene -------------------------------------------------------------------------
def _opening_m(model: mujoco.MjModel, data: mujoco.MjData, sites: tuple[int, int]) -> float:
    mujoco.mj_kinematics(model, data)
    return float(np.linalg.norm(data.site_xpos[sites[0]] - data.site_xpos[sites[1]]))


def finger_qpos(world: World, opening_m: float | None) -> list[tuple[int, float]]:
    """(qpos address, value) of the finger joints: open (``None``), or the pads ``opening_m``
    apart (bisection on the driving joint; the others follow it, the linkage kept parallel)."""
    joints = _FINGERS.get(world.gripper.name)
    if joints is None:
        raise RenderError(f"no finger poses for gripper {world.gripper.name!r}; known: {', '.join(_FINGERS)}")
    m = world.model
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name) for name, _ in joints]
    adr = [int(m.jnt_qposadr[j]) for j in ids]
    lo, hi = (float(v) for v in m.jnt_range[ids[0]])

    def at(value: float) -> list[tuple[int, float]]:
        return [(a, sign * value) for a, (_, sign) in zip(adr, joints)]

    if opening_m is None:
        return at(hi)
    data = mujoco.MjData(m)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        for a, v in at(mid):
            data.qpos[a] = v
        lo, hi = (mid, hi) if _opening_m(m, data, world.pad_site_ids) < opening_m else (lo, mid)
    return at(0.5 * (lo + hi))


class _Scene:
    """The episode's world, posed from the recording and rendered offscreen."""

    def __init__(self, label: EpisodeLabel, o: RenderOptions) -> None:
        config = default_config(label.task, label.gripper, label.object_class, flow=label.flow,
                                disturbance=label.disturbance)
        if _GL_CHOSEN_TOO_LATE:
            raise RenderError("mujoco was imported before MUJOCO_GL was set: set MUJOCO_GL=egl in the environment "
                              "(or run python -m forgeplus_eval.render)")
        self.world = w = World(config)
        w.reset(0)
        vis = w.model.vis.global_
        vis.offwidth, vis.offheight = max(vis.offwidth, o.width), max(vis.offheight, o.height)
        self.renderer = mujoco.Renderer(w.model, o.height, o.width)
        for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
            self.renderer.scene.flags[flag] = o.shadows
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        part_h = w.task.part_height_m
        distance = o.distance_m if o.distance_m is not None else 0.44 + 2.4 * part_h
        az = math.radians(o.azimuth_deg)  # aimed beside the target: the target left of centre, the card right
        right = np.array([math.sin(az), -math.cos(az), 0.0])
        up = np.array([0.0, 0.0, 0.018 + 0.5 * part_h])  # the middle of the part, seated
        self.camera.lookat[:] = w.data.site_xpos[w.target_site_id] + up + 0.15 * distance * right
        self.camera.azimuth, self.camera.elevation, self.camera.distance = o.azimuth_deg, o.elevation_deg, distance
        self.fingers = {False: finger_qpos(w, None), True: finger_qpos(w, w.task.grip_width_m)}

    def frame(self, t: Timeline, i: int) -> np.ndarray:
        w = self.world
        w.data.qpos[w.arm_qpos_adr] = t.arm_q_rad[i]
        w.set_part_pose(t.part_pos_m[i], t.part_quat_wxyz[i])
        for adr, value in self.fingers[bool(t.grip_closed[i])]:
            w.data.qpos[adr] = value
        w.data.qvel[:] = 0.0
        mujoco.mj_forward(w.model, w.data)
        self.renderer.update_scene(w.data, self.camera)
        return np.asarray(self.renderer.render(), dtype=np.uint8)

    def close(self) -> None:
        self.renderer.close()


@contextmanager
def _video(path: Path, o: RenderOptions) -> Iterator[Any]:
    """An H.264 stream (yuv420p) in an MP4 at ``path``; yields ``write(frame)``."""
    container = av.open(str(path), mode="w", format="mp4")
    try:
        stream = container.add_stream("libx264", rate=Fraction(o.fps).limit_denominator(1001))
        stream.width, stream.height, stream.pix_fmt = o.width, o.height, "yuv420p"
        stream.options = {"crf": "20", "preset": "veryfast"}

        def write(frame: np.ndarray) -> None:
            for packet in stream.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")):
                container.mux(packet)

        yield write
        for packet in stream.encode():
            container.mux(packet)
    finally:
        container.close()


def render_bag(bag: Path, out: Path, options: RenderOptions | None = None) -> RenderResult:
    """Render ``bag`` to ``out`` (MP4) and write ``out`` with suffix ``.json`` beside it. A
    failed render leaves neither behind."""
    o = options if options is not None else RenderOptions()
    bag, out = Path(bag), Path(out)
    episode = read_episode(bag)
    t = episode.timeline
    picked = frame_indices(t.time_s, o.fps, every=o.every, max_frames=o.max_frames)
    shown = len(picked)
    picked += [picked[-1]] * round(o.hold_s * o.fps)
    scale = gauge_scale_n(episode)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(out.name + ".partial")
    scene = _Scene(episode.label, o)
    try:
        with _video(partial, o) as write:
            for i in picked[:shown]:
                frame = draw_hud(scene.frame(t, i), hud_state(episode, i, scale, final=i == len(t.time_s) - 1))
                write(frame)
            for _ in picked[shown:]:  # the last frame, held
                write(frame)
        os.replace(partial, out)
    finally:
        scene.close()
        partial.unlink(missing_ok=True)
    result = RenderResult(path=out, frames=len(picked), seconds=len(picked) / o.fps,
                          frame_ticks=tuple(int(t.tick[i]) for i in picked))
    _write_sidecar(out.with_suffix(".json"), bag, o, episode, result, picked)
    return result


def _write_sidecar(path: Path, bag: Path, o: RenderOptions, e: Episode, r: RenderResult, picked: list[int]) -> None:
    body = {"bag": str(bag), "video": str(r.path), "options": asdict(o), "frames": r.frames, "seconds": r.seconds,
            "label": asdict(e.label), "outcome": e.outcome, "f_break_n": e.f_break_n,
            "decisions": [asdict(d) for d in e.decisions], "frame_ticks": list(r.frame_ticks),
            "frame_contact_n": [float(e.timeline.contact_n[i]) for i in picked]}
    partial = path.with_name(path.name + ".partial")
    partial.write_text(json.dumps(body, indent=1) + "\n")
    os.replace(partial, path)


# ---- command line ------------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m forgeplus_eval.render", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    d = RenderOptions()
    p.add_argument("bag", type=Path, help="an episode bag folder (metadata.yaml + .mcap)")
    p.add_argument("--out", type=Path, required=True, help="the MP4 to write (and its .json beside it)")
    p.add_argument("--width", type=int, default=d.width)
    p.add_argument("--height", type=int, default=d.height)
    p.add_argument("--fps", type=float, default=d.fps, help="frames per second of sim time, and of playback")
    p.add_argument("--every", type=int, default=None, help="every N-th tick instead (120 ticks/s)")
    p.add_argument("--max-frames", type=int, default=None, help="at most this many, evenly spread (then the held ones)")
    p.add_argument("--hold-s", type=float, default=d.hold_s, help="hold the last frame (the outcome) this long")
    p.add_argument("--shadows", action="store_true", help="render shadows and reflections (slow in software)")
    p.add_argument("--azimuth", type=float, default=d.azimuth_deg, help="camera azimuth [deg]")
    p.add_argument("--elevation", type=float, default=d.elevation_deg, help="camera elevation [deg]")
    p.add_argument("--distance", type=float, default=d.distance_m,
                   help="camera distance to the target [m] (default: from the part's size)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        options = RenderOptions(width=args.width, height=args.height, fps=args.fps, every=args.every,
                                max_frames=args.max_frames, hold_s=args.hold_s, shadows=args.shadows,
                                azimuth_deg=args.azimuth, elevation_deg=args.elevation, distance_m=args.distance)
        r = render_bag(args.bag, args.out, options)
    except ForgeplusError as err:  # RenderError, and the world's own (an unknown class in the bag)
        print(f"render: {err}", file=sys.stderr)
        return 2
    print(f"rendered {r.frames} frames ({r.seconds:.2f} s at {options.fps:g} fps, {options.width}x{options.height}) "
          f"of {args.bag} -> {r.path}")
    return 0


if __name__ == "__main__":
    if _GL_CHOSEN_TOO_LATE:  # the same command again, MUJOCO_GL now in the environment
        os.execv(sys.executable, [sys.executable, "-m", "forgeplus_eval.render", *sys.argv[1:]])
    sys.exit(main())
