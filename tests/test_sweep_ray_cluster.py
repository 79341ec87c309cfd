"""A sweep on a Ray cluster started the standard way, ``ray start``, on this machine's loopback:
a head and a second node (``tests/ray_cluster.py``), one CPU each, token authentication on.

- ``sweep --quick --ray 127.0.0.1:P`` gives the episodes of the same sweep run serially, its
  shards run on both nodes, and the driver finds the token where Ray keeps it
  (``~/.ray/auth_token``, as ``ray get-auth-token --generate`` wrote it);
- no process of the cluster or of the run listens on an address but 127.0.0.1, or talks to
  one off loopback;
- a driver without the token, with a wrong one, or given an address nothing answers at
  says so in one line naming the address and what to do, in seconds, and writes nothing;
  the token in ``RAY_AUTH_TOKEN`` alone does as well as the file.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("ray")

from forgeplus_eval import sweep  # noqa: E402
from ray_cluster import LoopbackCluster, free_port, process_table  # noqa: E402
from records import measured  # noqa: E402
from test_sweep_parallel import _cmdline, _descendants, _off_loopback, socket_rows  # noqa: E402

pytestmark = pytest.mark.xdist_group("ros_graph")

QUICK = ["--quick", "--seed", "7200", "--step-cap-s", "12"]  # 2 cells x 2 episodes


@pytest.fixture(scope="module")
def cluster() -> Iterator[LoopbackCluster]:
    """A head and a second node, each started by ``ray start``; ended whole afterwards,
    whatever happened."""
    c = LoopbackCluster()
    try:
        c.make_token()
        c.start_head()
        c.add_node()
        yield c
    finally:
        left = c.stop()
        shutil.rmtree(c.root, ignore_errors=True)
        assert left == [], f"processes of the cluster left: {[(p, _cmdline(p)[:80]) for p in left]}"


def _driver_env(home: Path, **extra: str) -> dict[str, str]:
    """A user's shell: no Ray setting of its own, ``HOME`` as given."""
    return {k: v for k, v in os.environ.items() if not k.startswith("RAY_")} | {"HOME": str(home)} | extra


def _drop_shard_folders(pids: set[int]) -> None:
    """The shard folders on this machine of the Ray workers ``pids``: a cluster's workers end
    with its driver and leave theirs (their graphs' logs, which the driver has a copy of)."""
    for folder in (Path(tempfile.gettempdir()) / "forgeplus-ray-shards").glob("*"):
        workers = {int(w.name.removeprefix("worker.")) for w in folder.glob("worker.*")}
        if workers and workers <= pids:
            shutil.rmtree(folder, ignore_errors=True)


def _listening_off_127_0_0_1(pid: int) -> list[str]:
    """The TCP listeners of ``pid`` on any address but 127.0.0.1 (IPv4, or IPv4-mapped IPv6)."""
    bad = []
    for table, cols in socket_rows(pid, ("tcp", "tcp6")):
        if cols[3] == "0A":  # LISTEN
            host = cols[1].split(":")[0]
            if host not in ("0100007F", "0000000000000000FFFF00000100007F"):
                bad.append(f"{table} {cols[1]} ({_cmdline(pid)[:60]})")
    return bad


