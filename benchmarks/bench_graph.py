"""Benchmark (not a test): the fast loop on the ROS 2 graph against the in-process gate.

In one run on this machine:

1. Lockstep throughput, control ticks per second of wall time (staging included), on the
   same seeded episodes (gear, Franka hand, ABS, no disturbance, no recovery):
   - in-process: ``forgeplus_control.episode.run_episode`` on a plain world, the same
     learned skill as the graphs (the registered checkpoint);
   - split graph: sim, control, evaluator and supervisor each in its own process;
   - composed: sim, control and evaluator in one process (the supervisor apart).
   The graph's time is the ``run_episode`` service call (the verdict comes after).
   Targets of issue 5: split >= 50% of in-process, composed >= 80%. The three must give
   the same episodes (checked and printed). Both graphs are up at once and the modes take
   turns episode by episode (in-process, split, composed, next seed), so that a host whose
   speed drifts (a shared VM) slows all three alike; each episode's rates are printed.
2. Real time: the split graph with ``clock: realtime``, a slip disturbance and the
   supervisor answering every recovery decision after a deliberate 3 s delay, run until
   ``--realtime-ticks`` ticks: tick period p50/p99/max, missed deadlines (target 0),
   how many of them fell while a decision was pending, the physics and control times of
   the ticks just before each miss, and the overruns: ticks whose physics left the control
   node less than its share of the period (``forgeplus_sim.realtime``), after which the
   sim waited and fell behind the wall clock (how far, in total, is printed). It runs
   once per ``--realtime-latency-ticks`` value (default ``1 0``): 1, the default graph, a
   command may be one tick old (the control node computes while the sim steps); 0, the
   command must answer the last tick (the serial share), as ``forgeplus_sim.realtime``
   describes. The scheduling each node got (SCHED_FIFO for sim and control where
   permitted) is printed with it, and the CPU time the hypervisor took from this VM
   meanwhile (steal): in all, and how many missed deadlines had steal in the 30 ms and
   100 ms before them, beside how often any moment of the run had (the base rate).

    .venv/bin/python benchmarks/bench_graph.py [--episodes 6] [--realtime-ticks 10000] [--realtime-latency-ticks 1 0]
        [--out results/bench_graph]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from forgeplus_bringup.config import GraphConfig
from forgeplus_bringup.graph import Graph
from forgeplus_control.budgets import default_budget_n
from forgeplus_control.episode import run_episode
from forgeplus_control.policy import skill_factory
from forgeplus_sim import World, default_config

PERIOD_MS = 1000.0 / 120.0
_SAME_KEYS = ("seated", "ticks", "staging_ticks", "peak_contact_n", "peak_command_n", "final_tilt_deg")


def _in_process(seed: int) -> tuple[int, float, dict[str, Any]]:
    """One episode in this process: its ticks, wall time [s] and record."""
    config = default_config("gear", "franka_hand")
    world = World(config)
    skill = skill_factory("learned", config.task, config.gripper)  # the graphs' default policy
    start = time.perf_counter()
    r = run_episode(world, seed, default_budget_n(config.object_class), None, skill=skill)
    return r.ticks + r.staging_ticks, time.perf_counter() - start, {k: getattr(r, k) for k in _SAME_KEYS}


def _on_graph(graph: Graph, seed: int) -> tuple[int, float, dict[str, Any]]:
    """One episode on ``graph``: its ticks, wall time [s] (the run_episode call) and record."""
    rec = graph.run_episode(seed)
    c = rec["control"]
    return c["ticks"] + c["staging_ticks"], rec["episode_wall_s"], {k: c[k] for k in _SAME_KEYS}


def _steal_count() -> int | None:
    """CPU time the hypervisor took from this VM's cores since boot, all cores summed
    (``steal`` in /proc/stat) [clock ticks]; None where there is no such count."""
    try:
        return int(Path("/proc/stat").read_text().split("\n", 1)[0].split()[8])
    except (OSError, IndexError, ValueError):
        return None


class _StealSampler(threading.Thread):
    """The hypervisor's steal count (``/proc/stat``, all cores) every 10 ms, with its
    ``time.monotonic()``: to tell whether a missed deadline came just after the host took
    this VM's cores, and how often that happens at any moment of the run (the base rate).
    The count is in clock ticks (10 ms here), so a window shorter than that says little."""

    def __init__(self, every_s: float = 0.01) -> None:
        super().__init__(daemon=True)
        self.every_s = every_s
        self.times_s: list[float] = []
        self.counts: list[int] = []
        self._stop_event = threading.Event()

    def run(self) -> None:
        while not self._stop_event.is_set():
            if (count := _steal_count()) is None:
                return  # no steal count here: the attribution is then not printed
            self.times_s.append(time.monotonic())
            self.counts.append(count)
            self._stop_event.wait(self.every_s)

    def stop(self) -> None:
        self._stop_event.set()
        self.join()

    def total_ms(self) -> float | None:
        """The steal over the whole sampling [ms]."""
        if len(self.counts) < 2:
            return None
        return round((self.counts[-1] - self.counts[0]) * 1000.0 / os.sysconf("SC_CLK_TCK"), 1)

    def stolen_before(self, at_s: list[float], window_s: float) -> list[bool]:
        """For each time: did the steal count grow in the ``window_s`` before it?"""
        t, c = np.asarray(self.times_s), np.asarray(self.counts)
        if len(t) < 2:
            return []
        lo = np.clip(np.searchsorted(t, np.asarray(at_s) - window_s) - 1, 0, len(t) - 1)
        hi = np.clip(np.searchsorted(t, np.asarray(at_s)), 0, len(t) - 1)  # the first sample at or after
        return [bool(v) for v in c[hi] > c[lo]]

    def base_rate(self, window_s: float) -> float | None:
        """The share of the run's sampled moments with steal in the ``window_s`` before."""
        if len(self.times_s) < 2:
            return None
        return float(np.mean(self.stolen_before(self.times_s[1:], window_s)))


