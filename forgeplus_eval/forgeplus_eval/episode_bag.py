"""An episode bag read for rendering: the values a video shows (the episode's label, its
timeline per recorded joint state, its recovery decisions, the outcome) and which ticks
become frames.

The bag is read by :func:`.bag_read.read_messages`; :class:`RenderError` names what a bag
lacks.
"""
from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from forgeplus_sim.models.panda import JOINT_NAMES
from forgeplus_sim.transport.names import COMMAND, CONTACT, EPISODE_EVENTS, JOINT_STATES, PART_POSE

from .bag_read import BagError, read_messages, stamp_ns
from .errors import EvalError
from .recording import PRIVATE_TOPIC

__all__ = ["REQUIRED_TOPICS", "Decision", "Episode", "EpisodeLabel", "RenderError", "Timeline", "frame_indices",
           "read_episode"]

REQUIRED_TOPICS = (JOINT_STATES, PART_POSE, CONTACT, COMMAND, EPISODE_EVENTS)


class RenderError(EvalError):
    """A bag that cannot be rendered, or options that cannot be honoured."""


# ---- values --------------------------------------------------------------------------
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


# ---- reading the bag -----------------------------------------------------------------
@dataclass
class _Raw:
    joints: list[tuple[int, list[float]]]  # stamp [ns], positions in JOINT_NAMES order
    poses: list[tuple[int, list[float]]]  # stamp, x y z qw qx qy qz
    contacts: list[tuple[int, int, float]]  # stamp, tick, peak_env_normal_n
    commands: list[tuple[int, int, str, int, bool, float]]  # stamp, tick, phase, attempt, grip_closed, f_max_n
    events: list[tuple[str, int, int, dict[str, Any]]]  # event, tick, seed, detail
    private: list[dict[str, Any]]


def _arm_order(names: Sequence[str]) -> list[int]:
    missing = [n for n in JOINT_NAMES if n not in names]
    if missing:
        raise RenderError(f"joint_states names {list(names)} lack the arm's {missing}")
    return [list(names).index(n) for n in JOINT_NAMES]


def _add(raw: _Raw, topic: str, msg: Any, orders: dict[tuple[str, ...], list[int]]) -> None:
    if topic == JOINT_STATES:
        names = tuple(msg.name)
        order = orders.get(names) or orders.setdefault(names, _arm_order(names))
        raw.joints.append((stamp_ns(msg.header), [float(msg.position[i]) for i in order]))
    elif topic == PART_POSE:
        p, q = msg.pose.position, msg.pose.orientation
        raw.poses.append((stamp_ns(msg.header), [p.x, p.y, p.z, q.w, q.x, q.y, q.z]))
    elif topic == CONTACT:
        raw.contacts.append((stamp_ns(msg.header), int(msg.tick), float(msg.peak_env_normal_n)))
    elif topic == COMMAND:
        raw.commands.append((stamp_ns(msg.header), int(msg.tick), str(msg.phase), int(msg.attempt), bool(msg.grip_closed),
                             float(msg.f_max_n)))
    elif topic == EPISODE_EVENTS:
        raw.events.append((str(msg.event), int(msg.tick), int(msg.seed), json.loads(msg.detail_json or "{}")))
    else:
        raw.private.append(json.loads(msg.data))


def _read_raw(bag: Path) -> _Raw:
    raw = _Raw([], [], [], [], [], [])
    try:
        read = read_messages(bag, (*REQUIRED_TOPICS, PRIVATE_TOPIC), required=REQUIRED_TOPICS)
    except BagError as err:
        raise RenderError(str(err)) from err
    orders = dict[tuple[str, ...], list[int]]()
    for topic, msg in read.messages:
        _add(raw, topic, msg, orders)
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
