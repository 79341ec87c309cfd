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
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from fractions import Fraction
from functools import lru_cache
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
from PIL import Image, ImageDraw, ImageFont  # noqa: E402

from forgeplus_sim import ForgeplusError, World, default_config  # noqa: E402
from forgeplus_sim.models.panda import JOINT_NAMES  # noqa: E402
from forgeplus_sim.transport.names import COMMAND, CONTACT, EPISODE_EVENTS, JOINT_STATES, PART_POSE  # noqa: E402

from .errors import EvalError  # noqa: E402
from .recording import PRIVATE_TOPIC  # noqa: E402

__all__ = ["Box", "Decision", "Episode", "EpisodeLabel", "HudState", "RenderError", "RenderOptions", "RenderResult",
           "Timeline", "badge_corner", "card_box", "draw_hud", "finger_qpos", "frame_indices", "gauge_box",
           "gauge_scale_n", "gauge_x", "hud_state", "main", "phase_kind", "read_episode", "render_bag"]

REQUIRED_TOPICS = (JOINT_STATES, PART_POSE, CONTACT, COMMAND, EPISODE_EVENTS)
LEARNED_RGB, SCRIPTED_RGB = (40, 170, 70), (240, 140, 20)
FILL_RGB, OVER_F_MAX_RGB, BROKEN_RGB = (80, 170, 255), (240, 210, 0), (230, 40, 40)
GAUGE_BG_RGB, F_MAX_RGB, F_BREAK_RGB, CARD_BORDER_RGB = (40, 40, 46), (255, 255, 255), (255, 120, 200), (90, 200, 255)
# the driving joint first (its range spans closed..open); the sign of each joint's value
_FINGERS: dict[str, tuple[tuple[str, float], ...]] = {
    "franka_hand": (("finger_left", 1.0), ("finger_right", 1.0)),
    "robotiq_2f140": (("rq_outer_knuckle_l", 1.0), ("rq_outer_knuckle_r", 1.0), ("rq_inner_knuckle_l", 1.0),
                      ("rq_inner_knuckle_r", 1.0), ("rq_inner_finger_l", -1.0), ("rq_inner_finger_r", -1.0)),
}


class RenderError(EvalError):
    """A bag that cannot be rendered, or options that cannot be honoured."""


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
class EpisodeLabel:
    """Which episode: the cell (from the ``started`` event), its seed and the policy that ran."""

    task: str
    gripper: str
    object_class: str
    flow: str
    disturbance: str
    recovery: str
    seed: int
    policy: str

    def text(self) -> str:
        return (f"{self.task} | {self.gripper} | {self.object_class} | disturbance {self.disturbance} | "
                f"recovery {self.recovery} | seed {self.seed}" + (f" | {self.policy}" if self.policy else ""))


@dataclass(frozen=True)
class Decision:
    """One recovery decision, shown from ``tick`` (the tick its attempt awaited it) on."""

    tick: int
    attempt: int
    failure: str
    action: str
    backend: str  # the slow layer's backend, or the decision's source (fixed:<action>, baseline:...)
    signature: str  # the signature token the slow layer was given ("" for a fixed recovery)


@dataclass(frozen=True)
class Timeline:
    """The episode per recorded joint state (n of them); the other topics at or before each stamp."""

    time_s: np.ndarray  # (n,) sim time
    tick: np.ndarray  # (n,) the contact report's tick
    arm_q_rad: np.ndarray  # (n, 7) in JOINT_NAMES order
    part_pos_m: np.ndarray  # (n, 3) world
    part_quat_wxyz: np.ndarray  # (n, 4)
    contact_n: np.ndarray  # (n,) peak_env_normal_n of the tick
    peak_n: np.ndarray  # (n,) the peak so far, over every recorded tick
    f_max_n: np.ndarray  # (n,)
    grip_closed: np.ndarray  # (n,) bool
    attempt: np.ndarray  # (n,)
    phase: tuple[str, ...]


@dataclass(frozen=True)
class Episode:
    """What the video shows, read from one bag."""

    label: EpisodeLabel
    timeline: Timeline
    decisions: tuple[Decision, ...]
    f_break_n: float  # the evaluator's draw; nan if the bag holds none
    outcome: str
    outcome_ok: bool  # seated and intact


