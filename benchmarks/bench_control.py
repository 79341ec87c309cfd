"""Benchmark (not a test): the fast loop's cost against the physics of the same scene.

In one run, per gripper (gear task, part held at the hand-off, the expert inserting):

- control ticks/s of the full loop (policy + impedance law + ForceClamp + observation +
  contact report + physics), and raw physics steps/s of the same scene (mj_step alone,
  from the same start state);
- per tick, where the time goes: the physics of the loop's own ticks (timed inside the
  loop: a held part in contact costs more physics than the scene at rest), the
  controller (command + law, ForceClamp included), the observation, the contact report
  (the simulator's sensing: it runs in the sim node of the graph) and the policy (the
  registered learned checkpoint of the gripper by default: its features and its network
  in numpy; ``--policy expert`` times the training-only expert instead);
- the learned network's forward pass alone, in numpy (what the loop runs) and in torch
  (one call per tick, as a torch module would run it), on the same inputs, with their
  largest difference;
- the loop's own cost (controller, clamp, observation) as a share of the physics time
  of its ticks. Target of issue 3: at most 25%. Shares that also count the contact
  report, and against the at-rest physics, are printed too.

    .venv/bin/python benchmarks/bench_control.py [--ticks 400] [--policy learned|expert]
"""
from __future__ import annotations

import argparse
import os
import time
from collections import defaultdict
from collections.abc import Callable
from typing import Any

import mujoco

import numpy as np

from forgeplus_control import ForceClamp
from forgeplus_control.checkpoint import load_checkpoint
from forgeplus_control.impedance import ImpedanceController
from forgeplus_control.features import observation_features
from forgeplus_control.model import MlpPolicy
from forgeplus_control.policy import load_skill
from forgeplus_sim import GRIPPERS, World, default_config
from forgeplus_sim.staging import stage


def _timed(spent: dict[str, float], key: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            spent[key] += time.perf_counter() - t0

    return wrapper


def run(gripper: str, n: int, policy: str) -> dict[str, float]:
    world = World(default_config("gear", gripper))
    stage(world, 0)
    start = mujoco.MjData(world.model)
    mujoco.mj_copyData(start, world.model, world.data)
    clamp = ForceClamp(10.0)
    ctrl = ImpedanceController(world, clamp)
    expert = load_skill(policy, "gear", gripper)[0](world, ctrl, 10.0)
    obs = world.observe()
    spent: dict[str, float] = defaultdict(float)
    # Time the pieces in place (the wrappers cost well under a microsecond a call).
    originals = {name: getattr(mujoco, name) for name in ("mj_step", "mj_step1", "mj_step2")}
    for name, fn in originals.items():
        setattr(mujoco, name, _timed(spent, "physics", fn))
    acc = world._contacts  # noqa: SLF001 - the benchmark looks inside on purpose
    acc.add_substep = _timed(spent, "contact report", acc.add_substep)  # type: ignore[method-assign]
    acc.report = _timed(spent, "contact report", acc.report)  # type: ignore[method-assign]
    world.observe = _timed(spent, "observation", world.observe)  # type: ignore[method-assign]
    law = _timed(spent, "controller", ctrl.law)
    try:
        t0 = time.perf_counter()
        for _ in range(n):
            t = time.perf_counter()
            a = expert.act(obs)
            spent["policy"] += time.perf_counter() - t
            t = time.perf_counter()
            ctrl.command(a.dpos_m, a.drot_rad, a.f_cmd_n)
            world.set_grip(closed=not a.release)
            spent["controller"] += time.perf_counter() - t
            obs = world.step(law, hold=True)
            clamp.record_contact(world.last_contact.peak_env_normal_n)
        loop_s = (time.perf_counter() - t0) / n
    finally:
        for name, fn in originals.items():
            setattr(mujoco, name, fn)
    per_tick = {k: v / n for k, v in spent.items()}
    # raw physics from the same start state, same number of substeps
    mujoco.mj_copyData(world.data, world.model, start)
    steps = n * world.config.substeps
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(world.model, world.data)
    step_s = (time.perf_counter() - t0) / steps
    per_tick["loop"] = loop_s
    per_tick["raw physics"] = step_s * world.config.substeps
    per_tick["raw steps/s"] = 1.0 / step_s
    return per_tick


def forward_costs(policy: MlpPolicy, features: np.ndarray, repeat: int = 2000) -> dict[str, float]:
    """The network's forward pass per call [s], numpy and torch, and their largest difference."""
    import torch

    torch.set_num_threads(1)
    layers: list[torch.nn.Module] = []
    for i, (w, b) in enumerate(zip(policy.weights, policy.biases)):
        lin = torch.nn.Linear(w.shape[1], w.shape[0])
        with torch.no_grad():
            lin.weight.copy_(torch.tensor(w, dtype=torch.float32))
            lin.bias.copy_(torch.tensor(b, dtype=torch.float32))
        layers.append(lin)
        if i < len(policy.weights) - 1:
            layers.append(torch.nn.ELU())
    net = torch.nn.Sequential(*layers).eval()
    mean, std = torch.tensor(policy.obs_mean, dtype=torch.float32), torch.tensor(policy.obs_std, dtype=torch.float32)

    def torch_call(x: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            h = net((torch.from_numpy(x.astype(np.float32)) - mean) / std)
        out = h.numpy().astype(float)
        out[:7] = out[:7] * policy.act_std + policy.act_mean
        return out

    diff = max(float(np.max(np.abs(torch_call(x) - policy(x)))) for x in features)
    costs = {}
    for name, fn in (("numpy", policy.__call__), ("torch", torch_call)):
        t0 = time.perf_counter()
        for k in range(repeat):
            fn(features[k % len(features)])
        costs[name] = (time.perf_counter() - t0) / repeat
    costs["max_abs_diff"] = diff
    return costs


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--ticks", type=int, default=400)
    p.add_argument("--policy", default="learned", help="learned (the registered checkpoint) or expert")
    args = p.parse_args()
    n = args.ticks
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    for gripper in GRIPPERS:
        r = run(gripper, n, args.policy)
        own = r["controller"] + r["observation"]
        phys = r["physics"]
        print(f"gear x {gripper}: loop {1 / r['loop']:.0f} ticks/s, raw physics {r['raw steps/s']:.0f} steps/s "
              f"({r['raw physics'] * 1e3:.3f} ms per 8 steps at rest)")
        for key in ("physics", "controller", "observation", "contact report", "policy"):
            print(f"    {key:15s} {r[key] * 1e6:8.1f} us/tick  {r[key] / phys * 100:5.1f}% of physics")
        print(f"    own cost (controller, clamp, observation): {own / phys * 100:.1f}% of the loop's physics "
              f"(target <= 25%); with the contact report {(own + r['contact report']) / phys * 100:.1f}%; "
              f"against the scene at rest {own / r['raw physics'] * 100:.1f}%; policy ({args.policy}) "
              f"{r['policy'] / phys * 100:.1f}% of the physics")
        if args.policy == "learned":
            from forgeplus_control.checkpoints import checkpoint_for

            net = load_checkpoint(checkpoint_for("gear", gripper))
            world = World(default_config("gear", gripper))
            stage(world, 0)
            x = np.array([observation_features(world.observe(), f, dim=net.obs_dim) for f in (5.0, 10.0, 60.0, 120.0)])
            c = forward_costs(net, x)
            print(f"    network forward alone: numpy {c['numpy'] * 1e6:.1f} us, torch {c['torch'] * 1e6:.1f} us per "
                  f"call; largest difference {c['max_abs_diff']:.2e}")


if __name__ == "__main__":
    main()
