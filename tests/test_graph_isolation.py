"""Graphs that cannot hear each other: every graph holds the machine-wide claim of its DDS
domain (an explicit ``domain_id`` included), an automatic domain with foreign nodes on it is
skipped, an answer that is not the episode asked for is never a result, and the bringup
process stops its graph in order on SIGTERM, SIGINT and SIGHUP, and takes it along on SIGKILL."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from forgeplus_bringup.config import GraphConfig  # noqa: E402
from forgeplus_bringup.errors import BringupError, EpisodeMismatch  # noqa: E402
from forgeplus_bringup.graph import PROBE_S, Graph  # noqa: E402
from forgeplus_bringup.process import NodeProcess  # noqa: E402
from forgeplus_bringup.ros_env import (_DOMAIN_LO, claim_domain, confined_env,  # noqa: E402
                                       domain_id_for_run, release_domain)

pytestmark = pytest.mark.xdist_group("ros_graph")

ROOT = Path(__file__).resolve().parents[1]


def _free_domain() -> int:
    """A domain no process holds now (claimed, then given back for the test to use)."""
    domain = domain_id_for_run()
    release_domain(domain)
    return domain


def _children(pid: int) -> list[int]:
    """The live child processes of ``pid`` (from /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                out.append(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _wait_for_log(node: NodeProcess, text: str, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while text not in node.log_text() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert text in node.log_text(), node.log_text()[-2000:]


def _start_bringup(tmp_path: Path, domain: int, *, ignore_sigint: bool = False) -> tuple[subprocess.Popen[str], int]:
    """``python -m forgeplus_bringup.graph --config`` of a composed graph on ``domain``, up; its node pids."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    config = tmp_path / "graph.yaml"
    config.write_text(f"compose: true\ndomain_id: {domain}\nout_dir: {tmp_path / 'out'}\n")

    def child() -> None:
        if ignore_sigint:  # as a non-interactive shell starts a background job
            signal.signal(signal.SIGINT, signal.SIG_IGN)

    proc = subprocess.Popen([sys.executable, "-m", "forgeplus_bringup.graph", "--config", str(config)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
                            preexec_fn=child)
    assert proc.stdout is not None
    lines = []
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        lines.append(line)
        if line.startswith("graph up") or not line:
            break
    assert lines[-1].startswith("graph up"), f"exit code {proc.poll()}: {''.join(lines)}"
    return proc, len(_children(proc.pid))


def test_an_explicit_domain_is_claimed_and_a_second_graph_on_it_is_refused(tmp_path: Path):
    domain = _free_domain()
    first = Graph(GraphConfig(domain_id=domain, out_dir=str(tmp_path / "a")), only=("supervisor",))
    try:
        with pytest.raises(BringupError, match=rf"ROS domain {domain} is in use by another graph.*choose another"):
            Graph(GraphConfig(domain_id=domain, out_dir=str(tmp_path / "b")), only=("supervisor",))
        # from another process: the holder is named
        other = subprocess.run([sys.executable, "-c", "from forgeplus_bringup.ros_env import claim_domain; "
                                f"claim_domain({domain})"], capture_output=True, text=True, cwd=ROOT)
        assert other.returncode != 0
        assert f"ROS domain {domain} is in use by another graph: pid {os.getpid()}" in other.stderr
        # and no automatic claim hands it out, not even one whose search starts at it (claiming the
        # whole range to show this starved every other process's graphs, and a claim that failed
        # midway kept them all: the 'every ROS domain is claimed' failures of CI beside sweeps)
        automatic = domain_id_for_run(seed=domain - _DOMAIN_LO)
        release_domain(automatic)
        assert automatic != domain
    finally:
        first.stop()
    claim_domain(domain)  # given back by stop()
    release_domain(domain)


def test_the_graph_executable_refuses_a_domain_in_use(tmp_path: Path):
    domain = _free_domain()
    claim_domain(domain)
    try:
        config = tmp_path / "g.yaml"
        config.write_text(f"domain_id: {domain}\nout_dir: {tmp_path}\n")
        run = subprocess.run([sys.executable, "-m", "forgeplus_bringup.graph", "--config", str(config)],
                             capture_output=True, text=True, cwd=ROOT, timeout=120)
    finally:
        release_domain(domain)
    assert run.returncode == 2
    assert f"error: ROS domain {domain} is in use by another graph: pid {os.getpid()}" in run.stderr


def test_an_automatic_domain_with_foreign_nodes_is_skipped_and_a_graph_joined_later_is_caught(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """Fast nodes started on a domain without any claim (another tool's, or a graph of an older
    version) hold domain D; a graph whose automatic claim lands on D skips it for another. Then the
    same foreign nodes join the graph's own domain after it came up: its next episode is not
    taken (EpisodeMismatch), never a result."""
    import forgeplus_bringup.graph as graph_module

    foreign = _free_domain()
    intruder = NodeProcess("intruder", "forgeplus_eval.composed", confined_env(foreign), tmp_path / "intruder",
                           {"task": "gear", "out_dir": str(tmp_path / "intruder"), "graph_id": "not-yours"})
    intruder.start()
    claims = iter([foreign])

    def first_the_foreign_domain() -> int:  # the graph's first automatic claim is D, then any free one
        domain = next(claims, None)
        if domain is None:
            return domain_id_for_run()
        claim_domain(domain)
        return domain

    monkeypatch.setattr(graph_module, "domain_id_for_run", first_the_foreign_domain)
    graph = None
    try:
        _wait_for_log(intruder, "control up")
        graph = Graph(GraphConfig(compose=True, out_dir=str(tmp_path / "graph")))
        assert graph.domain_id == foreign
        graph.start()
        assert graph.domain_id != foreign
        assert [d for d, _ in graph.skipped_domains] == [foreign]
        assert "/fast" in graph.skipped_domains[0][1]  # the intruder's nodes, named
        assert graph.run_episode(seed=3)["verdict"]["run_id"]
        # now foreign nodes join this graph's domain
        intruder.stop()
        intruder = NodeProcess("intruder2", "forgeplus_eval.composed", confined_env(graph.domain_id),
                               tmp_path / "intruder", {"task": "gear", "out_dir": str(tmp_path / "intruder2"),
                                                       "graph_id": "not-yours"})
        intruder.start()
        _wait_for_log(intruder, "control up")
        time.sleep(PROBE_S)  # discovered, as the probe would have
        with pytest.raises(EpisodeMismatch, match="not the episode asked for|another graph is on ROS domain"):
            graph.run_episode(seed=4)
    finally:
        intruder.stop()
        if graph is not None:
            graph.stop()


@pytest.mark.parametrize("how", ["SIGTERM", "SIGINT", "SIGKILL"])
def test_the_bringup_process_takes_its_nodes_along(tmp_path: Path, how: str):
    """SIGTERM and SIGINT (this one also when it came in ignored, as in a background job of a
    non-interactive shell): the orderly stop, its ``stopped:`` line, every node gone within 5 s.
    SIGKILL: no stop of its own, yet every node gone within 5 s (the parent-death signal)."""
    proc, n = _start_bringup(tmp_path, _free_domain(), ignore_sigint=how == "SIGINT")
    nodes = _children(proc.pid)
    assert n == 3 and len(nodes) == 3  # fast, encoder, supervisor
    t0 = time.monotonic()
    proc.send_signal(getattr(signal, how))
    try:
        out, _ = proc.communicate(timeout=30)
    finally:
        proc.kill()
    while any(_alive(p) for p in nodes) and time.monotonic() - t0 < 10.0:
        time.sleep(0.05)
    gone_s = time.monotonic() - t0
    assert not any(_alive(p) for p in nodes), f"nodes left after {gone_s:.1f} s"
    assert gone_s < 5.0, gone_s
    if how == "SIGKILL":
        assert proc.returncode == -signal.SIGKILL
    else:
        assert proc.returncode == 0, out
        assert f"stopping ({how})" in out and "stopped: {" in out, out


def test_a_seated_and_broken_episode_is_no_success_anywhere(tmp_path: Path):
    """Franka hand, ABS, seed 7700 at F_max 120 N (the learned skill presses to ~56 N): the gear
    seats and breaks.
    The evaluator's record, the sweep's episodes and records, and the gate's report all say
    success false; seats are counted as ``seated``."""
    out = tmp_path / "sweep"
    run = subprocess.run([sys.executable, "-m", "forgeplus_eval.sweep", "--disturbance", "none", "--recovery", "none",
                          "--budget", "no_ceiling", "--episodes", "1", "--seed", "7700", "--workers", "1",
                          "--out", str(out)], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    doc = json.loads((out / "sweep.json").read_text())
    [episode] = doc["episodes"]
    assert episode["verdict"]["broken"] and episode["verdict"]["completed"]
    assert episode["success"] is False and episode["verdict"]["success"] is False
    [row] = doc["cells"]
    assert (row["success"], row["seated"], row["breaks"]) == (0, 1, 1)
    [line] = (out / row["cell"] / "episodes.jsonl").read_text().splitlines()
    assert json.loads(line)["success"] is False
    [record] = [json.loads(x) for x in (out / "journal.jsonl").read_text().splitlines()]
    assert "success" not in record["control"] and record["control"]["completed"] is True
    gate = tmp_path / "gate.json"
    g = subprocess.run([sys.executable, "-m", "forgeplus_eval.gate", "--disturbance", "none", "--f-max", "120",
                        "--episodes", "1", "--seed", "7700", "--json", str(gate)], capture_output=True, text=True,
                       cwd=ROOT, timeout=600)
    assert g.returncode == 0, g.stderr[-2000:]
    report = json.loads(gate.read_text())
    assert report["episodes"][0]["broken"] and report["episodes"][0]["success"] is False
    assert (report["totals"]["success"], report["totals"]["seated"], report["totals"]["breaks"]) == (0, 1, 1)
    assert "successes" not in report["totals"]


def _episodes(out: Path) -> list[tuple[object, ...]]:
    doc = json.loads((out / "sweep.json").read_text())
    return [(e["cell"], e["seed"], e["success"], e["verdict"]["broken"], e["verdict"]["peak_contact_n"],
             tuple(e["decisions"]), e["verdict"]["bag"]) for e in doc["episodes"]]


def test_a_sweep_beside_a_user_graph_on_an_explicit_domain_gets_its_own_episodes(tmp_path: Path):
    """The case of issue 24: a graph from a YAML file on a domain of the user's choosing, left
    running, and a sweep on a pool of two workers beside it. The sweep's episodes are those of
    the same sweep run alone, and the user's graph runs no episode."""
    user, _ = _start_bringup(tmp_path / "user", _free_domain())
    args = ["--disturbance", "none", "--recovery", "none", "--episodes", "2", "--seed", "7500"]
    try:
        beside = subprocess.run([sys.executable, "-m", "forgeplus_eval.sweep", *args, "--workers", "2",
                                 "--out", str(tmp_path / "beside")], capture_output=True, text=True, cwd=ROOT,
                                timeout=900)
    finally:
        user.send_signal(signal.SIGTERM)
        user.communicate(timeout=30)
    assert beside.returncode == 0, beside.stderr[-3000:]
    assert not (tmp_path / "user" / "out" / "episodes.jsonl").exists()  # asked for nothing, ran nothing
    alone = subprocess.run([sys.executable, "-m", "forgeplus_eval.sweep", *args, "--workers", "1",
                            "--out", str(tmp_path / "alone")], capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert alone.returncode == 0, alone.stderr[-3000:]
    assert _episodes(tmp_path / "beside") == _episodes(tmp_path / "alone")
    assert len(_episodes(tmp_path / "alone")) == 2
    for out in (tmp_path / "beside", tmp_path / "alone"):  # bag folder and bag file agree
        for bag in (out / "supervisor-none-franka_hand-abs_gear-none").glob("ep_*"):
            assert [f.name for f in bag.glob("*.mcap")] == [f"{bag.name}.mcap"]