@dataclass(frozen=True)
class RenderResult:
    """What was written."""

    path: Path
    frames: int
    seconds: float  # of video
    frame_ticks: tuple[int, ...]  # the tick of every frame, held ones included


# ---- reading the bag -----------------------------------------------------------------
class _Decoder:
    """Deserialises with the bag's types. The sim's JointState writer aligns the empty effort
    sequence to 8 (``forgeplus_sim.transport.cdr``): 4 bytes more than ``rosbags`` accepts
    after a message, so such a type is read again without that length check."""

    def __init__(self, reader: Any) -> None:
        self.reader = reader
        self.lenient: set[str] = set()

    def __call__(self, raw: bytes, msgtype: str) -> Any:
        from rosbags.highlevel import AnyReaderError

        if msgtype not in self.lenient:
            try:
                return self.reader.deserialize(raw, msgtype)
            except AnyReaderError as err:
                if "size mismatch" not in str(err):
                    raise
                self.lenient.add(msgtype)
        store = self.reader.typestore
        msgdef = store.get_msgdef(msgtype)
        read = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
        return read(raw[4:], 0, msgdef.cls, store)[0]


@dataclass
class _Raw:
    joints: list[tuple[int, list[float]]]  # stamp [ns], positions in JOINT_NAMES order
    poses: list[tuple[int, list[float]]]  # stamp, x y z qw qx qy qz
    contacts: list[tuple[int, int, float]]  # stamp, tick, peak_env_normal_n
    commands: list[tuple[int, int, str, int, bool, float]]  # stamp, tick, phase, attempt, grip_closed, f_max_n
    events: list[tuple[str, int, int, dict[str, Any]]]  # event, tick, seed, detail
    private: list[dict[str, Any]]


def _stamp_ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def _arm_order(names: Sequence[str]) -> list[int]:
    missing = [n for n in JOINT_NAMES if n not in names]
    if missing:
        raise RenderError(f"joint_states names {list(names)} lack the arm's {missing}")
    return [list(names).index(n) for n in JOINT_NAMES]


def _add(raw: _Raw, topic: str, msg: Any, orders: dict[tuple[str, ...], list[int]]) -> None:
    if topic == JOINT_STATES:
        names = tuple(msg.name)
        order = orders.get(names) or orders.setdefault(names, _arm_order(names))
        raw.joints.append((_stamp_ns(msg), [float(msg.position[i]) for i in order]))
    elif topic == PART_POSE:
        p, q = msg.pose.position, msg.pose.orientation
        raw.poses.append((_stamp_ns(msg), [p.x, p.y, p.z, q.w, q.x, q.y, q.z]))
    elif topic == CONTACT:
        raw.contacts.append((_stamp_ns(msg), int(msg.tick), float(msg.peak_env_normal_n)))
    elif topic == COMMAND:
        raw.commands.append((_stamp_ns(msg), int(msg.tick), str(msg.phase), int(msg.attempt), bool(msg.grip_closed),
                             float(msg.f_max_n)))
    elif topic == EPISODE_EVENTS:
        raw.events.append((str(msg.event), int(msg.tick), int(msg.seed), json.loads(msg.detail_json or "{}")))
    else:
        raw.private.append(json.loads(msg.data))


def _read_raw(bag: Path) -> _Raw:
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.typesys import Stores, get_typestore

    if not bag.exists():
        raise RenderError(f"no such bag: {bag}")
    if not (bag / "metadata.yaml").is_file():
        inside = sorted(str(p.parent) for p in bag.rglob("metadata.yaml"))[:5]
        raise RenderError(f"{bag} is not an episode bag (no metadata.yaml)" +
                          (f"; bags under it: {', '.join(inside)}" if inside else ""))
    raw = _Raw([], [], [], [], [], [])
    try:
        with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            counts = {c.topic: c.msgcount for c in reader.connections}
            missing = [t for t in REQUIRED_TOPICS if not counts.get(t)]
            if missing:
                raise RenderError(f"bag {bag} has no {', '.join(missing)} messages (it has: "
                                  f"{', '.join(f'{t} x{n}' for t, n in sorted(counts.items())) or 'nothing'})")
            decode, orders = _Decoder(reader), dict[tuple[str, ...], list[int]]()
            wanted = [c for c in reader.connections if c.topic in (*REQUIRED_TOPICS, PRIVATE_TOPIC)]
            for conn, _, data in reader.messages(connections=wanted):
                _add(raw, conn.topic, decode(data, conn.msgtype), orders)
    except AnyReaderError as err:
        raise RenderError(f"bag {bag} cannot be read: {err}") from err
    return raw


