"""The split graph: evaluator, sim, encoder, supervisor and control nodes in five processes. A slip episode
with the supervisor's (reasoned) recovery gives the in-process gate's outcome."""
from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from forgeplus_bringup import NodeProcess, confined_env, domain_id_for_run  # noqa: E402
from forgeplus_control.episode import EpisodeSettings, run_episode  # noqa: E402
from forgeplus_interfaces.msg import ClampedCommand  # noqa: E402
from forgeplus_interfaces.srv import RunEpisode  # noqa: E402
from forgeplus_llm.backends import make_backend  # noqa: E402
from forgeplus_llm.hook import selector_hook  # noqa: E402
from forgeplus_llm.recovery import RecoverySelector  # noqa: E402
from forgeplus_sim import World, default_config  # noqa: E402
from forgeplus_eval import draw_f_break  # noqa: E402
from forgeplus_eval.recording import PRIVATE_TOPIC  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from test_ros_recording import wait_for_file  # noqa: E402
from test_ros_supervisor import _bound_non_loopback, _socket_inodes  # noqa: E402

pytestmark = pytest.mark.xdist_group("ros_graph")
CELL = {"task": "gear", "gripper": "franka_hand", "disturbance": "slip_tilt"}


def test_split_graph_episode_matches_the_in_process_gate(tmp_path: Path):
    settings = EpisodeSettings(step_cap_s=30.0)
    hook = selector_hook(RecoverySelector(make_backend("reasoned")), "gear", settings.k_max)
    local = run_episode(World(default_config("gear", "franka_hand", disturbance="slip_tilt")), 0, 10.0, hook, settings)

    env = confined_env(domain_id_for_run(os.getpid() + 41))
    out = tmp_path / "run"
    nodes = [
        NodeProcess("evaluator", "forgeplus_eval.evaluator_node", env, tmp_path, {"out_dir": str(out)}),
        NodeProcess("sim", "forgeplus_sim.sim_node", env, tmp_path, CELL),
        NodeProcess("encoder", "forgeplus_llm.encoder_node", env, tmp_path),
        NodeProcess("supervisor", "forgeplus_llm.supervisor_node", env, tmp_path, {"backend": "reasoned"}),
        NodeProcess("control", "forgeplus_control.control_node", env, tmp_path,
                    {**CELL, "recovery": "supervisor", "policy": "expert"}),  # as the in-process run
    ]
    saved = dict(os.environ)
    os.environ.clear()
    os.environ.update(env)
    context = rclpy.Context()
    try:
        for n in nodes:
            n.start()
        rclpy.init(context=context)
        caller = rclpy.create_node("sweep_under_test", context=context)
        client = caller.create_client(RunEpisode, "/forgeplus/run_episode")
        assert client.wait_for_service(timeout_sec=60.0), "the control node never came up"
        future = client.call_async(RunEpisode.Request(seed=0))
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(caller)
        deadline = time.monotonic() + 300.0
        while not future.done() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        assert future.done(), "no episode result"
        answer = future.result()
        topics = dict(caller.get_topic_names_and_types())
        bound = {n.name: _bound_non_loopback(_socket_inodes(n.pid)) for n in nodes}
        wait_for_file(out / "episodes.jsonl")
        caller.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        os.environ.clear()
        os.environ.update(saved)
        codes = {n.name: n.stop() for n in nodes}
    assert answer.ok, answer.message + "\n" + "\n".join(n.log_text()[-2000:] for n in nodes)
    assert codes == {"evaluator": 0, "sim": 0, "encoder": 0, "supervisor": 0, "control": 0}, codes
    assert bound == {n.name: [] for n in nodes}  # DDS stayed on this machine
    remote = json.loads(answer.result_json)
    assert [d["action"] for d in remote["decisions"]] == [d["action"] for d in local.decisions]
    assert "regrasp" in [d["action"] for d in remote["decisions"]]
    for key in ("seated", "attempts", "ticks", "peak_contact_n", "peak_command_n", "final_tilt_deg"):
        assert remote[key] == getattr(local, key), key
    assert remote["decisions"][0]["slow_layer"]["backend"] == "reasoned"

    # the evaluator judged it from its own draw and recorded it; F_break never went on the graph
    (line,) = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]
    assert line["f_break_n"] == draw_f_break("abs_gear", 0) and line["broken"] is False
    assert line["peak_contact_n"] == local.peak_contact_n  # the sim's reports, seen by the evaluator
    assert PRIVATE_TOPIC not in topics and not any("break" in t for t in topics)
    with Reader(out / line["bag"]) as bag:
        counts = {c.topic: c.msgcount for c in bag.connections}
        private = [json.loads(deserialize_message(raw, String).data) for c, _, raw in bag.messages()
                   if c.topic == PRIVATE_TOPIC]
    assert counts["/forgeplus/contact"] == counts["/clock"] == counts["/forgeplus/command"] > 1000  # every tick
    with Reader(out / line["bag"]) as bag:
        commands = [deserialize_message(raw, ClampedCommand) for c, _, raw in bag.messages()
                    if c.topic == "/forgeplus/command"]
    applied = [math.hypot(c.force_applied_n.x, c.force_applied_n.y, c.force_applied_n.z) for c in commands]
    assert max(applied) == pytest.approx(local.peak_command_n) and max(applied) <= 10.0 + 1e-9
    assert {c.phase for c in commands} >= {"staging", "expert", "await_decision", "scripted"}
    assert private[0]["f_break_n"] == line["f_break_n"] and private[-1]["verdict"]["broken"] is False
