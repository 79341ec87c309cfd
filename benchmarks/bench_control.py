"""Benchmark (not a test): the fast loop's cost against the physics of the same scene.

In one run, per gripper (gear task, part held at the hand-off, the expert inserting):

- control ticks/s of the full loop (policy + impedance law + ForceClamp + observation +
  contact report + physics), and raw physics steps/s of the same scene (mj_step alone,
  from the same start state);
- per tick, where the time goes: the physics of the loop's own ticks (timed inside the
  loop: a held part in contact costs more physics than the scene at rest), the
  controller (command + law, ForceClamp included), the observation, the contact report
  (the simulator's sensing: it runs in the sim node of the graph) and the policy (the
  training-only expert here; a learned network later);
- the loop's own cost (controller, clamp, observation) as a share of the physics time
  of its ticks. Target of issue 3: at most 25%. Shares that also count the contact
  report, and against the at-rest physics, are printed too.

    .venv/bin/python benchmarks/bench_control.py [--ticks 400]
"""
from __future__ import annotations

import argparse
import os
import time
from collections import defaultdict
from collections.abc import Callable
from typing import Any

import mujoco

from forgeplus_control import ForceClamp
from forgeplus_control.expert import ScriptedExpert
from forgeplus_control.impedance import ImpedanceController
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


def run(gripper: str, n: int) -> dict[str, float]:
    world = World(default_config("gear", gripper))
    stage(world, 0)
    start = mujoco.MjData(world.model)
    mujoco.mj_copyData(start, world.model, world.data)
    clamp = ForceClamp(10.0)
    ctrl = ImpedanceController(world, clamp)
    expert = ScriptedExpert(world, ctrl, 10.0)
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
            a = expert.act()
            spent["policy"] += time.perf_counter() - t
            t = time.perf_counter()
            ctrl.command(a.dpos_m, a.drot_rad, a.f_cmd_n)
            world.set_grip(closed=not a.release)
            spent["controller"] += time.perf_counter() - t
            world.step(law, hold=True)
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


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--ticks", type=int, default=400)
    n = p.parse_args().ticks
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    for gripper in GRIPPERS:
        r = run(gripper, n)
        own = r["controller"] + r["observation"]
        phys = r["physics"]
        print(f"gear x {gripper}: loop {1 / r['loop']:.0f} ticks/s, raw physics {r['raw steps/s']:.0f} steps/s "
              f"({r['raw physics'] * 1e3:.3f} ms per 8 steps at rest)")
        for key in ("physics", "controller", "observation", "contact report", "policy"):
            print(f"    {key:15s} {r[key] * 1e6:8.1f} us/tick  {r[key] / phys * 100:5.1f}% of physics")
        print(f"    own cost (controller, clamp, observation): {own / phys * 100:.1f}% of the loop's physics "
              f"(target <= 25%); with the contact report {(own + r['contact report']) / phys * 100:.1f}%; "
              f"against the scene at rest {own / r['raw physics'] * 100:.1f}%")


if __name__ == "__main__":
    main()
