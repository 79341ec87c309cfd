"""Lockstep over ROS 2: the physics in a real sim_node process, the loop in this one;
the episode equals the in-process one bit for bit."""
from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from forgeplus_bringup import NodeProcess, confined_env, domain_id_for_run  # noqa: E402
from forgeplus_control.episode import EpisodeSettings, run_episode  # noqa: E402
from forgeplus_sim import World, default_config  # noqa: E402
from forgeplus_sim.transport.lockstep import RosPhysicsLink  # noqa: E402
from forgeplus_sim.physics import RemotePhysics  # noqa: E402

pytestmark = pytest.mark.xdist_group("ros_graph")


@contextmanager
def _sim_and_node(tmp_path: Path, params: dict[str, Any], domain_key: int, node_name: str) -> Iterator[Any]:
    """A sim_node process with ``params`` and an rclpy node here, in a confined DDS domain
    of their own; on leaving, both are shut down and the sim must have exited cleanly."""
    env = confined_env(domain_id_for_run(os.getpid() + domain_key))
    saved = dict(os.environ)
    os.environ.clear()
    os.environ.update(env)
    sim = NodeProcess("sim", "forgeplus_sim.sim_node", env, tmp_path, params).start()
    context = rclpy.Context()
    try:
        rclpy.init(context=context)
        node = rclpy.create_node(node_name, context=context)
        yield node
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        os.environ.clear()
        os.environ.update(saved)
        code = sim.stop()
    assert code == 0, sim.log_text()


def test_a_lockstep_episode_over_ros_equals_the_in_process_one(tmp_path: Path):
    config = default_config("gear", "robotiq_2f140")
    settings = EpisodeSettings(step_cap_s=12.0)
    local = run_episode(World(config), 5, 10.0, None, settings)

    with _sim_and_node(tmp_path, {"task": "gear", "gripper": "robotiq_2f140"}, 29, "control_under_test") as node:
        link = RosPhysicsLink(node, timeout_s=20.0)
        link.wait_for_sim(timeout_s=60.0)
        remote = run_episode(World(config, physics=RemotePhysics(link)), 5, 10.0, None, settings)
        link.close()
    assert asdict(remote) == asdict(local)
    assert local.seated


def test_a_sim_waiting_for_its_recorder_answers_once_every_recorded_topic_is_matched(tmp_path: Path):
    """``recorders:=1``: no answer while one of the five recorded topics has no reader yet."""
    from geometry_msgs.msg import PoseStamped, WrenchStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from forgeplus_interfaces.msg import ContactReport
    from forgeplus_sim.transport.qos import RECORDED_QOS
    from forgeplus_sim.transport.names import CLOCK, CONTACT, JOINT_STATES, PART_POSE, WRENCH
    from forgeplus_sim.physics import get_state

    config = default_config("gear", "franka_hand")
    with _sim_and_node(tmp_path, {"recorders": 1}, 31, "recorder_under_test") as node:
        got: list[int] = []
        for topic, kind in ((CONTACT, ContactReport), (WRENCH, WrenchStamped), (JOINT_STATES, JointState),
                            (CLOCK, Clock)):  # four of the five
            node.create_subscription(kind, topic, lambda m, t=topic: got.append(1), RECORDED_QOS)
        link = RosPhysicsLink(node, timeout_s=3.0)
        link.wait_for_sim(timeout_s=60.0)
        world = World(config)
        request = ("hold", get_state(world.model, world.data), 0, config.substeps, np.zeros(0))
        with pytest.raises(TimeoutError, match="the sim node did not answer step"):
            link(request)  # the part's pose has no reader: the sim waits for one
        node.create_subscription(PoseStamped, PART_POSE, lambda m: got.append(1), RECORDED_QOS)
        link.timeout_s = 30.0
        assert link(request)[3] is not None  # now a tick, and its topics reach every reader
        link.close()
