"""Joining a running Ray cluster (``sweep --ray ADDRESS``): the address answers, this driver
holds the cluster's token, and a node of the cluster is on this machine's address.

Token authentication (Ray 2.60, ``ray/_private/authentication/``): ``ray start --head`` turns
it on when it finds a token (``RAY_AUTH_MODE=token`` turns it on in any case), and the
cluster then refuses every request that lacks the token. A driver sends its token only in
token mode, which ``ray.init(address=...)`` does not turn on by itself. So this driver runs
in the mode ``RAY_AUTH_MODE`` names, or, unset, in token mode whenever it finds a token (a
cluster without authentication accepts a request that carries one). The token is taken from
where Ray looks, the first that is set winning (:func:`token_source`):

1. ``RAY_AUTH_TOKEN``: the token itself;
2. ``RAY_AUTH_TOKEN_PATH``: the path of a file holding it;
3. ``~/.ray/auth_token``: where ``ray get-auth-token --generate`` and a ``ray.init()`` of a
   local cluster write it (``ray get-auth-token`` on the head prints it).

A cluster that cannot be joined is told in one line naming the address and what to do
(:func:`cluster_problem`), after a wait of seconds, not Ray's retrying for 20 s.
"""
from __future__ import annotations

import importlib
import os
import socket
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = ["CONNECT_TIMEOUT_S", "PROBE_TIMEOUT_S", "RAY_ENV", "TOKEN_FILE", "auth_mode", "cluster_problem",
           "prepare_driver", "token_source"]

RAY_ENV = {
    "RAY_USAGE_STATS_ENABLED": "0",  # no usage report sent off the machine
    # Ray's switch for clusters on Windows and macOS; off, a node's address stays the loopback
    # one it is given (on, 127.0.0.1 is replaced by the external address and servers bind there)
    "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
}
TOKEN_FILE = Path(".ray") / "auth_token"  # under the home folder: Ray's default token file
CONNECT_TIMEOUT_S = 5.0  # for the address to answer, and for the cluster's list of nodes
PROBE_TIMEOUT_S = 30.0  # for the whole question to the cluster (Ray's client waits longer for a GCS not there)
_GET_TOKEN = "`ray get-auth-token` on the cluster's head prints it"


def token_source(env: Mapping[str, str] | None = None, home: Path | None = None) -> str:
    """Where Ray takes this driver's token from, in Ray's order: ``RAY_AUTH_TOKEN``,
    ``RAY_AUTH_TOKEN_PATH=<file>``, or the path of ``~/.ray/auth_token``; "" if none holds one.
    ``env``: the environment (this process's by default); ``home``: the home folder."""
    env = os.environ if env is None else env
    if env.get("RAY_AUTH_TOKEN", "").strip():
        return "RAY_AUTH_TOKEN"
    if env.get("RAY_AUTH_TOKEN_PATH"):
        return f"RAY_AUTH_TOKEN_PATH={env['RAY_AUTH_TOKEN_PATH']}"
    default = (Path.home() if home is None else home) / TOKEN_FILE
    return str(default) if default.is_file() and default.stat().st_size > 0 else ""


def auth_mode(env: Mapping[str, str] | None = None, home: Path | None = None) -> str:
    """``token`` or ``disabled``: ``RAY_AUTH_MODE`` if set, else ``token`` when a token is found."""
    env = os.environ if env is None else env
    given = env.get("RAY_AUTH_MODE", "").strip().lower()
    if given:
        return given
    return "token" if token_source(env, home) else "disabled"


def prepare_driver() -> str:
    """This process set up to join a cluster: :data:`RAY_ENV` and the auth mode in its
    environment (before Ray is imported, or Ray's settings read again if it was). Returns a
    problem Ray would abort the process for (token mode without a token, a token file that
    cannot be read), or ""."""
    os.environ.update(RAY_ENV)
    path = os.environ.get("RAY_AUTH_TOKEN_PATH", "")
    if path and not os.environ.get("RAY_AUTH_TOKEN", "").strip():
        try:
            readable = os.access(path, os.R_OK) and Path(path).stat().st_size > 0
        except OSError:
            readable = False
        if not readable:
            return f"RAY_AUTH_TOKEN_PATH names {path}, which cannot be read or is empty"
    if auth_mode() == "token":
        if not token_source():
            return (f"RAY_AUTH_MODE=token and this driver has no token: set RAY_AUTH_TOKEN to the cluster's token "
                    f"({_GET_TOKEN}), or write it to ~/{TOKEN_FILE}")
        os.environ["RAY_AUTH_MODE"] = "token"
    ray = sys.modules.get("ray")
    if ray is not None and not ray.is_initialized():  # imported before (a test, a notebook): settings read again
        from ray._private import ray_constants

        ray_constants.ENABLE_RAY_CLUSTER = False
        raylet: Any = importlib.import_module("ray._raylet")
        raylet.Config.initialize("")
        raylet.AuthenticationTokenLoader.instance().reset_cache()
    return ""


