"""A Ray cluster of ``ray start`` nodes on this machine's loopback, for the tests: a head and
further nodes, every listener on 127.0.0.1, with token authentication on, each node a process
group of its own that :meth:`LoopbackCluster.stop` ends whole (never ``ray stop``, which kills
every Ray process of the machine by name, other users' clusters included).

The cluster's ``HOME`` is a folder of its own: the token is made there the way a user makes
one (``ray get-auth-token --generate`` writes ``~/.ray/auth_token``), the head finds it
there and turns token authentication on, and a driver given the same ``HOME`` finds it
where Ray keeps it.

``python tests/ray_cluster.py start --address 127.0.0.1:P --node-ip-address 127.0.0.1 ...``
is ``ray start`` for a further node on 127.0.0.1. Ray 2.60 as shipped cannot start one:
with ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``, what keeps a node on 127.0.0.1
(``ray/_private/services.py``, ``resolve_ip_for_localhost``), ``ray start --address`` refuses
("Multi-node Ray clusters are not supported on Windows and OSX", ``ray/scripts/scripts.py``);
with it on, 127.0.0.1 is replaced by the machine's external address, and a node on any
address but 127.0.0.1 (127.0.0.2 too) binds its servers to every interface. This entry
point runs ``ray start`` with the switch off and that one refusal lifted.
"""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path

from forgeplus_eval.ray_connect import RAY_ENV

RAY = Path(sys.executable).with_name("ray")  # the venv's: its nodes' workers import forgeplus
# each node: one CPU, a small object store; the head without dashboard
NODE_ARGS = ("--node-ip-address", "127.0.0.1", "--num-cpus", "1", "--object-store-memory", "100000000",
             "--disable-usage-stats")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def process_table() -> dict[int, tuple[int, int]]:
    """Every process of the machine: pid -> (parent pid, process group)."""
    table = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        table[int(stat.parent.name)] = (int(fields[1]), int(fields[2]))
    return table


class LoopbackCluster:
    """``ray start`` nodes on 127.0.0.1: :meth:`start_head`, then :meth:`add_node` for each
    further node; :meth:`stop` ends them all. ``root``: a short folder (Ray's socket paths
    must stay under 108 characters); ``env``: what the nodes run in (every ``RAY_*`` taken
    out but :data:`RAY_ENV`)."""

    def __init__(self) -> None:
        self.root = Path(tempfile.mkdtemp(prefix="fpray-"))
        self.home = self.root / "home"
        self.home.mkdir()
        self.env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")} | RAY_ENV | {"HOME": str(self.home)}
        self.port = 0
        self.groups: list[int] = []  # each node's process group: its ray start's pid
        self.logs: list[Path] = []

    @property
    def address(self) -> str:
        return f"127.0.0.1:{self.port}"

    def make_token(self) -> Path:
        """``ray get-auth-token --generate``: a new token in ``$HOME/.ray/auth_token``."""
        subprocess.run([str(RAY), "get-auth-token", "--generate"], env=self.env, check=True, capture_output=True,
                       timeout=60)
        return self.home / ".ray" / "auth_token"

    def start_head(self) -> None:
        """``ray start --head`` with the token of ``$HOME`` (token authentication on, as Ray
        2.60 turns it on when a token exists) and no dashboard."""
        self.port = free_port()
        self._start("head", [str(RAY), "start", "--head", "--port", str(self.port), *NODE_ARGS,
                             "--include-dashboard=false"], {})

    def add_node(self) -> None:
        """A further node: ``ray start --address`` (see the module's docstring), told to use
        the token (a node that joins does not turn token authentication on by itself)."""
        name = f"node{len(self.groups)}"
        self._start(name, [sys.executable, __file__, "start", "--address", self.address, *NODE_ARGS],
                    {"RAY_AUTH_MODE": "token"})

    def _start(self, name: str, argv: list[str], extra: dict[str, str]) -> None:
        log = self.root / f"{name}.log"
        self.logs.append(log)
        with log.open("w") as out:
            proc = subprocess.Popen([*argv, "--temp-dir", str(self.root / name)], env=self.env | extra, stdout=out,
                                    stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
        self.groups.append(proc.pid)
        try:
            code = proc.wait(timeout=120)  # ray start returns once its node is up
        except subprocess.TimeoutExpired:
            code = -1
        if code != 0:
            raise RuntimeError(f"{' '.join(argv[:3])} ({name}) exited {code}:\n{log.read_text()[-3000:]}")

    def processes(self) -> list[int]:
        """Every process of the cluster's nodes, and their descendants (a worker's graph runs
        in a session of its own)."""
        table = process_table()
        found = [pid for pid, (_, group) in table.items() if group in self.groups]
        children: dict[int, list[int]] = {}
        for pid, (parent, _) in table.items():
            children.setdefault(parent, []).append(pid)
        todo = list(found)
        while todo:
            for child in children.get(todo.pop(), []):
                if child not in found:
                    found.append(child)
                    todo.append(child)
        return found

    def node_of(self, pid: int, table: dict[int, tuple[int, int]]) -> int:
        """The node (its process group) ``pid`` runs under, 0 if none: Ray's workers run in
        process groups of their own, under their node's raylet. ``table``: :func:`process_table`."""
        while pid in table:
            parent, group = table[pid]
            if group in self.groups:
                return group
            pid = parent
        return 0

    def stop(self, grace_s: float = 5.0) -> list[int]:
        """SIGTERM to every process of the cluster, SIGKILL to what is left after ``grace_s``;
        the pids still there after that (none, if all went well)."""
        for sig, wait_s in ((signal.SIGTERM, grace_s), (signal.SIGKILL, 5.0)):
            for pid in self.processes():
                try:
                    os.kill(pid, sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + wait_s
            while self._alive() and time.monotonic() < deadline:
                time.sleep(0.1)
        return self._alive()

    def _alive(self) -> list[int]:
        alive = []
        for pid in self.processes():
            try:
                state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
            except OSError:
                continue
            if state != "Z":  # a zombie is gone, only not yet reaped by its parent
                alive.append(pid)
        return alive


def _ray_start_loopback_node() -> None:
    """``ray start`` with the multi-node refusal lifted: the switch it reads is seen on by
    ``ray.scripts.scripts`` alone; everything else, ``resolve_ip_for_localhost`` included,
    sees it off."""
    from ray._private import ray_constants
    from ray.scripts import scripts

    assert not ray_constants.ENABLE_RAY_CLUSTER, "run with RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0"
    constants = types.SimpleNamespace(**vars(ray_constants))
    constants.ENABLE_RAY_CLUSTER = True
    scripts.ray_constants = constants
    sys.argv[0] = "ray"
    scripts.main()


if __name__ == "__main__":
    _ray_start_loopback_node()
