"""Sweeps across workers, on the real graph:

- the same small sweep serially, with ``--workers 2`` and on ``--ray local`` gives the same
  episodes (seeds, outcomes, peaks, decisions) and the same merged tables;
- a Ray worker, or a pool worker, SIGKILLed mid-shard costs a retry of the shard: every
  episode once, its bag readable;
- the sim node SIGKILLed during a sweep's second episode: noticed at once, the episode lost
  to the infrastructure and rerun on a restarted graph, the sweep goes on;
- a shard that fails for good (no restarts left) is named with its error, the rest finish;
- a driver killed mid-sweep is continued by ``--resume``: every episode once;
- no process of a Ray sweep (Ray's own and the graphs') opens a socket off loopback.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from records import measured

pytest.importorskip("rclpy")
pytest.importorskip("ray")

from rosbags.rosbag2 import Reader  # noqa: E402

from forgeplus_eval import sweep  # noqa: E402
from test_ros_supervisor import _socket_inodes  # noqa: E402

pytestmark = pytest.mark.xdist_group("ros_graph")

SMALL = ["--recovery", "supervisor", "--disturbance", "none", "slip_tilt", "--episodes", "2", "--seed", "7200",
         "--step-cap-s", "12"]


def _stable(out: Path) -> dict[str, object]:
    """What must not depend on who ran the shards: every episode, every row, the tables."""
    body = json.loads((out / "sweep.json").read_text())
    return {"episodes": measured(body["episodes"]), "cells": body["cells"], "md": (out / "sweep.md").read_text(),
            "csv": (out / "sweep.csv").read_text(), "lost": body["lost_to_infrastructure"],
            "failed": body["failed_shards"]}


def test_serial_pool_and_ray_give_the_same_episodes_and_tables(tmp_path: Path):
    runs = {"serial": ["--workers", "1"], "pool": ["--workers", "2"], "ray": ["--workers", "2", "--ray", "local"]}
    for name, how in runs.items():
        assert sweep.main([*SMALL, *how, "--out", str(tmp_path / name)]) == 0
    serial = _stable(tmp_path / "serial")
    assert [(e["cell"].split("abs_gear-")[1], e["seed"]) for e in serial["episodes"]] == [  # type: ignore[index]
        ("none", 7200), ("none", 7201), ("slip_tilt", 7200), ("slip_tilt", 7201)]
    assert serial["lost"] == [] and serial["failed"] == []
    for name in ("pool", "ray"):
        assert _stable(tmp_path / name) == serial, name
    for name in runs:  # the same bag layout, each bag where its index says
        for cell in json.loads((tmp_path / name / "sweep.json").read_text())["cells"]:
            index = [json.loads(x) for x in (tmp_path / name / cell["cell"] / "episodes.jsonl").read_text().splitlines()]
            assert [i["bag"] for i in index] == ["ep_0001_seed7200", "ep_0002_seed7201"]
            assert all((tmp_path / name / cell["cell"] / i["bag"] / "metadata.yaml").exists() for i in index)


class _Sweep:
    """``python -m forgeplus_eval.sweep`` as a process of its own, its progress lines read as they come."""

    def __init__(self, args: list[str]) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "forgeplus_eval.sweep", *args], stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.append(line)

    def wait_for(self, text: str, timeout_s: float = 240.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not any(text in line for line in self.lines):
            assert self.proc.poll() is None, f"the sweep ended before {text!r}:\n{''.join(self.lines)}"
            assert time.monotonic() < deadline, f"no {text!r} within {timeout_s} s:\n{''.join(self.lines)}"
            time.sleep(0.05)

    def finish(self, timeout_s: float = 600.0) -> int:
        self.proc.wait(timeout=timeout_s)
        self._reader.join(timeout=10.0)
        return self.proc.returncode


def _descendants(pid: int) -> list[int]:
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    found, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.append(child)
            todo.append(child)
    return found


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def _kill_descendant(root: int, marker: str) -> int:
    """SIGKILL the one process under ``root`` whose command line holds ``marker``; its pid."""
    matches = [p for p in _descendants(root) if marker in _cmdline(p)]
    assert len(matches) == 1, f"{marker!r}: {[(p, _cmdline(p)) for p in _descendants(root)]}"
    os.kill(matches[0], signal.SIGKILL)
    return matches[0]


def _every_episode_once(out: Path, seeds: list[int]) -> dict[str, object]:
    body = json.loads((out / "sweep.json").read_text())
    assert [e["seed"] for e in body["episodes"]] == seeds
    journal = [json.loads(x) for x in (out / "journal.jsonl").read_text().splitlines()]
    assert sorted(r["seed"] for r in journal) == seeds  # once each
    for record in journal:  # each bag whole: readable, with every message its index counted
        with Reader(out / record["bag"]) as bag:
            counts: dict[str, int] = {}
            for connection, _, _ in bag.messages():
                counts[connection.topic] = counts.get(connection.topic, 0) + 1
        assert counts == record["verdict"]["messages"] and counts["/forgeplus/contact"] > 100
    return dict(body)


def test_a_ray_worker_killed_mid_shard_costs_a_retry_of_it(tmp_path: Path):
    out = tmp_path / "ray"
    run = _Sweep(["--recovery", "none", "--disturbance", "none", "--episodes", "3", "--seed", "7200",
                  "--ray", "local", "--workers", "1", "--shard-size", "3", "--out", str(out)])
    run.wait_for("] seed 7200: ")  # the shard's first episode is done, the second running
    _kill_descendant(run.proc.pid, "forgeplus_shard")  # the Ray worker process running the shard
    assert run.finish() == 0, "".join(run.lines)
    body = _every_episode_once(out, [7200, 7201, 7202])
    assert body["retried_shards"] == {"supervisor-none-franka_hand-abs_gear-none.seeds7200-7202": 1}
    assert body["failed_shards"] == [] and body["lost_to_infrastructure"] == []
    assert sum("] seed 7200: " in line for line in run.lines) == 2  # run again from the shard's start


def test_a_pool_worker_killed_mid_shard_costs_a_retry_of_it(tmp_path: Path):
    out = tmp_path / "pool"
    # one shard: the pool starts one worker of the two (--workers 1 would run it serially)
    run = _Sweep(["--recovery", "none", "--disturbance", "none", "--episodes", "3", "--seed", "7200",
                  "--workers", "2", "--shard-size", "3", "--out", str(out)])
    run.wait_for("] seed 7200: ")
    _kill_descendant(run.proc.pid, "forgeplus_eval.shard_worker")
    assert run.finish() == 0, "".join(run.lines)
    body = _every_episode_once(out, [7200, 7201, 7202])
    assert body["retried_shards"] == {"supervisor-none-franka_hand-abs_gear-none.seeds7200-7202": 1}
    assert any("worker lost, retry 1: the worker process died (killed by signal 9)" in line for line in run.lines)


def test_the_sim_node_killed_mid_episode_is_rerun_and_the_sweep_goes_on(tmp_path: Path):
    out = tmp_path / "split"
    # a tilted slip and no recovery: each episode runs to its 12 s cap, a few seconds of wall time
    run = _Sweep(["--recovery", "none", "--disturbance", "slip_tilt", "--episodes", "3", "--seed", "7200",
                  "--step-cap-s", "12", "--graph", "split", "--workers", "1", "--out", str(out)])
    run.wait_for("] seed 7200: ")
    time.sleep(1.0)  # into the second episode
    _kill_descendant(run.proc.pid, "forgeplus_sim.sim_node")
    assert run.finish() == 0, "".join(run.lines)
    body = _every_episode_once(out, [7200, 7201, 7202])
    lost: list[dict[str, str]] = body["lost_to_infrastructure"]  # type: ignore[assignment]
    # the kill: noticed as the process that died, not as a timeout waiting for its answer, once
    killed = [x for x in lost if "sim (exit code -9) died" in x["error"]]
    assert [x["seed"] for x in killed] == [7201] and "died during episode seed 7201" in killed[0]["error"]
    # a graph that does not come up is lost too and started again (seen twice in CI, once for the first
    # graph: its nodes were up within 3 s, the driver's discovery did not see them for 90 s; cause open)
    assert all("did not come up" in x["error"] for x in lost if x not in killed)
    assert any("seed 7201 LOST to the infrastructure" in line for line in run.lines)
    graphs = sorted(p.parent.parent.name for p in (out / "shards").glob("serial.*/graph*/logs/sim.log"))
    assert graphs == [f"graph{k}" for k in range(len(lost) + 1)]  # every graph's logs kept


def test_a_shard_that_fails_for_good_is_named_and_the_rest_finish(tmp_path: Path):
    out = tmp_path / "failing"
    # no restarts allowed: the sim killed in the first cell fails its shard for good
    run = _Sweep(["--recovery", "none", "--disturbance", "slip_tilt", "none", "--episodes", "2", "--seed", "7200",
                  "--step-cap-s", "12", "--graph", "split", "--workers", "1", "--restarts", "0", "--out", str(out)])
    run.wait_for("] seed 7200: ")
    time.sleep(1.0)
    _kill_descendant(run.proc.pid, "forgeplus_sim.sim_node")
    assert run.finish() == 1, "".join(run.lines)  # not a clean sweep: says so
    body = json.loads((out / "sweep.json").read_text())
    assert len(body["failed_shards"]) == 1, body["failed_shards"]
    [failed] = body["failed_shards"]
    assert failed["shard"] == "supervisor-none-franka_hand-abs_gear-slip_tilt.seeds7200-7201"
    assert "sim (exit code -9) died during episode seed 7201" in failed["error"]
    assert [(e["cell"].split("abs_gear-")[1], e["seed"]) for e in body["episodes"]] == [
        ("slip_tilt", 7200), ("none", 7200), ("none", 7201)]  # what finished is kept; the other cell ran
    assert any("FAILED for good" in line for line in run.lines)
    assert "1 shard(s) FAILED: supervisor-none-franka_hand-abs_gear-slip_tilt.seeds7200-7201" in "".join(run.lines)


def test_a_graph_that_does_not_come_up_is_started_again_whatever_the_restarts(tmp_path: Path):
    from forgeplus_eval.cells import Cell
    from forgeplus_eval.shards import GraphCache, Shard, SweepSpec, run_shard

    class SlowFirstDiscovery(GraphCache):
        """The first graph's discovery never completes, as seen in CI (nodes up, not seen)."""

        def graph_for(self, spec: SweepSpec, cell: Cell) -> object:
            if self.started == 0:
                self.dir = self.root / "graph0"
                self.started = 1
                raise TimeoutError("the graph did not come up within 90 s (1 rejoin(s) of the bringup node)")
            return super().graph_for(spec, cell)

    spec = SweepSpec(task="gear", flow="pinned", policy="learned", backend="reasoned", step_cap_s=12.0, seed=7200,
                     restarts=0)
    shard = Shard(cell=("class_table", "none", "franka_hand", "abs_gear", "none"), seeds=(7200,))
    cache = SlowFirstDiscovery(tmp_path)
    try:
        result = run_shard(spec, shard, tmp_path, graphs=cache)
    finally:
        cache.close()
    assert [r["seed"] for r in result["records"]] == [7200]  # run on the second graph, though restarts=0
    assert [(x["seed"], x["graph"]) for x in result["lost"]] == [(7200, "graph0")]
    assert "did not come up" in result["lost"][0]["error"]
    assert result["records"][0]["bag"].startswith("graph1/")