def cluster_problem(address: str, node_ip: str = "127.0.0.1", timeout_s: float = CONNECT_TIMEOUT_S) -> str:
    """Why this driver cannot join the Ray cluster at ``address`` (``HOST:PORT``, the head's
    GCS) from the node at ``node_ip``, in one line naming what to do; "" if it can. Sets this
    process up (:func:`prepare_driver`); asks the cluster from a process of its own, so that
    Ray's own report of a refusal stays out of this one's output and a head that does not
    answer costs at most :data:`PROBE_TIMEOUT_S`."""
    host, _, port = address.rpartition(":")
    host = host.strip("[]")
    if not host or not port.isdigit():
        return f"--ray takes 'local' or the HOST:PORT of a Ray cluster's head, not {address!r}"
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as err:
        return (f"no Ray cluster answers at {address} ({err.strerror or err}): start its head with "
                f"`ray start --head --port {port} ...` (docs/guide.md, Ray), or give --ray the address it printed")
    problem = prepare_driver()
    if problem:
        return problem
    try:
        asked = subprocess.run([sys.executable, "-m", __name__, address, node_ip, str(timeout_s)], capture_output=True,
                               text=True, timeout=PROBE_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return (f"the Ray cluster at {address} did not answer within {PROBE_TIMEOUT_S:g} s: is it the port of a Ray "
                "head (`ray start --head --port ...`)?")
    lines = asked.stdout.splitlines()
    if asked.returncode != 0 or not lines:
        tail = (asked.stderr.strip().splitlines() or ["no output"])[-1]
        return f"the Ray cluster at {address} cannot be joined: {tail}"
    return lines[-1].strip()


def _ask(address: str, node_ip: str, timeout_s: float) -> str:
    """:func:`cluster_problem` past the address answering, in a process set up by :func:`prepare_driver`."""
    raylet: Any = importlib.import_module("ray._raylet")
    gcs: Any = importlib.import_module("ray.core.generated.gcs_pb2")  # compiled protobuf, untyped
    from ray.exceptions import AuthenticationError

    try:
        client = raylet.GcsClient(address=address)
        nodes = client.get_all_node_info(timeout=timeout_s, state_filter=gcs.GcsNodeInfo.GcsNodeState.ALIVE)
    except AuthenticationError:
        return _token_problem(address)
    except Exception as err:  # anything else Ray says, in its first line
        return f"the Ray cluster at {address} cannot be joined: {type(err).__name__}: {str(err).splitlines()[0]}"
    ips = sorted({str(info.node_manager_address) for info in nodes.values()})
    if node_ip not in ips:
        external = node_ip.startswith("127.") and not any(ip.startswith("127.") for ip in ips)
        return (f"no node of the Ray cluster at {address} is at {node_ip} (its nodes: {', '.join(ips) or 'none'}): "
                "run the sweep on one of them with --ray-node-ip set to its address"
                + ("; a head started on 127.0.0.1 without RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 took the machine's "
                   "external address and listens on every interface" if external else ""))
    return ""


def _token_problem(address: str) -> str:
    source = token_source()
    if os.environ.get("RAY_AUTH_MODE") == "token":
        return (f"the Ray cluster at {address} refused this driver's token (from {source}): set RAY_AUTH_TOKEN "
                f"to the cluster's token ({_GET_TOKEN}), or write it to ~/{TOKEN_FILE}")
    if source:
        return (f"the Ray cluster at {address} wants a token and this driver runs with RAY_AUTH_MODE="
                f"{os.environ.get('RAY_AUTH_MODE')}: unset it, or set it to token")
    return (f"the Ray cluster at {address} wants a token and this driver has none: set RAY_AUTH_TOKEN to the "
            f"cluster's token ({_GET_TOKEN}), or write it to ~/{TOKEN_FILE}")


if __name__ == "__main__":  # cluster_problem's question to the cluster: ADDRESS NODE_IP TIMEOUT_S
    print(_ask(sys.argv[1], sys.argv[2], float(sys.argv[3])))
