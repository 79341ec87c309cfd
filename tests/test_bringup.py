"""Bringup: the graph from a configuration, status, clean stop, per-node logs, and a live
swap of the supervisor in the middle of a run, with nothing recorded lost."""
from __future__ import annotations

import functools
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from forgeplus_bringup.errors import BringupError  # noqa: E402
from forgeplus_bringup.config import GraphConfig, load_config  # noqa: E402
from forgeplus_bringup.graph import Graph  # noqa: E402
from forgeplus_eval import replay  # noqa: E402
from forgeplus_bringup.process import BEHIND_NICE, REALTIME_PRIORITY, NodeProcess, _in_child, scheduling_of  # noqa: E402

pytestmark = pytest.mark.xdist_group("ros_graph")


def test_config_errors_name_the_valid_keys(tmp_path: Path):
    bad = tmp_path / "g.yaml"
    bad.write_text("gripper: robotiq_2f140\nbakend: reasoned\n")
    with pytest.raises(ValueError, match="unknown key.*bakend.*valid keys:.*backend"):
        load_config(bad)
    good = tmp_path / "ok.yaml"
    good.write_text("gripper: robotiq_2f140\ndisturbance: slip\n")
    assert load_config(good).gripper == "robotiq_2f140"


@pytest.mark.parametrize("yaml_text, message", [
    ("k_max: many\n", r"k_max: .*valid integer.*got 'many'"),
    ("gripper: robotiq_2f85\n", r"gripper: Input should be 'franka_hand' or 'robotiq_2f140' \(got 'robotiq_2f85'\)"),
    ("backend: gpt\n", r"backend: Input should be 'reasoned', 'reasoned_v2', 'openai', 'ollama', 'vision_proxy', 'rules' or "
                       r"'press_harder'"),
    ("f_max: 500\n", r"f_max: Input should be less than or equal to 120"),
    ("disturbance: rim_wedge\n", r"disturbance 'rim_wedge' is not one of none, slip, slip_tilt, tilt, grasp_offset, "
                                 r"aim_error, stall for the gear"),
    ("task: bottle\nobject_class: abs_gear\n", r"object_class 'abs_gear' is not one of glass_bottle, robust_bottle"),
    ("compose: true\nclock: realtime\n", r"the real-time clock runs on the split graph"),
])
def test_config_errors_name_the_field_the_value_and_the_choices(tmp_path: Path, yaml_text: str, message: str):
    path = tmp_path / "g.yaml"
    path.write_text(yaml_text)
    with pytest.raises(BringupError, match=message):
        load_config(path)


@pytest.mark.parametrize("scheduling", ["normal", "realtime", "behind", "background"])
def test_a_node_process_gets_its_scheduling(scheduling: str):
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"],
                             preexec_fn=functools.partial(_in_child, scheduling))
    try:
        got = scheduling_of(child.pid)
    finally:
        child.kill()
        child.wait()
    ours = scheduling_of(os.getpid())
    if scheduling == "normal":
        assert got == ours
    elif scheduling == "background":
        assert got == "idle"
    elif scheduling == "behind":
        nice = os.getpriority(os.PRIO_PROCESS, os.getpid())
        assert got == f"other nice {min(nice + BEHIND_NICE, 19)}"
    else:  # SCHED_FIFO where permitted, else nice -10, else as the parent
        assert got in (f"fifo {REALTIME_PRIORITY}", "other nice -10", ours)


def test_an_unknown_scheduling_names_the_valid_ones(tmp_path: Path):
    with pytest.raises(ValueError, match="unknown scheduling 'fast'; valid: normal, realtime, behind, background"):
        NodeProcess("sim", "forgeplus_sim.sim_node", {}, tmp_path, scheduling="fast")


