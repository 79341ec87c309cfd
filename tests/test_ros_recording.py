"""The evaluator records what was written before its readers matched the writers, and
not a writer's history of an episode from before it came up (a real evaluator_node process)."""
from __future__ import annotations

import json
import os
import signal
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

rclpy = pytest.importorskip("rclpy")

from forgeplus_bringup import NodeProcess, confined_env, domain_id_for_run  # noqa: E402
from forgeplus_interfaces.msg import ContactReport, EpisodeEvent  # noqa: E402
from forgeplus_sim.transport.qos import RECORDED_QOS  # noqa: E402
from forgeplus_sim.transport.names import CLOCK, CONTACT, EPISODE_EVENTS  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402
from builtin_interfaces.msg import Time  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

pytestmark = pytest.mark.xdist_group("ros_graph")


@contextmanager
def _writers(name: str) -> Iterator[tuple[Any, Any]]:
    """The events and contact writers of a DDS participant of its own (a context here)."""
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node(name, context=context)
    try:
        yield (node.create_publisher(EpisodeEvent, EPISODE_EVENTS, RECORDED_QOS),
               node.create_publisher(ContactReport, CONTACT, RECORDED_QOS))
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def wait_for_file(path: Path, timeout_s: float = 30.0) -> bool:
    """Poll until ``path`` exists (the evaluator writes its index when an episode is judged)."""
    deadline = time.monotonic() + timeout_s
    while not path.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    return path.exists()


@contextmanager
def _evaluator(tmp_path: Path, domain_offset: int) -> Iterator[tuple[NodeProcess, Path, dict[str, int]]]:
    """An evaluator process (not yet started) recording to ``<tmp_path>/run``, this process's
    environment the same confined DDS one while it lasts; its exit code in the dict after."""
    env = confined_env(domain_id_for_run(os.getpid() + domain_offset))
    out = tmp_path / "run"
    saved = dict(os.environ)
    os.environ.clear()
    os.environ.update(env)
    evaluator = NodeProcess("evaluator", "forgeplus_eval.evaluator_node", env, tmp_path, {"out_dir": str(out)})
    exit_code: dict[str, int] = {}
    try:
        yield evaluator, out, exit_code
    finally:
        os.environ.clear()
        os.environ.update(saved)
        exit_code["evaluator"] = evaluator.stop()


def _wait_until_up(evaluator: NodeProcess) -> None:
    deadline = time.monotonic() + 60.0
    while "evaluator up" not in evaluator.log_text() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert "evaluator up" in evaluator.log_text(), evaluator.log_text()


def _write_episode(events: Any, contacts: Any, seed: int, ticks: int, peak_n: float) -> None:
    detail = {"object_class": "abs_gear", "f_max_n": 10.0}
    events.publish(EpisodeEvent(episode=seed, seed=seed, event="started", tick=0, detail_json=json.dumps(detail)))
    for tick in range(1, ticks + 1):
        contacts.publish(ContactReport(tick=tick, peak_env_normal_n=peak_n))
    events.publish(EpisodeEvent(episode=seed, seed=seed, event="ended", tick=ticks, detail_json="{}"))


def test_the_evaluator_records_what_came_before_the_match_and_no_older_episode(tmp_path: Path):
    with _evaluator(tmp_path, 53) as (evaluator, out, code):
        with _writers("older_graph") as (old_events, old_contacts):
            _write_episode(old_events, old_contacts, seed=1, ticks=50, peak_n=30.0)  # before the evaluator
            evaluator.start()
            _wait_until_up(evaluator)
            # a new participant writes while the evaluator is stopped (SIGSTOP): it cannot take part in
            # discovery, so no reader of it matches these writers before they have written
            os.kill(evaluator.pid, signal.SIGSTOP)
            try:
                with _writers("newer_graph") as (events, contacts):
                    _write_episode(events, contacts, seed=2, ticks=80, peak_n=4.0)
                    matched_before = contacts.get_subscription_count()
                    time.sleep(0.5)  # long enough for discovery, had the evaluator been running
                    matched_stopped = contacts.get_subscription_count()
                    os.kill(evaluator.pid, signal.SIGCONT)
                    wait_for_file(out / "episodes.jsonl")
                    time.sleep(1.0)  # time for anything else to arrive
            finally:
                os.kill(evaluator.pid, signal.SIGCONT)
    assert code["evaluator"] == 0, evaluator.log_text()
    assert matched_before == matched_stopped == 0
    lines = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]
    assert [line["seed"] for line in lines] == [2], lines  # the older episode was not recorded
    assert lines[0]["peak_contact_n"] == 4.0  # nor its contacts in the newer one's verdict
    with Reader(out / lines[0]["bag"]) as bag:
        counts = {c.topic: c.msgcount for c in bag.connections}
    assert counts[CONTACT] == 80 and counts[EPISODE_EVENTS] == 2, counts


def test_an_ended_episode_waits_for_every_topics_last_tick(tmp_path: Path):
    """Each recorded topic has its own reader and backlog: the /clock of the last ticks may come
    after the sim's last contact report and the end event. The evaluator closes the bag only
    once every topic it has seen reached the last tick's stamp."""
    with _evaluator(tmp_path, 59) as (evaluator, out, code):
        evaluator.start()
        _wait_until_up(evaluator)
        context = rclpy.Context()
        rclpy.init(context=context)
        try:
            writer = rclpy.create_node("graph", context=context)
            events = writer.create_publisher(EpisodeEvent, EPISODE_EVENTS, RECORDED_QOS)
            contacts = writer.create_publisher(ContactReport, CONTACT, RECORDED_QOS)
            clock = writer.create_publisher(Clock, CLOCK, RECORDED_QOS)
            deadline = time.monotonic() + 30.0
            while min(p.get_subscription_count() for p in (events, contacts, clock)) < 1 and time.monotonic() < deadline:
                time.sleep(0.05)
            stamps = [Time(sec=0, nanosec=tick * 8_333_333) for tick in range(1, 61)]
            detail = {"object_class": "abs_gear", "f_max_n": 10.0}
            events.publish(EpisodeEvent(episode=3, seed=3, event="started", tick=0, detail_json=json.dumps(detail)))
            for tick, stamp in enumerate(stamps, start=1):
                report = ContactReport(tick=tick, peak_env_normal_n=2.0)
                report.header.stamp = stamp
                contacts.publish(report)
                if tick <= 40:
                    clock.publish(Clock(clock=stamp))
            events.publish(EpisodeEvent(episode=3, seed=3, event="ended", tick=60, detail_json="{}"))
            time.sleep(1.0)  # the end and the last contact are in; the clock's last 20 ticks are not
            for stamp in stamps[40:]:
                clock.publish(Clock(clock=stamp))
            wait_for_file(out / "episodes.jsonl")
            writer.destroy_node()
        finally:
            rclpy.try_shutdown(context=context)
    assert code["evaluator"] == 0, evaluator.log_text()
    (line,) = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]
    assert line["note"] == ""
    with Reader(out / line["bag"]) as bag:
        counts = {c.topic: c.msgcount for c in bag.connections}
    assert counts[CONTACT] == counts[CLOCK] == 60, counts