def _latest(stamps: np.ndarray, at: np.ndarray) -> np.ndarray:
    """For each of ``at``, the index of the last of ``stamps`` (sorted) at or before it (else the first)."""
    return np.clip(np.searchsorted(stamps, at, side="right") - 1, 0, len(stamps) - 1)


def _timeline(raw: _Raw) -> Timeline:
    joints = sorted(raw.joints, key=lambda j: j[0])
    at = np.array([s for s, _ in joints], dtype=np.int64)
    poses, contacts, commands = (sorted(x, key=lambda r: r[0]) for x in (raw.poses, raw.contacts, raw.commands))
    pose = np.array([p for _, p in poses])[_latest(np.array([s for s, _ in poses]), at)]
    c_idx = _latest(np.array([c[0] for c in contacts]), at)
    m_idx = _latest(np.array([c[0] for c in commands]), at)
    forces = np.array([c[2] for c in contacts])
    return Timeline(
        time_s=at / 1e9, tick=np.array([contacts[i][1] for i in c_idx]), arm_q_rad=np.array([q for _, q in joints]),
        part_pos_m=pose[:, :3], part_quat_wxyz=pose[:, 3:], contact_n=forces[c_idx],
        peak_n=np.maximum.accumulate(forces)[c_idx],
        f_max_n=np.array([commands[i][5] for i in m_idx]), grip_closed=np.array([commands[i][4] for i in m_idx]),
        attempt=np.array([commands[i][3] for i in m_idx]), phase=tuple(commands[i][2] for i in m_idx))


def _decision_tick(attempt: int, commands: list[tuple[int, int, str, int, bool, float]]) -> int:
    """The tick the attempt awaited its decision (else its first tick, else the last tick)."""
    awaited = [c[1] for c in commands if c[2] == "await_decision" and c[3] == attempt]
    later = [c[1] for c in commands if c[3] >= attempt]
    return min(awaited or later or [max(c[1] for c in commands)])


def _decisions(raw: _Raw, result: dict[str, Any]) -> tuple[Decision, ...]:
    """The ended result's decisions (the control node publishes no ``decision`` event today;
    if a bag holds some, theirs, at their ticks)."""
    events: list[tuple[int | None, dict[str, Any]]] = [(t, d) for name, t, _, d in raw.events if name == "decision"]
    records = events or [(None, d) for d in result.get("decisions", [])]
    out = []
    for tick, d in records:
        slow = d.get("slow_layer") or {}
        attempt = int(d.get("attempt", 0))
        out.append(Decision(tick=tick if tick is not None else _decision_tick(attempt, raw.commands), attempt=attempt,
                            failure=str(d.get("failure", "")), action=str(d.get("action", "")),
                            backend=str(slow.get("backend") or d.get("source", "")),
                            signature=str(slow.get("signature_text", ""))))
    return tuple(sorted(out, key=lambda x: x.tick))


def _outcome(ended: dict[str, Any] | None, verdict: dict[str, Any] | None) -> tuple[str, bool]:
    if ended is None:
        return "no 'ended' event: the episode did not finish in this bag", False
    if "error" in ended:
        return f"episode error: {ended['error']}", False
    result = ended.get("result", {})
    seated = bool(result.get("seated"))
    words = ["SEATED" if seated else "NOT SEATED"]
    words += [w for w in ("timed_out", "aborted") if result.get(w)]
    broken = (verdict or {}).get("broken")
    words.append("BROKEN" if broken else ("intact" if broken is not None else "no verdict"))
    if verdict is not None and "peak_contact_n" in verdict:
        words.append(f"peak {float(verdict['peak_contact_n']):.1f} N")
    return " | ".join(w.replace("_", " ") for w in words), seated and broken is False