def _phase_at(phase_log: list[list[Any]], tick: int) -> str:
    label = "staging"
    for first, name, _attempt in phase_log:
        if first > tick:
            break
        label = name
    return str(label)


def _pending_s(phase_log: list[list[Any]]) -> list[float]:
    """How long each decision was pending [s of sim time = wall time in real time]."""
    return [(nxt[0] - cur[0]) / 120.0 for cur, nxt in zip(phase_log, phase_log[1:]) if cur[1] == "await_decision"]


_STEAL_WINDOWS_S = (0.03, 0.1)  # how far before a missed deadline to look for steal


def _realtime(target_ticks: int, out: Path, latency_ticks: int) -> dict[str, Any]:
    config = GraphConfig(recovery="supervisor", disturbance="slip_tilt", clock="realtime", out_dir=str(out),
                         backend="reasoned", backend_options={"delay_s": 3.0},
                         realtime_latency_ticks=latency_ticks)
    periods: list[float] = []
    physics: list[float] = []
    control: list[float] = []
    missed, missed_pending, decisions, episodes, overruns, behind_ms = 0, 0, 0, 0, 0, 0.0
    around_ms: list[float] = []  # the longest physics among the ticks just before each miss
    around_control_ms: list[float] = []  # the longest control-node time among the ticks just before each miss
    by_phase: dict[str, int] = {}
    with Graph(config) as graph:
        scheduling = graph.scheduling()
        print(f"  scheduling: {scheduling}", flush=True)
        seed = 0
        sampler = _StealSampler()
        sampler.start()
        missed_at_s: list[float] = []
        while len(periods) < target_ticks:
            rec = graph.run_episode(seed, timeout_s=900.0)
            c = rec["control"]
            rt = c["realtime"]
            with (out / "control_records.jsonl").open("a") as f:  # every tick's timing, to plot
                f.write(json.dumps(c) + "\n")
            episodes += 1
            decisions += len(c["decisions"])
            periods += rt["periods_ms"]
            physics += rt["physics_ms"]
            control += rt["control_ms"]
            missed += rt["missed_deadlines"]
            missed_at_s += rt.get("missed_at_monotonic_s", [])
            overruns += rt["overruns"]
            behind_ms += rt["behind_ms"]
            for tick in rt["missed_at_tick"]:
                phase = _phase_at(c["phase_log"], tick)
                by_phase[phase] = by_phase.get(phase, 0) + 1
                if phase == "await_decision":
                    missed_pending += 1
                # periods/physics index i is the episode's tick i + 2
                lo, hi = max(0, tick - 4), max(1, tick - 1)
                around_ms.append(max(rt["physics_ms"][lo:hi], default=0.0))
                around_control_ms.append(max(rt["control_ms"][lo:hi], default=0.0))
            pending = _pending_s(c["phase_log"])
            print(f"  real time: episode {episodes} (seed {seed}): {len(rt['periods_ms']) + 1} ticks, "
                  f"{rt['missed_deadlines']} missed, {rt['overruns']} overruns, {rt['placements']} placements, "
                  f"decisions {[d['action'] for d in c['decisions']]} "
                  f"(pending {[round(v, 2) for v in pending]} s of sim time); {len(periods)} ticks so far", flush=True)
            seed += 1
        sampler.stop()
    p, ph, co = np.asarray(periods), np.asarray(physics), np.asarray(control)
    return {
        "latency_ticks": latency_ticks, "scheduling": scheduling, "episodes": episodes, "ticks": len(periods),
        "decisions": decisions,
        "period_p50_ms": float(np.percentile(p, 50)), "period_p99_ms": float(np.percentile(p, 99)),
        "period_max_ms": float(p.max()), "missed_deadlines": missed, "missed_while_decision_pending": missed_pending,
        "overruns": overruns, "behind_ms": behind_ms,
        "physics_p50_ms": float(np.percentile(ph, 50)), "physics_p99_ms": float(np.percentile(ph, 99)),
        "physics_max_ms": float(ph.max()), "ticks_with_physics_over_period": int((ph > PERIOD_MS).sum()),
        "control_p50_ms": float(np.percentile(co, 50)), "control_p99_ms": float(np.percentile(co, 99)),
        "control_max_ms": float(co.max()),
        "before_misses_physics_control_ms": sorted((round(a, 2), round(b, 2)) for a, b in zip(around_ms, around_control_ms)),
        "missed_by_phase": by_phase, "host_steal_ms": sampler.total_ms(),
        # for each window: (misses with steal in the window before them, the run's moments with steal in such a window)
        "steal_before_misses": {f"{w * 1e3:.0f}ms": (sum(sampler.stolen_before(missed_at_s, w)), sampler.base_rate(w))
                                for w in _STEAL_WINDOWS_S},
    }


