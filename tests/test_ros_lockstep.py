"""Lockstep over ROS 2: the physics in a real sim_node process, the loop in this one;
the episode equals the in-process one bit for bit."""
from __future__ import annotations

import os
from dataclasses import asdict
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from forgeplus_bringup import NodeProcess, confined_env, domain_id_for_run  # noqa: E402
from forgeplus_control.episode import EpisodeSettings, run_episode  # noqa: E402
from forgeplus_sim import World, default_config  # noqa: E402
from forgeplus_sim.lockstep import RosPhysicsLink  # noqa: E402
from forgeplus_sim.physics import RemotePhysics  # noqa: E402

pytestmark = pytest.mark.xdist_group("ros_graph")


def test_a_lockstep_episode_over_ros_equals_the_in_process_one(tmp_path: Path):
    config = default_config("gear", "robotiq_2f140")
    settings = EpisodeSettings(step_cap_s=12.0)
    local = run_episode(World(config), 5, 10.0, None, settings)

    env = confined_env(domain_id_for_run(os.getpid() + 29))
    saved = dict(os.environ)
    os.environ.clear()
    os.environ.update(env)
    sim = NodeProcess("sim", "forgeplus_sim.sim_node", env, tmp_path,
                      {"task": "gear", "gripper": "robotiq_2f140"}).start()
    context = rclpy.Context()
    try:
        rclpy.init(context=context)
        node = rclpy.create_node("control_under_test", context=context)
        link = RosPhysicsLink(node, timeout_s=20.0)
        link.wait_for_sim(timeout_s=60.0)
        remote = run_episode(World(config, physics=RemotePhysics(link)), 5, 10.0, None, settings)
        link.close()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        os.environ.clear()
        os.environ.update(saved)
        code = sim.stop()
    assert code == 0, sim.log_text()
    assert asdict(remote) == asdict(local)
    assert local.seated