def test_live_supervisor_swap_mid_run(tmp_path: Path):
    config = GraphConfig(policy="expert", gripper="franka_hand", disturbance="slip_tilt", recovery="supervisor", k_max=2,
                         step_cap_s=20.0, decision_timeout_s=5.0, out_dir=str(tmp_path / "run"))
    with Graph(config) as graph:
        assert set(graph.status().values()) == {"running"}
        first = graph.run_episode(seed=0)
        # swapped while the second episode runs. The new supervisor's backend points at
        # a server that is not there: every decision it gives is the safe default, which
        # shows who answered; a decision asked while no supervisor was up times out
        in_flight = graph.start_episode(seed=1)
        graph.swap_supervisor("openai", {"base_url": "http://127.0.0.1:9/v1", "retries": 0, "timeout_s": 1.0})
        assert not in_flight.poll(), "the episode ended before the swap was done"
        second = in_flight.wait()
        assert set(graph.status().values()) == {"running"}
    assert [d["action"] for d in first["control"]["decisions"]] == ["retract_and_reapproach", "regrasp"]
    assert first["control"]["decisions"][0]["slow_layer"]["backend"] == "reasoned"
    swapped = second["control"]["decisions"]
    assert swapped and all(d["source"] == "timeout" or (d["slow_layer"]["backend"] == "openai"
                                                        and not d["slow_layer"]["valid"]) for d in swapped)
    assert any(d["source"] == "openai" for d in swapped)  # the new node answered in the same episode
    assert all(d["action"] == "retract_and_reapproach" and d["f_max_n"] == 10.0 for d in swapped)
    index = [json.loads(x) for x in (tmp_path / "run" / "episodes.jsonl").read_text().splitlines()]
    assert [i["seed"] for i in index] == [0, 1] and all((tmp_path / "run" / i["bag"] / "metadata.yaml").exists()
                                                        for i in index)
    logs = tmp_path / "run" / "logs"
    assert {p.stem for p in logs.glob("*.log")} == {"evaluator", "sim", "encoder", "supervisor", "control"}
    assert "backend openai" in (logs / "supervisor.log").read_text()  # the log kept both supervisors

    # replayed from the bags alone: complete, the verdicts agree, the decisions are the episodes'
    assert replay.main([str(tmp_path / "run"), "--out", str(tmp_path / "replay"), "--series"]) == 0
    replayed = json.loads((tmp_path / "replay" / "replay.json").read_text())
    assert [r["seed"] for r in replayed] == [0, 1] and all(r["ok"] and len(r["checks"]) == 5 for r in replayed)
    for r, episode in zip(replayed, (first, second)):
        control = episode["control"]
        assert r["ticks"] == control["ticks"] + control["staging_ticks"]
        assert r["decisions"] == [d["action"] for d in control["decisions"]]
        assert r["peak_contact_n"] == episode["verdict"]["peak_contact_n"] and r["broken"] is False
        assert r["peak_command_n"] <= r["f_max_n"] + 1e-9 and r["phase_ticks"]["expert"] > 0
    series = (tmp_path / "replay" / "series" / f"run__{Path(replayed[0]['bag']).name}_ticks.csv").read_text().splitlines()
    assert len(series) == replayed[0]["ticks"] + 1 and series[0].startswith("tick,time_s,phase")


def test_a_claimed_domain_is_never_handed_to_another_process():
    import fcntl

    from forgeplus_bringup.ros_env import _LOCK_DIR, domain_id_for_run, release_domain

    mine = [domain_id_for_run() for _ in range(3)]
    assert len(set(mine)) == 3
    others = subprocess.run([sys.executable, "-c", "from forgeplus_bringup.ros_env import domain_id_for_run as d; "
                             "print(*[d() for _ in range(20)])"], capture_output=True, text=True, check=True)
    assert not set(mine) & {int(v) for v in others.stdout.split()}
    for domain in mine:
        release_domain(domain)
        fd = os.open(_LOCK_DIR / f"{domain}.lock", os.O_RDWR)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # free again: this would raise if still held
        finally:
            os.close(fd)


def test_a_partial_graph_names_the_nodes_it_may_start(tmp_path: Path):
    from forgeplus_bringup.config import GraphConfig
    from forgeplus_bringup.errors import BringupError
    from forgeplus_bringup.graph import Graph

    with pytest.raises(BringupError, match="no node 'planner' in this graph; its nodes: evaluator, sim, encoder, "
                                           "supervisor, control"):
        Graph(GraphConfig(out_dir=str(tmp_path)), only=("sim", "planner"))
    with pytest.raises(BringupError, match="its nodes: fast, encoder, supervisor"):
        Graph(GraphConfig(compose=True, out_dir=str(tmp_path)), only=("sim",))
    from forgeplus_bringup.graph import NODES_COMPOSED, NODES_SPLIT

    for compose, names in ((False, NODES_SPLIT), (True, NODES_COMPOSED)):
        whole = Graph(GraphConfig(compose=compose, out_dir=str(tmp_path)))
        whole.stop()  # gives back the domain it claimed
        assert tuple(whole.nodes) == names
    graph = Graph(GraphConfig(out_dir=str(tmp_path)), only=("supervisor",))
    graph.stop()
    assert list(graph.nodes) == ["supervisor"]


def test_a_graph_not_discovered_in_time_has_the_bringup_node_rejoin_and_then_works(tmp_path: Path):
    # a service no node serves keeps the graph from coming up: the bringup node rejoins the
    # domain every rejoin_after_s until the timeout, which names the rejoins; once the graph's
    # own services are all that is waited for, the rejoined node finds them and calls them
    from forgeplus_bringup.config import GraphConfig
    from forgeplus_bringup.graph import Graph

    with Graph(GraphConfig(out_dir=str(tmp_path)), only=("supervisor",)) as graph:
        served = graph._services
        graph._services = (*served, "/forgeplus/never_served")
        with pytest.raises(TimeoutError, match=r"within 3 s \([23] rejoin\(s\) of the bringup node\)"):
            graph.wait_until_up(timeout_s=3.0, rejoin_after_s=1.0)
        assert graph.rejoins in (2, 3)
        graph._services = served
        graph.wait_until_up(timeout_s=30.0)
        assert graph.set_budget("abs_gear")["f_max_n"] > 0
