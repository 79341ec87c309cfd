"""The composed process's intra-process bus: co-located subscribers get every message
with its CDR bytes at once; a DDS subscriber outside the bus gets the topic once matched."""
from __future__ import annotations

import os
import time

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.serialization import serialize_message  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from forgeplus_bringup import confined_env, domain_id_for_run  # noqa: E402
from forgeplus_sim.transport.intra import IntraProcessBus, publish  # noqa: E402
from forgeplus_sim.transport.qos import RECORDED_QOS  # noqa: E402


@pytest.fixture()
def context():
    env = confined_env(domain_id_for_run(os.getpid() + 53))
    saved = dict(os.environ)
    os.environ.clear()
    os.environ.update(env)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)
        os.environ.clear()
        os.environ.update(saved)


def test_local_subscribers_get_every_message_and_an_outside_one_gets_it_once_matched(context):
    node = rclpy.create_node("composed_under_test", context=context)
    outside = rclpy.create_node("outside_listener", context=context)
    bus = IntraProcessBus(recheck_s=0.05)
    local: list[tuple[bytes, str]] = []
    bus.subscribe("/forgeplus/test_topic", lambda data, msg: local.append((data, msg.data)))
    pub = node.create_publisher(String, "/forgeplus/test_topic", RECORDED_QOS)
    heard: list[str] = []
    outside.create_subscription(String, "/forgeplus/test_topic", lambda msg: heard.append(msg.data), RECORDED_QOS)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(outside)
    sent: list[str] = []
    deadline = time.monotonic() + 20.0
    while not heard and time.monotonic() < deadline:  # DDS matching takes a moment
        msg = String(data=f"tick {len(sent)}")
        publish(bus, pub, msg)
        sent.append(msg.data)
        executor.spin_once(timeout_sec=0.02)
    assert heard, "the outside subscriber never got the topic"
    assert [text for _, text in local] == sent  # every one, in order, none twice
    assert local[0][0] == serialize_message(String(data="tick 0"))
    assert set(heard) <= set(sent)
    assert bus.has_subscriber("/forgeplus/test_topic") and not bus.has_subscriber("/forgeplus/other")
    executor.shutdown()
    outside.destroy_node()
    node.destroy_node()
