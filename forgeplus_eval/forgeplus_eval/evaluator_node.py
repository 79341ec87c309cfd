"""``evaluator_node``: the only holder of ``F_break``; judges every episode and records it.

A thin node over :mod:`.fragility`, :mod:`.judge` and :mod:`.recording`. When the
control node announces an episode (``/forgeplus/episode_events``, ``started``), it draws
that episode's breaking force and opens the episode's bag; it records every topic of
the graph as raw CDR and keeps the peak contact force from the sim's contact reports;
when the episode has ``ended`` (and the sim's last tick has arrived), it judges the
breakage, writes the draw and the verdict into the bag as private records (never
published) and closes the bag. ``episodes.jsonl`` under ``out_dir`` gets one line per
finished episode with the verdict.

An episode's bag holds what was written (the DDS source timestamp) from its ``started``
event on, in whatever order the topics' readers matched their writers: the recorded
topics are transient-local, so a reader that matched late gets the writer's history,
possibly before the events' reader has heard ``started`` (kept until then), and
possibly of episodes from before this node came up (never recorded).

    .venv/bin/python -m forgeplus_eval.evaluator_node --ros-args -p out_dir:=results/run1
"""
from __future__ import annotations

import json
import sys
import time
from collections import deque
from pathlib import Path

from geometry_msgs.msg import PoseStamped, WrenchStamped
from pydantic import BaseModel, ConfigDict, Field
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from forgeplus_interfaces.msg import ClampedCommand, ContactReport, EpisodeEvent
from forgeplus_sim.errors import ForgeplusError
from forgeplus_sim.transport.cdr import contact_tick_and_peak, stamp_ns
from forgeplus_sim.transport.intra import IntraProcessBus
from forgeplus_sim.transport.qos import RECORDED_QOS
from forgeplus_sim.transport.names import CLOCK, COMMAND, CONTACT, EPISODE_EVENTS, JOINT_STATES, PART_POSE, WRENCH
from forgeplus_sim.transport.node_main import HighRate, run_node
from forgeplus_sim.transport.params import declare_parameters

from .fragility import draw_f_break
from .judge import judge_episode
from .recording import EpisodeRecorder

__all__ = ["EvaluatorNode", "RECORDED_TOPICS", "close_open_episode", "main"]

# topic -> (ROS type name, message class): everything an episode's bag holds. The events
# come first: what is ready at once is taken in this order (an episode starts before its ticks).
RECORDED_TOPICS: dict[str, tuple[str, type]] = {
    EPISODE_EVENTS: ("forgeplus_interfaces/msg/EpisodeEvent", EpisodeEvent),
    CONTACT: ("forgeplus_interfaces/msg/ContactReport", ContactReport),
    WRENCH: ("geometry_msgs/msg/WrenchStamped", WrenchStamped),
    JOINT_STATES: ("sensor_msgs/msg/JointState", JointState),
    PART_POSE: ("geometry_msgs/msg/PoseStamped", PoseStamped),
    COMMAND: ("forgeplus_interfaces/msg/ClampedCommand", ClampedCommand),
    CLOCK: ("rosgraph_msgs/msg/Clock", Clock),
}
_END_WAIT_S = 30.0  # how long an ended episode waits for its last tick on every recorded topic (a backlog here)
_EARLY_MAX = 6 * 5000  # samples kept while no episode is being recorded: the writers' histories (RECORDED_QOS)


class EvaluatorParameters(BaseModel):
    """The evaluator's parameters."""

    model_config = ConfigDict(extra="forbid")

    out_dir: str = Field(default="", min_length=1)  # where the bags and episodes.jsonl go (required)
    graph_id: str = ""  # the graph this node judges: episode events of another graph's are not recorded


