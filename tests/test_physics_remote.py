"""Lockstep physics in another process: a world that mirrors a physics server gives the
very same episode as the in-process world (the basis of the sim node's lockstep)."""
from __future__ import annotations

import multiprocessing as mp
from dataclasses import asdict

import pytest

from forgeplus_control.episode import EpisodeSettings, fixed_decision, run_episode
from forgeplus_sim import World, default_config
from forgeplus_sim.physics import RemotePhysics
from forgeplus_sim.server import PhysicsServer


def _serve(conn, config) -> None:
    server = PhysicsServer(config)
    while (request := conn.recv()) is not None:
        conn.send(server.handle(request))


@pytest.mark.parametrize("disturbance, action, seed, cap_s", [("none", None, 3, 12.0), ("slip", "regrasp", 1, 25.0)])
def test_a_remote_physics_episode_equals_the_in_process_one(disturbance, action, seed, cap_s):
    tilt = {"slip_mode": "hand_set_tilt"} if disturbance == "slip" else {}  # a tilted grip, to regrasp
    config = default_config("gear", "franka_hand", disturbance=disturbance, **tilt)
    settings = EpisodeSettings(step_cap_s=cap_s)
    hook = fixed_decision(action) if action else None
    local = run_episode(World(config), seed, 10.0, hook, settings)
    parent, child = mp.Pipe()
    server = mp.get_context("spawn").Process(target=_serve, args=(child, config), daemon=True)
    server.start()

    def link(request):
        parent.send(request)
        return parent.recv()

    try:
        remote = run_episode(World(config, physics=RemotePhysics(link)), seed, 10.0, hook, settings)
    finally:
        parent.send(None)
        server.join(timeout=10)
    assert asdict(remote) == asdict(local)  # bit for bit: peaks, ticks, decisions, phases
    assert local.seated


def test_the_server_refuses_unknown_requests():
    server = PhysicsServer(default_config("gear", "franka_hand"))
    from forgeplus_sim.physics import get_state

    with pytest.raises(ValueError, match="valid: hold, drive, substep"):
        server.handle(("teleport", get_state(server.world.model, server.world.data), 0, 8, []))