def read_episode(bag: Path) -> Episode:
    """Everything the video shows, from the bag alone (a :class:`RenderError` names what is missing)."""
    bag = Path(bag)
    raw = _read_raw(bag)
    started = next(((t, s, d) for name, t, s, d in raw.events if name == "started"), None)
    if started is None:
        raise RenderError(f"bag {bag} has no 'started' event: its task x gripper x object class is unknown")
    detail = started[2]
    ended = next((d for name, _, _, d in raw.events if name == "ended"), None)
    result = (ended or {}).get("result", {})
    try:
        label = EpisodeLabel(task=str(detail["task"]), gripper=str(detail["gripper"]),
                             object_class=str(detail["object_class"]), flow=str(detail.get("flow", "pinned")),
                             disturbance=str(detail.get("disturbance", "none")),
                             recovery=str(detail.get("recovery", "")), seed=started[1],
                             policy=str(result.get("policy", "")))
    except KeyError as err:
        raise RenderError(f"bag {bag}: the 'started' event lacks {err} (it has {sorted(detail)})") from err
    draw = next((p for p in raw.private if "f_break_n" in p and "verdict" not in p), {})
    verdict = next((p["verdict"] for p in raw.private if "verdict" in p), None)
    text, ok = _outcome(ended, verdict)
    return Episode(label=label, timeline=_timeline(raw), decisions=_decisions(raw, result),
                   f_break_n=float(draw.get("f_break_n", math.nan)), outcome=text, outcome_ok=ok)


# ---- which ticks become frames ---------------------------------------------------------
def frame_indices(time_s: np.ndarray, fps: float, *, every: int | None = None,
                  max_frames: int | None = None) -> list[int]:
    """Indices into ``time_s`` (sorted [s]) of the frames: one per 1/fps of sim time (the
    nearest tick), or every ``every``-th; the last tick always; at most ``max_frames``, evenly."""
    n = len(time_s)
    if n == 0:
        return []
    if every is not None:
        picked = list(range(0, n, every))
    else:
        targets = time_s[0] + np.arange(int(math.floor((time_s[-1] - time_s[0]) * fps + 1e-9)) + 1) / fps
        right = np.clip(np.searchsorted(time_s, targets), 0, n - 1)
        left = np.clip(right - 1, 0, n - 1)
        nearer_left = np.abs(time_s[left] - targets) <= np.abs(time_s[right] - targets)
        picked = [int(i) for i in np.where(nearer_left, left, right)]
    if picked[-1] != n - 1:
        picked.append(n - 1)
    if max_frames is not None and len(picked) > max_frames:
        picked = [picked[int(round(k))] for k in np.linspace(0, len(picked) - 1, max_frames)]
    return picked


# ---- the HUD (pure: frame in, frame out) -------------------------------------------------
@dataclass(frozen=True)
class Box:
    """A pixel rectangle, ``x1``/``y1`` exclusive."""

    x0: int
    y0: int
    x1: int
    y1: int


@dataclass(frozen=True)
class HudState:
    """What the HUD shows on one frame. Forces [N]; ``scale_n`` is the gauge's full scale."""

    label: str
    time_s: float
    tick: int
    phase: str
    attempt: int
    contact_n: float
    peak_n: float
    f_max_n: float
    f_break_n: float  # nan: unknown
    scale_n: float
    decision: Decision | None = None
    outcome: str | None = None
    outcome_ok: bool = False


def phase_kind(phase: str) -> str:
    """LEARNED for the learned skill's ticks; SCRIPTED for everything else (paper section 4)."""
    return "LEARNED" if phase == "learned" else "SCRIPTED"


def _font_px(height: int) -> int:
    return max(8, round(height / 30))


def gauge_box(width: int, height: int) -> Box:
    """Where the force bar is drawn."""
    m, h = round(0.04 * width), max(4, round(0.045 * height))
    y1 = height - round(0.085 * height)
    return Box(m, y1 - h, width - m, y1)


def gauge_x(force_n: float, scale_n: float, box: Box) -> int:
    """The column a force reaches on the bar (the fill covers ``box.x0`` up to it, exclusive)."""
    share = min(max(force_n / scale_n, 0.0), 1.0) if scale_n > 0 and math.isfinite(force_n) else 0.0
    return box.x0 + round(share * (box.x1 - box.x0))


def badge_corner(width: int, height: int) -> tuple[int, int]:
    """The top-left corner of the phase badge (filled LEARNED_RGB or SCRIPTED_RGB)."""
    px = _font_px(height)
    return round(0.04 * width), px + 6 + px // 2


def _badge_h(height: int) -> int:
    return round(1.6 * _font_px(height)) + 8