class EvaluatorNode(Node, HighRate):
    """``bus``: a composed process's intra-process bus; the recorded topics then come from
    it (all their publishers are co-located) instead of DDS subscriptions."""

    def __init__(self, bus: IntraProcessBus | None = None) -> None:
        super().__init__("evaluator")
        params = declare_parameters(self, EvaluatorParameters)
        out_dir, self.graph_id = params.out_dir, params.graph_id
        self.recorder = EpisodeRecorder(Path(out_dir))
        self.foreign_events = 0  # episode events of another graph heard on this domain (never recorded)
        self._episode: dict[str, object] | None = None
        self._ending: tuple[EpisodeEvent, float] | None = None
        # Written before the episode's start reached this node: (written, received [ns], topic, type, CDR). A
        # reader may match its writer (and get the writer's history) before the events' reader hears "started".
        self._early: deque[tuple[int, int, str, str, bytes]] = deque(maxlen=_EARLY_MAX)
        self._up_ns = time.time_ns()
        self._started_ns = 0  # when the episode being recorded was started (its event's source timestamp)
        self.high_rate_subscriptions = []
        # the recorded topics are taken in batches: one wake-up per 10 ms, not one per message
        self.high_rate_batch_s = 0.01
        for topic, (type_name, cls) in RECORDED_TOPICS.items():
            if bus is not None:  # intra-process: delivered as published, with the message
                bus.subscribe(topic, self._make_local_callback(topic, type_name, cls))
            else:
                callback = self._make_callback(topic, type_name, cls)
                self.high_rate_subscriptions.append(self.create_subscription(cls, topic, callback, RECORDED_QOS, raw=True))
        self.create_timer(0.05, self._check_end)
        self.get_logger().info(f"evaluator up: recording to {out_dir}")

    def _make_callback(self, topic: str, type_name: str, cls: type):  # noqa: ANN202 - a closure
        def callback(data: bytes, info: dict[str, int]) -> None:  # a DDS sample and its message info
            self._receive(topic, type_name, cls, data, None, int(info["source_timestamp"]))

        return callback

    def _make_local_callback(self, topic: str, type_name: str, cls: type):  # noqa: ANN202 - a closure
        def callback(data: bytes, msg: object = None) -> None:
            self._receive(topic, type_name, cls, data, msg, time.time_ns())

        return callback

    def _receive(self, topic: str, type_name: str, cls: type, data: bytes, msg: object, written_ns: int) -> None:
        now = time.time_ns()
        if topic == EPISODE_EVENTS:
            if written_ns < self._up_ns:
                return  # a writer's history replayed: an episode from before this evaluator came up
            event = msg if msg is not None else deserialize_message(data, cls)
            if not self._own(event):
                return
            self._on_event(event)
            if event.event == "started":
                self._started_ns = written_ns
                self._record(topic, type_name, now, data)
                self._record_early()
                return
        if self.recorder.recording:
            if written_ns >= self._started_ns:  # not a replayed sample of an earlier episode
                self._record(topic, type_name, now, data)
        else:
            self._early.append((written_ns, now, topic, type_name, data))

    def _own(self, event: EpisodeEvent) -> bool:
        """Whether ``event`` is of this evaluator's graph (any, when the node was given no graph id)."""
        if not self.graph_id:
            return True
        theirs = str(json.loads(event.detail_json or "{}").get("graph_id", ""))
        if theirs == self.graph_id:
            return True
        self.foreign_events += 1
        self.get_logger().error(f"an episode event of another graph ({theirs or 'no graph id'}, run {event.run_id}, "
                                f"seed {event.seed}) on this domain: not recorded; graphs must not share a domain")
        return False

    def _record_early(self) -> None:
        """Record what was written after the episode's start but arrived before it."""
        for written_ns, received_ns, topic, type_name, data in self._early:
            if written_ns >= self._started_ns:
                self._record(topic, type_name, received_ns, data)
        self._early.clear()

    def _record(self, topic: str, type_name: str, received_ns: int, data: bytes) -> None:
        self.recorder.write_cdr(topic, type_name, received_ns, data)
        ep = self._episode
        if ep is None or topic == EPISODE_EVENTS:
            return
        stamps: dict[str, int] = ep["last_stamp_ns"]  # type: ignore[assignment]
        stamps[topic] = max(stamps.get(topic, 0), stamp_ns(data))
        if topic == CONTACT:
            tick, peak = contact_tick_and_peak(data)
            ep["peak_contact_n"] = max(float(ep["peak_contact_n"]), peak)
            ep["last_tick"] = max(int(ep["last_tick"]), tick)

    def _on_event(self, event: EpisodeEvent) -> None:
        detail = json.loads(event.detail_json or "{}")
        if event.event == "started":
            if self._ending is not None:  # the previous one ended, but not all its ticks had come
                self._finish(self._ending[0], "the next episode began before its last ticks were all recorded")
            elif self.recorder.recording:  # the previous one never ended (a crash upstream)
                self._finish(None, "superseded by a new episode")
            object_class = str(detail.get("object_class", ""))
            self.recorder.begin(f"ep_{event.episode:04d}_seed{event.seed}")
            self._episode = {"seed": int(event.seed), "run_id": str(event.run_id), "object_class": object_class,
                             "f_max_n": float(detail.get("f_max_n", 0.0)), "peak_contact_n": 0.0, "last_tick": 0,
                             "last_stamp_ns": {}, "config": detail}
            self.recorder.write_private(time.time_ns(), {"seed": int(event.seed), "object_class": object_class,
                                                         "f_break_n": draw_f_break(object_class, int(event.seed))})
        elif event.event == "ended" and self._episode is not None and str(event.run_id) == self._episode["run_id"]:
            self._ending = (event, time.monotonic() + _END_WAIT_S)

    def _check_end(self) -> None:
        if self._ending is None or self._episode is None:
            return
        event, deadline = self._ending
        if _all_ticks_in(self._episode, int(event.tick)) or time.monotonic() > deadline:
            self._finish(event, "")

    def _finish(self, event: EpisodeEvent | None, note: str) -> None:
        ep = self._episode
        assert ep is not None
        detail = json.loads(event.detail_json or "{}") if event is not None else {}
        result = detail.get("result", {})
        # the sim's reports as received here, and as the control node got them in lockstep
        # (a report published before DDS matched this reader would be missing here)
        peak = max(float(ep["peak_contact_n"]), float(result.get("peak_contact_n") or 0.0))
        ep["peak_contact_n"] = peak
        verdict = judge_episode(str(ep["object_class"]), int(ep["seed"]), peak, float(ep["f_max_n"]))
        record = {"seed": ep["seed"], "object_class": ep["object_class"], "f_break_n": verdict.f_break_n,
                  "peak_contact_n": ep["peak_contact_n"], "broken": verdict.broken, "margin_n": verdict.margin_n,
                  "over_budget": verdict.over_budget, "note": note or detail.get("error", "")}
        self.recorder.write_private(time.time_ns(), {"verdict": record})
        completed = bool(result.get("completed"))
        summary = {**record, "run_id": ep["run_id"], "graph_id": ep["config"].get("graph_id", ""),
                   # the evaluator's success: the task done (the control node's ``completed``) and not broken
                   "success": completed and not verdict.broken, "completed": completed, "seated": result.get("seated"),
                   "timed_out": result.get("timed_out"), "attempts": result.get("attempts"),
                   "bad_release": result.get("bad_release"), "release_contact_n": result.get("release_contact_n"),
                   "decisions": [d.get("action") for d in result.get("decisions", [])],
                   "control_peak_contact_n": result.get("peak_contact_n"), "config": ep["config"]}
        self.recorder.end(summary)
        self.get_logger().info(f"episode seed {ep['seed']}: {'BROKEN' if verdict.broken else 'intact'}, "
                               f"peak {float(ep['peak_contact_n']):.1f} N")
        self._episode, self._ending = None, None


def _all_ticks_in(episode: dict[str, object], end_tick: int) -> bool:
    """Whether the sim's report of the episode's last tick has come, and every other per-tick
    topic (each reader has its own backlog) has reached that tick's stamp: all of them are
    stamped with the sim time of their tick."""
    stamps: dict[str, int] = episode["last_stamp_ns"]  # type: ignore[assignment]
    if int(episode["last_tick"]) < end_tick:  # type: ignore[call-overload]
        return False
    end_ns = stamps.get(CONTACT)
    if end_ns is None:  # no report at all (an episode ended at its start): nothing to wait for
        return True
    return all(stamp >= end_ns for stamp in stamps.values())


def close_open_episode(node: EvaluatorNode) -> None:
    if node.recorder.recording and node._episode is not None:
        node._finish(None, "evaluator stopped mid-episode")


def main(argv: list[str] | None = None) -> int:
    return run_node(EvaluatorNode, argv, refused=(ForgeplusError,), on_exit=close_open_episode)  # type: ignore[arg-type]


if __name__ == "__main__":
    sys.exit(main())
