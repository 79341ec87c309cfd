"""The supervisor node as a real ROS 2 process asking a model server on 127.0.0.1 that never
answers: a recovery request that says how long its asker waits is answered within that time
with the safe default, and the server sees nothing after the deadline. A request that finds
both backend slots taken until after its deadline asks the backend nothing."""
from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from chat_server import ChatServer, Scripted

rclpy = pytest.importorskip("rclpy")  # the ROS wheels come with ./dev setup

from forgeplus_interfaces.srv import SelectRecovery  # noqa: E402
from test_ros_supervisor import supervisor_and_client  # noqa: E402
from forgeplus_llm.recovery import answer_deadline  # noqa: E402
from forgeplus_llm.supervisor_node import BACKEND_SLOTS  # noqa: E402

pytestmark = pytest.mark.xdist_group("ros_graph")

WITHIN_S = 1.5  # how long the asker waits [s]; the backend's own time is 5 s x 2 attempts
LATE_S = 0.3  # what a loaded machine may add [s]


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    with ChatServer() as server:
        server.script[:] = [Scripted("{}", delay_s=600.0)]
        params = {"backend": "openai", "base_url": server.base_url, "timeout_s": 5.0, "retries": 1}
        with supervisor_and_client(params, Path(tmp_path_factory.mktemp("logs")), 29) as (node, client_node, context):
            yield server, node, client_node, context


def ask(client_node, context, within_s: list[float],
        before_last: Callable[[], bool] = lambda: True) -> list[tuple[float, float, SelectRecovery.Response]]:
    """Recovery requests due within ``within_s`` [s] each, the last sent once ``before_last()``:
    (sent, answered, answer) each."""
    client = client_node.create_client(SelectRecovery, "/forgeplus/select_recovery")
    assert client.wait_for_service(timeout_sec=30.0), "the supervisor never came up"
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(client_node)
    sent, futures = [], []
    give_up = time.monotonic() + 30.0
    for attempt, within in enumerate(within_s, start=1):
        while attempt == len(within_s) and not before_last():
            assert time.monotonic() < give_up, "never ready for the last request"
            executor.spin_once(timeout_sec=0.01)
        req = SelectRecovery.Request(task="gear", attempt=attempt, k_max=5, f_max_n=10.0, answer_within_s=within)
        req.signature.failure, req.signature.peak_axial_n, req.signature.lateral_bias = "jam", 6.0, "none"
        sent.append(time.monotonic())
        futures.append(client.call_async(req))
    answered = [0.0] * len(within_s)
    while not all(f.done() for f in futures) and time.monotonic() < give_up:
        executor.spin_once(timeout_sec=0.01)
        for i, f in enumerate(futures):
            if f.done() and not answered[i]:
                answered[i] = time.monotonic()
    executor.remove_node(client_node)
    client_node.destroy_client(client)
    assert all(f.done() for f in futures), "no answer"
    return [(s, a, f.result()) for s, a, f in zip(sent, answered, futures)]


def test_an_answer_due_within_a_time_comes_within_it_and_nothing_is_asked_after(graph):
    server, node, client_node, context = graph
    del server.requests[:]
    ((sent, answered, answer),) = ask(client_node, context, [WITHIN_S])
    assert answered - sent <= WITHIN_S  # in time for its asker
    assert answer.action == "retract_and_reapproach" and not answer.valid and answer.keep_f_max_n == 10.0
    record = json.loads(answer.record_json)
    assert "no reply within" in answer.fallback_reason and record["backend_failure"] == answer.fallback_reason
    time.sleep(1.0)  # a retry the deadline did not stop would come now
    due = answer_deadline(sent, WITHIN_S) or 0.0
    assert len(server.requests) == 1 and server.requests[0]["t"] < due
    assert "does not fit" in node.log_text()


def test_a_request_that_finds_no_backend_slot_in_time_asks_nothing(graph):
    server, node, client_node, context = graph
    del server.requests[:]
    holding = [2 * WITHIN_S] * BACKEND_SLOTS  # the slots are taken until after the last request's deadline
    answers = ask(client_node, context, [*holding, WITHIN_S], lambda: len(server.requests) == BACKEND_SLOTS)
    assert all(answered - sent <= within for (sent, answered, _), within in zip(answers, [*holding, WITHIN_S]))
    *held, (_, _, late) = answers
    assert all("no reply within" in a.fallback_reason for _, _, a in held)
    assert "not asked: no backend slot was free within 1.5 s" in late.fallback_reason
    assert json.loads(late.record_json)["backend_failure"] == late.fallback_reason
    time.sleep(1.0)
    assert len(server.requests) == BACKEND_SLOTS  # the late one never reached the server
    assert 3 not in [json.loads(r["body"]["messages"][1]["content"])["attempt"] for r in server.requests]