def card_box(width: int, height: int) -> Box:
    """The decision card's largest extent (its top edge, a border of CARD_BORDER_RGB, is fixed):
    right of centre, below the badge and its line, above the gauge."""
    px = _font_px(height)
    top = badge_corner(width, height)[1] + _badge_h(height) + 3 + px + 6
    return Box(round(0.6 * width), top, width - round(0.04 * width), gauge_box(width, height).y0 - 3 * px)


@lru_cache(maxsize=16)
def _font(px: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    return ImageFont.load_default(size=px)


def _fit(text: str, font: ImageFont.FreeTypeFont | ImageFont.ImageFont, max_px: float) -> str:
    """``text``, cut with an ellipsis to ``max_px`` wide."""
    if font.getlength(text) <= max_px:
        return text
    while len(text) > 1 and font.getlength(text + "...") > max_px:
        text = text[:-1]
    return text + "..."


def _wrap(text: str, font: ImageFont.FreeTypeFont | ImageFont.ImageFont, max_px: int, lines: int) -> list[str]:
    """``text`` in at most ``lines`` lines of ``max_px``, the last cut if it must be."""
    out: list[str] = []
    for word in text.split():
        if out and font.getlength(out[-1] + " " + word) <= max_px:
            out[-1] += " " + word
        else:
            out.append(word)
    if len(out) > lines:
        out = out[:lines - 1] + [_fit(" ".join(out[lines - 1:]), font, max_px)]
    return [_fit(line, font, max_px) for line in out]


def _draw_gauge(draw: ImageDraw.ImageDraw, s: HudState, w: int, h: int) -> None:
    box, px = gauge_box(w, h), _font_px(h)
    font = _font(px)
    broken = math.isfinite(s.f_break_n) and s.peak_n > s.f_break_n
    draw.rectangle((box.x0, box.y0, box.x1 - 1, box.y1 - 1), fill=GAUGE_BG_RGB)
    fill = BROKEN_RGB if broken and s.contact_n > s.f_break_n else OVER_F_MAX_RGB if s.contact_n > s.f_max_n else FILL_RGB
    end = gauge_x(s.contact_n, s.scale_n, box)
    if end > box.x0:
        draw.rectangle((box.x0, box.y0, end - 1, box.y1 - 1), fill=fill)
    peak = gauge_x(s.peak_n, s.scale_n, box)
    draw.polygon([(peak, box.y0 - 1), (peak - px // 3, box.y0 - px // 2), (peak + px // 3, box.y0 - px // 2)],
                 fill=(220, 220, 220))
    draw.text((box.x0, box.y0 - px // 2 - 2), f"contact {s.contact_n:.2f} N   peak {s.peak_n:.2f} N", fill=(255, 255, 255),
              font=font, anchor="ld")
    x = gauge_x(s.f_max_n, s.scale_n, box)
    draw.rectangle((x - 1, box.y0 - 3, x, box.y1 + 2), fill=F_MAX_RGB)
    draw.text((x, box.y1 + 3), f"F_max {s.f_max_n:.1f}", fill=F_MAX_RGB, font=font, anchor="rt")
    if math.isfinite(s.f_break_n):
        x = gauge_x(s.f_break_n, s.scale_n, box)
        color, wide = (BROKEN_RGB, 2) if broken else (F_BREAK_RGB, 1)
        draw.rectangle((x - wide, box.y0 - 3, x + wide - 1, box.y1 + 2), fill=color)
        text = f"F_break {s.f_break_n:.1f}" + (" EXCEEDED" if broken else " (hidden)")
        draw.text((min(x + 3, w - 2 - round(font.getlength(text))), box.y1 + 3), text, fill=color, font=font, anchor="lt")


def _draw_card(draw: ImageDraw.ImageDraw, d: Decision, w: int, h: int) -> None:
    box, px = card_box(w, h), _font_px(h)
    font = _font(px)
    pad = max(2, px // 3)
    width = box.x1 - box.x0 - 2 * pad
    lines = [_fit(x, font, width) for x in (f"DECISION (attempt {d.attempt})", f"failure: {d.failure}",
                                            f"action: {d.action}", f"backend: {d.backend}")]
    lines += _wrap("signature: " + (d.signature or "(none: a fixed recovery)"), font, width, 4)
    bottom = min(box.y1, box.y0 + 2 * pad + len(lines) * (px + 2))
    draw.rectangle((box.x0, box.y0, box.x1 - 1, bottom), fill=(15, 20, 30), outline=CARD_BORDER_RGB, width=2)
    for k, line in enumerate(lines):
        y = box.y0 + pad + k * (px + 2)
        if y + px > bottom:
            break
        draw.text((box.x0 + pad, y), line, fill=CARD_BORDER_RGB if k == 0 else (235, 235, 235), font=font)


def _draw_outcome(draw: ImageDraw.ImageDraw, s: HudState, w: int, h: int) -> None:
    font = _font(round(1.5 * _font_px(h)))
    text = _fit(s.outcome or "", font, 0.9 * w)
    at = (w // 2, gauge_box(w, h).y0 - 4 * _font_px(h))
    x0, y0, x1, y1 = draw.textbbox(at, text, font=font, anchor="mm")
    color = LEARNED_RGB if s.outcome_ok else BROKEN_RGB if "BROKEN" in text else SCRIPTED_RGB
    draw.rectangle((x0 - 8, y0 - 6, x1 + 8, y1 + 6), fill=color)
    draw.text(at, text, fill=(255, 255, 255), font=font, anchor="mm")


def draw_hud(frame: np.ndarray, s: HudState) -> np.ndarray:
    """``frame`` (h, w, 3) uint8 RGB with the HUD drawn on it; a new array, ``frame`` untouched."""
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        raise RenderError(f"a frame is an (h, w, 3) uint8 RGB array, got {frame.shape} {frame.dtype}")
    h, w = frame.shape[:2]
    px = _font_px(h)
    image = Image.fromarray(frame).convert("RGBA")
    shade = Image.new("RGBA", (w, h), (0, 0, 0, 0))
    bands = ImageDraw.Draw(shade)
    bands.rectangle((0, 0, w, px + 6), fill=(0, 0, 0, 160))
    bands.rectangle((0, gauge_box(w, h).y0 - 2 * px, w, h), fill=(0, 0, 0, 160))
    image = Image.alpha_composite(image, shade).convert("RGB")
    draw = ImageDraw.Draw(image)
    draw.text((4, 3), _fit(s.label, _font(px), w - 8), fill=(255, 255, 255), font=_font(px))
    kind = phase_kind(s.phase)
    big = _font(round(1.6 * px))
    (x0, y0), bh = badge_corner(w, h), _badge_h(h)
    draw.rectangle((x0, y0, x0 + round(big.getlength(kind)) + 11, y0 + bh - 1),
                   fill=LEARNED_RGB if kind == "LEARNED" else SCRIPTED_RGB)
    draw.text((x0 + 6, y0 + bh // 2), kind, fill=(255, 255, 255), font=big, anchor="lm")
    draw.text((x0, y0 + bh + 3), f"phase {s.phase} | attempt {s.attempt} | t {s.time_s:.2f} s | tick {s.tick}",
              fill=(255, 255, 255), font=_font(px), stroke_width=1, stroke_fill=(0, 0, 0))
    _draw_gauge(draw, s, w, h)
    if s.decision is not None:
        _draw_card(draw, s.decision, w, h)
    if s.outcome is not None:
        _draw_outcome(draw, s, w, h)
    return np.array(image)


def gauge_scale_n(episode: Episode) -> float:
    """The gauge's full scale [N]: room above the largest of F_break, F_max and the peak."""
    t = episode.timeline
    top = max(float(np.max(t.f_max_n)), float(np.max(t.peak_n)),
              episode.f_break_n if math.isfinite(episode.f_break_n) else 0.0)
    return max(1.0, 1.15 * top)


def hud_state(episode: Episode, i: int, scale_n: float, *, final: bool = False) -> HudState:
    """The HUD at timeline index ``i``; ``final`` adds the outcome."""
    t = episode.timeline
    tick = int(t.tick[i])
    shown = [d for d in episode.decisions if d.tick <= tick]
    return HudState(label=episode.label.text(), time_s=float(t.time_s[i]), tick=tick, phase=t.phase[i],
                    attempt=int(t.attempt[i]), contact_n=float(t.contact_n[i]), peak_n=float(t.peak_n[i]),
                    f_max_n=float(t.f_max_n[i]), f_break_n=episode.f_break_n, scale_n=scale_n,
                    decision=shown[-1] if shown else None, outcome=episode.outcome if final else None,
                    outcome_ok=episode.outcome_ok)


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
