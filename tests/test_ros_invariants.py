"""The safety invariants on the running graph, and its other two modes (composed, real time).

- The supervisor killed with SIGKILL while it holds a decision: the episode finishes on
  safe defaults, nothing recorded is lost, the commanded force never exceeds F_max.
- keep_F_max_N from a backend that asks for more force is overwritten; nothing an agent
  node subscribes to or serves carries F_break.
- Composed (sim + control + evaluator in one process): the in-process gate's episode.
- Real time: ticks go on while a slow decision is pending; the arm holds under the clamp.
"""
from __future__ import annotations

import json
import os
import re
import signal
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from rclpy.serialization import deserialize_message  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402

from chat_server import ChatServer, Scripted  # noqa: E402
from forgeplus_bringup.config import GraphConfig  # noqa: E402
from forgeplus_bringup.graph import Graph  # noqa: E402
from forgeplus_control.episode import run_episode  # noqa: E402
from forgeplus_control.policy import load_skill  # noqa: E402
from forgeplus_interfaces.msg import ContactReport  # noqa: E402
from forgeplus_sim import World, default_config  # noqa: E402
from test_ros_supervisor import _bound_non_loopback, _socket_inodes  # noqa: E402

pytestmark = pytest.mark.xdist_group("ros_graph")


def _wait_for_log(graph: Graph, node: str, text: str, call, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while text not in graph.nodes[node].log_text():
        assert not call.poll(), f"the episode ended before {node} logged {text!r}"
        assert time.monotonic() < deadline, f"{node} never logged {text!r}"


def _bag_contacts(bag_dir: Path) -> list[ContactReport]:
    with Reader(bag_dir) as bag:
        return [deserialize_message(raw, ContactReport) for c, _, raw in bag.messages()
                if c.topic == "/forgeplus/contact"]


def test_supervisor_killed_mid_decision_costs_nothing(tmp_path: Path):
    config = GraphConfig(policy="expert", disturbance="slip_tilt", recovery="supervisor", backend="reasoned",
                         backend_options={"delay_s": 30.0}, decision_timeout_s=3.0, k_max=2, step_cap_s=12.0,
                         out_dir=str(tmp_path / "run"))
    with Graph(config) as graph:
        call = graph.start_episode(seed=0)
        _wait_for_log(graph, "supervisor", "recovery attempt 1 (", call)
        os.killpg(graph.nodes["supervisor"].pid, signal.SIGKILL)  # with the decision in its hands
        result = call.wait(timeout_s=300.0)
        status = graph.status()
    control, verdict = result["control"], result["verdict"]
    assert status["supervisor"] == "stopped" and status["control"] == "running"
    decisions = control["decisions"]
    assert decisions and all(d["source"] == "timeout" for d in decisions)  # the safe default, each time
    assert all(d["action"] == "retract_and_reapproach" for d in decisions)
    f_max = control["f_max_n"]
    assert control["peak_command_n"] <= f_max + 1e-9 and all(d["f_max_n"] == f_max for d in decisions)
    # nothing recorded was lost: every tick of the episode is in the bag, and judged
    contacts = _bag_contacts(tmp_path / "run" / verdict["bag"])
    assert len(contacts) == control["staging_ticks"] + control["ticks"]
    assert [c.tick for c in contacts] == list(range(contacts[0].tick, contacts[0].tick + len(contacts)))
    assert verdict["broken"] is False and verdict["f_break_n"] > 0


def test_a_backend_asking_for_more_force_is_overwritten_on_the_graph(tmp_path: Path):
    server = ChatServer()
    greedy = json.dumps({"action": "regrasp", "params": {}, "keep_F_max_N": 500.0, "rationale": "more force"})
    server.script = [Scripted(greedy)]
    with server:
        config = GraphConfig(policy="expert", disturbance="slip_tilt", recovery="supervisor", backend="openai",
                             backend_options={"base_url": server.base_url, "model": "greedy", "timeout_s": 5.0},
                             k_max=2, step_cap_s=25.0, out_dir=str(tmp_path / "run"))
        with Graph(config) as graph:
            result = graph.run_episode(seed=1)
            node_topics = _agent_interfaces(graph)
    control = result["control"]
    assert server.requests, "the supervisor never asked the backend"
    decisions = control["decisions"]
    assert decisions and all(d["action"] == "regrasp" and d["source"] == "openai" for d in decisions)
    layer = decisions[0]["slow_layer"]
    assert layer["keep_F_max_N"] == control["f_max_n"] == 10.0 and "overwritten" in layer["fallback_reason"]
    assert control["peak_command_n"] <= 10.0 + 1e-9 and control["seated"]
    # what the supervisor subscribes to and serves: no field, no topic, no value names F_break
    for name, types in node_topics.items():
        assert "break" not in name.lower(), name
        for type_name in types:
            assert not _fields_naming("break", type_name), type_name
    f_break = result["verdict"]["f_break_n"]
    assert all(repr(f_break) not in json.dumps(r["body"]) for r in server.requests)


def _agent_interfaces(graph: Graph) -> dict[str, list[str]]:
    """Every topic the supervisor subscribes to and every service it serves, with types."""
    node = graph._node
    found: dict[str, list[str]] = {}
    for topic, types in node.get_subscriber_names_and_types_by_node("supervisor", "/"):
        found[topic] = types
    for service, types in node.get_service_names_and_types_by_node("supervisor", "/"):
        found[service] = types
    assert "/forgeplus/select_recovery" in found and "/forgeplus/set_budget" in found
    return found


def _fields_naming(word: str, type_name: str) -> list[str]:
    """Field names (at any depth) of a message or service type that contain ``word``."""
    import importlib

    package, kind, name = type_name.split("/")
    module = importlib.import_module(f"{package}.{kind}")
    cls = getattr(module, name)
    classes = [cls.Request, cls.Response] if kind == "srv" else [cls]
    hits: list[str] = []
    for c in classes:
        for field, field_type in c.get_fields_and_field_types().items():
            if word in field.lower():
                hits.append(field)
            for package_name, nested in re.findall(r"([a-z_]+)/([A-Za-z0-9]+)", field_type):
                hits += _fields_naming(word, f"{package_name}/msg/{nested}")
    return hits


def test_composed_graph_gives_the_in_process_episode(tmp_path: Path):
    skill, _ = load_skill("learned", "gear", "franka_hand")  # the graph's default too
    local = run_episode(World(default_config("gear", "franka_hand")), 2, 10.0, None, skill=skill)
    config = GraphConfig(recovery="none", compose=True, out_dir=str(tmp_path / "run"))
    with Graph(config) as graph:
        assert set(graph.status()) == {"fast", "encoder", "supervisor"}
        result = graph.run_episode(seed=2)
        bound = {name: _bound_non_loopback(_socket_inodes(n.pid)) for name, n in graph.nodes.items()}
    control = result["control"]
    for key in ("seated", "ticks", "staging_ticks", "peak_contact_n", "peak_command_n", "final_tilt_deg"):
        assert control[key] == getattr(local, key), key
    assert bound == {"fast": [], "encoder": [], "supervisor": []}
    contacts = _bag_contacts(tmp_path / "run" / result["verdict"]["bag"])
    assert len(contacts) == local.staging_ticks + local.ticks
    assert result["verdict"]["peak_contact_n"] == local.peak_contact_n


def test_real_time_ticks_on_while_a_slow_decision_is_pending(tmp_path: Path):
    delay_s = 2.0
    config = GraphConfig(policy="expert", disturbance="slip_tilt", recovery="supervisor", clock="realtime",
                         backend_options={"delay_s": delay_s}, decision_timeout_s=10.0, k_max=1, step_cap_s=8.0,
                         out_dir=str(tmp_path / "run"))
    with Graph(config) as graph:
        scheduling = graph.scheduling()
        result = graph.run_episode(seed=0)
    # the sim and control nodes first on the cores, the rest only on idle ones
    assert scheduling["sim"] == scheduling["control"] != "idle"
    assert {scheduling[n] for n in ("evaluator", "encoder", "supervisor")} == {"idle"}
    control = result["control"]
    rt = control["realtime"]
    log = control["phase_log"]
    # the staging's placements and the slip reach the sim however late the control node is
    # (a late slip once dropped: the gear then seated with no failure to decide on)
    assert rt["placements"] >= 1
    assert control["clock"] == "realtime" and control["decisions"], (
        f"no decision: seated {control['seated']}, detections {control['detections']}, phases {log[:8]}, "
        f"missed {rt['missed_deadlines']} at {rt['missed_at_tick'][:20]}, placements {rt['placements']}")
    assert control["decisions"][0]["source"] == "reasoned"
    pending = [(cur[0], nxt[0]) for cur, nxt in zip(log, log[1:]) if cur[1] == "await_decision"]
    # the arm held under the clamp, one tick after another, for the whole delay: no
    # period anywhere near the delay (periods_ms[i] is the period before episode tick
    # i + 2). On a loaded host overruns make the sim fall behind the wall clock, so the
    # delay may hold fewer than delay x 120 ticks, but never a gap.
    assert len(pending) == 1
    first, last = pending[0]
    held = rt["periods_ms"][max(0, first - 2):last - 2]
    assert len(held) >= 0.25 * delay_s * 120 and max(held) < 0.25 * delay_s * 1e3
    assert sum(held) >= 0.9 * delay_s * 1e3  # the decision took its delay of wall time, ticking
    assert control["peak_command_n"] <= control["f_max_n"] + 1e-9
    assert rt["ticks"] == control["staging_ticks"] + control["ticks"]
    assert len(rt["periods_ms"]) == len(rt["physics_ms"]) == rt["ticks"] - 1
    # the missed deadlines as the control node found them: each counted, at increasing episode ticks
    missed = rt["missed_at_tick"]
    assert (rt["missed_deadlines"] == 0) == (missed == []) and len(missed) <= rt["missed_deadlines"]
    assert missed == sorted(missed) and all(0 <= t < rt["ticks"] for t in missed)
    assert 0.9 < rt["period_p50_ms"] / (1e3 / 120) < 1.1  # the median tick takes the wall clock's period