def test_a_sweep_of_baselines_alone_takes_its_budgets_from_the_sweeps_backend(tmp_path: Path):
    from forgeplus_eval.cells import Cell
    from forgeplus_eval.shards import SweepSpec, ask_budgets

    spec = SweepSpec(task="gear", flow="pinned", policy="learned", backend="reasoned", step_cap_s=12.0, seed=7200,
                     recovery_baselines=("vision_proxy", "rules", "press_harder"))
    # the first cell a sweep of --recovery vision_proxy rules ... --budget supervisor asks through
    [answer] = ask_budgets(spec, Cell("supervisor", "vision_proxy", "franka_hand", "abs_gear", "tilt"), ["abs_gear"],
                           tmp_path).values()
    assert answer["backend"] == "reasoned" and answer["valid"] and answer["f_max_n"] == 10.0


def test_a_killed_sweep_is_continued_by_resume(tmp_path: Path):
    out = tmp_path / "resumed"
    args = ["--recovery", "none", "--disturbance", "none", "--episodes", "3", "--seed", "7200", "--shard-size", "1",
            "--workers", "1", "--out", str(out)]
    run = _Sweep(args)
    run.wait_for("] seed 7200: ")
    deadline = time.monotonic() + 60.0
    while not (out / "journal.jsonl").exists():  # the first shard committed
        assert time.monotonic() < deadline
        time.sleep(0.05)
    run.proc.send_signal(signal.SIGKILL)  # the driver: its graph goes with it
    run.finish()
    assert sweep.main([*args, "--resume"]) == 0
    _every_episode_once(out, [7200, 7201, 7202])
    assert sweep.main(args) == 2  # not over a finished sweep without --resume


