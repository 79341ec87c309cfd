"""The supervisor node as a real ROS 2 process: set_budget and select_recovery over
Fast DDS (shared memory only), answered by the validated cores; and no process of it
binds a socket to a non-loopback address."""
from __future__ import annotations

import contextlib
import json
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

rclpy = pytest.importorskip("rclpy")  # the ROS wheels come with ./dev setup

from forgeplus_bringup import NodeProcess, confined_env, domain_id_for_run  # noqa: E402
from forgeplus_interfaces.srv import SelectRecovery, SetBudget  # noqa: E402

pytestmark = pytest.mark.xdist_group("ros_graph")


@contextlib.contextmanager
def supervisor_and_client(params: dict[str, object], log_dir: Path, domain_key: int) -> Iterator[tuple[Any, ...]]:
    """A supervisor node process with ``params`` on a domain of its own, and a client node of
    this test process on that domain: (node process, client node, its context)."""
    env = confined_env(domain_id_for_run(os.getpid() + domain_key))
    saved = dict(os.environ)
    os.environ.clear()
    os.environ.update(env)  # this test process joins the same confined domain
    node = NodeProcess("supervisor", "forgeplus_llm.supervisor_node", env, log_dir, params).start()
    context = rclpy.Context()
    rclpy.init(context=context)
    client_node = rclpy.create_node("test_client", context=context)
    try:
        yield node, client_node, context
    finally:
        client_node.destroy_node()
        rclpy.shutdown(context=context)
        os.environ.clear()
        os.environ.update(saved)
        assert node.stop() == 0, node.log_text()


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    with supervisor_and_client({"backend": "reasoned"}, Path(tmp_path_factory.mktemp("logs")), 17) as g:
        yield g


def call(client_node, context, kind, path, request, timeout_s=30.0):
    client = client_node.create_client(kind, path)
    assert client.wait_for_service(timeout_sec=timeout_s), "the supervisor never came up"
    future = client.call_async(request)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(client_node)
    deadline = time.monotonic() + timeout_s
    while not future.done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    executor.remove_node(client_node)
    assert future.done(), "no answer"
    client_node.destroy_client(client)
    return future.result()


def test_budget_and_recovery_over_the_graph(graph):
    node, client_node, context = graph
    budget = call(client_node, context, SetBudget, "/forgeplus/set_budget",
                  SetBudget.Request(task="bottle", object_class="glass_bottle"))
    assert budget.f_max_n == 8.8 and budget.valid and budget.backend == "reasoned"
    assert json.loads(budget.record_json)["object_class"] == "glass_bottle"

    req = SelectRecovery.Request(task="gear", attempt=2, k_max=5, f_max_n=10.0,
                                 previous_failures=["hover"], previous_actions=["retract_and_reapproach"])
    req.signature.failure = "hover"
    req.signature.peak_axial_n = 0.2
    req.signature.lateral_bias = "none"
    answer = call(client_node, context, SelectRecovery, "/forgeplus/select_recovery", req)
    assert answer.action == "regrasp" and answer.keep_f_max_n == 10.0 and answer.valid
    assert "HOVER" in json.loads(answer.record_json)["signature_text"]


def test_bad_budget_requests_get_an_error_reply_with_the_safest_budget(graph):
    node, client_node, context = graph
    budget = call(client_node, context, SetBudget, "/forgeplus/set_budget",
                  SetBudget.Request(task="gear", object_class="tin_gear"))
    assert not budget.ok and "tin_gear" in budget.error and "abs_gear" in budget.error
    assert not budget.valid and budget.f_max_n == 8.8
    misspelt = json.dumps({"name": "spur gear", "material": "ABS", "class": "abs_gear", "tags": ["thin_wall"]})
    budget = call(client_node, context, SetBudget, "/forgeplus/set_budget",
                  SetBudget.Request(task="gear", identity_json=misspelt))
    assert not budget.ok and budget.f_max_n == 8.8
    assert "'tags'" in budget.error and "valid choices: fragile, robust, unknown" in budget.error


def test_an_identity_that_states_no_class_gets_the_most_fragile_budget(graph):
    node, client_node, context = graph
    budget = call(client_node, context, SetBudget, "/forgeplus/set_budget",
                  SetBudget.Request(task="gear", identity_json=json.dumps({"name": "spur gear", "material": "ABS"})))
    assert budget.ok and not budget.valid and budget.f_max_n == 8.8
    assert "no class stated" in budget.fallback_reason
    assert json.loads(budget.record_json)["identity_verdict"] == "unclassifiable"


def _socket_inodes(pid: int) -> set[str]:
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    return inodes


def _bound_non_loopback(inodes: set[str]) -> list[str]:
    bad = []
    for table in ("udp", "udp6", "tcp", "tcp6"):
        for line in Path(f"/proc/net/{table}").read_text().splitlines()[1:]:
            cols = line.split()
            local, inode = cols[1], cols[9]
            if inode not in inodes:
                continue
            addr, port = local.split(":")
            if int(port, 16) == 0:
                continue  # created, never bound
            loopback = addr in ("0100007F", "00000000000000000000000001000000")
            if not loopback:
                bad.append(f"{table} {local}")
    return bad


def test_no_socket_is_bound_off_loopback(graph):
    node, client_node, context = graph
    call(client_node, context, SetBudget, "/forgeplus/set_budget", SetBudget.Request(task="gear", object_class="abs_gear"))
    for pid in (node.pid, os.getpid()):
        assert _bound_non_loopback(_socket_inodes(pid)) == [], f"process {pid} bound a non-loopback socket"