def test_a_sweep_on_a_two_node_ray_start_cluster_gives_the_serial_episodes(cluster: LoopbackCluster, tmp_path: Path):
    assert sweep.main([*QUICK, "--workers", "1", "--out", str(tmp_path / "serial")]) == 0

    seen: dict[int, list[str]] = {}
    names: dict[int, set[str]] = {}  # every command line each process showed (a Ray worker's changes)
    shard_groups: set[int] = set()  # the nodes (their process groups) a shard ran on
    stop = threading.Event()
    driver = subprocess.Popen([sys.executable, "-m", "forgeplus_eval.sweep", *QUICK, "--ray", cluster.address,
                               "--out", str(tmp_path / "ray")], env=_driver_env(cluster.home),
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)

    def watch() -> None:  # every process of the cluster and of the run, while it runs
        while not stop.is_set():
            table = process_table()
            for pid in {*cluster.processes(), driver.pid, *_descendants(driver.pid)}:
                line = _cmdline(pid)
                names.setdefault(pid, set()).add(line)
                if "forgeplus_shard" in line:
                    shard_groups.add(cluster.node_of(pid, table))
                bad = _off_loopback(pid) + _listening_off_127_0_0_1(pid)
                if bad:
                    seen[pid] = bad
            time.sleep(0.1)

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    try:
        _, err = driver.communicate(timeout=400)
    finally:
        stop.set()
        watcher.join()
        if driver.poll() is None:
            driver.kill()
        _drop_shard_folders(set(names))
    assert driver.returncode == 0, err
    print(err)  # the run's lines (pytest -s shows them): its shards, its episodes, its time
    deadline = time.monotonic() + 30.0  # the driver gone, its Ray workers end, and their graphs with them
    while (left := [p for p in cluster.processes() if "forgeplus" in _cmdline(p)]) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert left == [], [_cmdline(p)[:80] for p in left]

    ray_episodes = json.loads((tmp_path / "ray" / "sweep.json").read_text())["episodes"]
    serial_episodes = json.loads((tmp_path / "serial" / "sweep.json").read_text())["episodes"]
    assert [(e["cell"].split("abs_gear-")[1], e["seed"]) for e in serial_episodes] == [
        ("none", 7200), ("none", 7201), ("slip_tilt", 7200), ("slip_tilt", 7201)]
    assert measured(ray_episodes) == measured(serial_episodes)  # seed, seated, broken, peak, decisions ...
    assert f"Ray cluster at {cluster.address}" in err
    assert shard_groups == set(cluster.groups), "the shards did not run on both nodes"
    watched = " ".join(" ".join(seen_as) for seen_as in names.values())
    for part in ("raylet", "gcs_server", "forgeplus_shard", "forgeplus_eval.composed"):
        assert part in watched, f"{part} was not watched"  # Ray's processes and the graphs'
    assert seen == {}


@pytest.mark.parametrize("case", ["no token", "a wrong token", "nothing at the address"])
def test_a_driver_that_cannot_join_says_why_in_one_line(cluster: LoopbackCluster, tmp_path: Path, case: str):
    address, env = cluster.address, _driver_env(tmp_path)  # a home without ~/.ray/auth_token
    if case == "no token":
        said, hint = f"error: the Ray cluster at {address} wants a token and this driver has none", "ray get-auth-token"
    elif case == "a wrong token":
        env["RAY_AUTH_TOKEN"] = "0" * 32
        said, hint = f"error: the Ray cluster at {address} refused this driver's token (from RAY_AUTH_TOKEN)", \
            "ray get-auth-token"
    else:
        address = f"127.0.0.1:{free_port()}"
        said, hint = f"error: no Ray cluster answers at {address} (Connection refused)", "ray start --head"
    out = tmp_path / "out"
    t0 = time.monotonic()
    run = subprocess.run([sys.executable, "-m", "forgeplus_eval.sweep", *QUICK, "--ray", address, "--out", str(out)],
                         env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, run.stderr
    assert run.stderr.startswith(said) and hint in run.stderr, run.stderr
    assert len(run.stderr.strip().splitlines()) == 1, run.stderr
    assert time.monotonic() - t0 < 60
    assert not out.exists()  # refused before anything was written: the same command runs once it is fixed


def test_the_token_in_ray_auth_token_alone_joins(cluster: LoopbackCluster, tmp_path: Path):
    token = (cluster.home / ".ray" / "auth_token").read_text()
    probe = "import sys; from forgeplus_eval.ray_connect import cluster_problem; print(repr(cluster_problem(sys.argv[1])))"
    run = subprocess.run([sys.executable, "-c", probe, cluster.address], env=_driver_env(tmp_path, RAY_AUTH_TOKEN=token),
                         capture_output=True, text=True, timeout=120)
    assert run.stdout.strip() == "''", run.stdout + run.stderr