def socket_rows(pid: int, tables: tuple[str, ...] = ("tcp", "tcp6", "udp", "udp6")) -> list[tuple[str, list[str]]]:
    """``pid``'s sockets as rows of /proc/net/<table> (table, columns); none if it is gone."""
    try:
        inodes = _socket_inodes(pid)
    except OSError:  # the process is gone
        return []
    rows = []
    for table in tables:
        for line in Path(f"/proc/net/{table}").read_text().splitlines()[1:]:
            cols = line.split()
            if cols[9] in inodes:
                rows.append((table, cols))
    return rows


def _off_loopback(pid: int) -> list[str]:
    """The TCP/UDP sockets of ``pid`` bound to, or connected to, an address off loopback."""
    bad = []
    for table, cols in socket_rows(pid):
        for end, address in (("local", cols[1]), ("remote", cols[2])):
            host, port = address.split(":")
            if int(port, 16) == 0 and end == "local":
                continue  # created, never bound
            if end == "remote" and int(host, 16) == 0:
                continue  # not connected
            if not _loopback(host):
                bad.append(f"{table} {end} {address} ({_cmdline(pid)[:60]})")
    return bad


def _loopback(host_hex: str) -> bool:
    if len(host_hex) == 8:  # IPv4, little-endian: 127.x.x.x
        return host_hex[6:8] == "7F"
    ipv6 = bytes.fromhex(host_hex)
    words = b"".join(ipv6[i:i + 4][::-1] for i in range(0, 16, 4))  # /proc prints each 32-bit word little-endian
    return words == bytes(15) + b"\x01" or (words[:12] == bytes(10) + b"\xff\xff" and words[12] == 127)


def test_no_process_of_a_ray_sweep_opens_a_socket_off_loopback(tmp_path: Path):
    seen: dict[int, list[str]] = {}
    names: dict[int, set[str]] = {}  # every command line each process showed (a Ray worker's changes)
    stop = threading.Event()

    def watch() -> None:  # every process of the run, while it runs
        while not stop.is_set():
            for pid in [os.getpid(), *_descendants(os.getpid())]:
                names.setdefault(pid, set()).add(_cmdline(pid))
                bad = _off_loopback(pid)
                if bad:
                    seen[pid] = bad
            time.sleep(0.1)

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    try:
        code = sweep.main(["--recovery", "supervisor", "--disturbance", "none", "--episodes", "1", "--seed", "7200",
                           "--ray", "local", "--workers", "1", "--out", str(tmp_path / "ray")])
    finally:
        stop.set()
        watcher.join()
    assert code == 0
    watched = " ".join(" ".join(seen_as) for seen_as in names.values())
    for part in ("raylet", "gcs_server", "forgeplus_shard", "forgeplus_eval.composed", "forgeplus_llm.supervisor_node"):
        assert part in watched, f"{part} was not watched"  # Ray's processes and the graph's
    assert seen == {}