def _lockstep(seeds: list[int], out: Path) -> dict[str, Any]:
    print(f"lockstep, {len(seeds)} episodes per mode (gear, franka_hand, abs_gear, no disturbance), "
          "the modes taking turns", flush=True)
    modes = ("in-process", "split", "composed")
    ticks = dict.fromkeys(modes, 0)
    wall = dict.fromkeys(modes, 0.0)
    records: dict[str, list[dict[str, Any]]] = {m: [] for m in modes}
    shares: dict[str, list[float]] = {"split": [], "composed": []}  # per seed, of the in-process rate
    with Graph(GraphConfig(recovery="none", compose=False, out_dir=str(out / "split"))) as split, \
            Graph(GraphConfig(recovery="none", compose=True, out_dir=str(out / "composed"))) as composed:
        split.run_episode(seeds[0])  # warm-up: DDS matching, first-call costs
        composed.run_episode(seeds[0])
        for seed in seeds:
            runs = {"in-process": _in_process(seed), "split": _on_graph(split, seed),
                    "composed": _on_graph(composed, seed)}
            for mode, (n, s, rec) in runs.items():
                ticks[mode] += n
                wall[mode] += s
                records[mode].append(rec)
            for mode in ("split", "composed"):
                shares[mode].append((runs[mode][0] / runs[mode][1]) / (runs["in-process"][0] / runs["in-process"][1]))
            print(f"  seed {seed}: " + ", ".join(f"{m} {n / s:.0f} ticks/s" for m, (n, s, _) in runs.items()),
                  flush=True)
    rate_in, rate_split, rate_comp = (ticks[m] / wall[m] for m in modes)
    same = records["in-process"] == records["split"] == records["composed"]
    print("\n| mode | ticks/s | share of in-process | target |\n|---|---|---|---|")
    print(f"| in-process gate | {rate_in:.0f} | 100% | |")
    print(f"| split graph (4 processes) | {rate_split:.0f} | {rate_split / rate_in:.0%} | >= 50% |")
    print(f"| composed (sim+control+evaluator, supervisor apart) | {rate_comp:.0f} | {rate_comp / rate_in:.0%} | >= 80% |")
    print("median over seeds of the share of that seed's in-process rate: "
          f"split {np.median(shares['split']):.0%}, composed {np.median(shares['composed']):.0%}")
    print(f"same episodes in all three modes: {'yes' if same else 'NO'}")
    return {"episodes": len(seeds), "in_process_ticks_per_s": rate_in, "split_ticks_per_s": rate_split,
            "composed_ticks_per_s": rate_comp, "split_share": rate_split / rate_in,
            "composed_share": rate_comp / rate_in, "split_share_median": float(np.median(shares["split"])),
            "composed_share_median": float(np.median(shares["composed"])), "same_episodes": same}


def _print_realtime(rt: dict[str, Any]) -> None:
    print(f"\ncommands up to {rt['latency_ticks']} tick(s) old allowed; scheduling {rt['scheduling']}")
    print(f"| ticks | period p50 / p99 / max [ms] | missed deadlines | while a decision was pending | "
          f"physics p50 / p99 / max [ms] | ticks whose physics > {PERIOD_MS:.2f} ms |\n|---|---|---|---|---|---|")
    print(f"| {rt['ticks']} | {rt['period_p50_ms']:.2f} / {rt['period_p99_ms']:.2f} / {rt['period_max_ms']:.2f} | "
          f"{rt['missed_deadlines']} | {rt['missed_while_decision_pending']} | {rt['physics_p50_ms']:.2f} / "
          f"{rt['physics_p99_ms']:.2f} / {rt['physics_max_ms']:.2f} | {rt['ticks_with_physics_over_period']} |")
    print(f"overruns (physics left the control node less than its share; the sim waited): {rt['overruns']}, "
          f"setting the sim {rt['behind_ms']:.0f} ms behind the wall clock in all")
    print(f"control node from answer to next command p50 / p99 / max [ms]: {rt['control_p50_ms']:.2f} / "
          f"{rt['control_p99_ms']:.2f} / {rt['control_max_ms']:.2f}; CPU time the hypervisor took from this VM "
          f"meanwhile (steal, both cores): {rt['host_steal_ms']} ms")
    for window, (after_steal, base) in rt["steal_before_misses"].items():
        if base is not None:
            print(f"missed deadlines with steal in the {window} before: {after_steal} of {rt['missed_deadlines']} "
                  f"(moments of the run with steal in the {window} before: {base:.1%})")
    print(f"{rt['decisions']} decisions in {rt['episodes']} episodes; missed by phase: {rt['missed_by_phase']}; "
          f"longest (physics, control) just before each miss [ms]: {rt['before_misses_physics_control_ms']}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=6, help="lockstep episodes per mode (0: skip)")
    p.add_argument("--realtime-ticks", type=int, default=10_000, help="real-time ticks to run (0: skip)")
    p.add_argument("--realtime-latency-ticks", type=int, nargs="+", default=[1, 0],
                   help="one real-time run per value: how many ticks old a command may be")
    p.add_argument("--out", type=Path, default=Path("results/bench_graph"), help="bags, logs and bench.json")
    args = p.parse_args(argv)
    if args.out.exists():
        shutil.rmtree(args.out)
    report: dict[str, Any] = {}
    if args.episodes > 0:
        report["lockstep"] = _lockstep(list(range(args.episodes)), args.out)
    if args.realtime_ticks > 0:
        report["realtime"] = []
        for latency in args.realtime_latency_ticks:
            print(f"\nreal time, until {args.realtime_ticks} ticks (slip, supervisor 'reasoned' with a 3 s delay), "
                  f"commands up to {latency} tick(s) old", flush=True)
            report["realtime"].append(_realtime(args.realtime_ticks, args.out / f"realtime_latency{latency}", latency))
        for rt in report["realtime"]:
            _print_realtime(rt)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench.json").write_text(json.dumps(report, indent=2))
    print(f"\nwritten: {args.out / 'bench.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
