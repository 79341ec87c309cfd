"""Benchmark (not a test): how fast a sweep runs on this machine, serially, on 2 local workers
and on a local Ray head with 2 CPUs, in one run; and the graph's share of the in-process loop.

1. The fast loop (``bench_graph.py``'s lockstep part): the composed and the split graph
   against the in-process loop, ticks per second, median over seeds (targets of issue 15:
   composed >= 80%, split >= 50%).
2. One sweep (gear, Franka hand, ABS; no disturbance and a tilted slip; the supervisor's
   recovery; ``--episodes`` per cell, composed graphs) three times: ``--workers 1``,
   ``--workers 2`` and ``--workers 2 --ray local``, ``--rounds`` times (every other round in
   reverse order). Each run's wall time is the whole command (Ray's start and stop
   included); per runner, episodes per minute over its rounds and the ratio to 1 worker;
   every run must give the same episodes (checked and printed).
3. What that projects for the paper's full protocol (:data:`PAPER_PROTOCOL`, its episode
   counts) on a cluster of N such machines, at this run's 2-worker Ray rate per machine.

    .venv/bin/python benchmarks/bench_sweep.py [--episodes 24] [--rounds 2] [--graph-episodes 6] [--out results/bench_sweep]
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_graph import _lockstep  # noqa: E402

# the paper's protocol in episodes (forge-plus-paper.tex, sections 5-6): 256 per gear gate
# cell (2 grippers x 2 classes, pinned), 64 per table-pick and bottle cell (2 x 2 each), about
# 200 per budget cell (4 setters), 25 per recovery cell (5 selectors x 2 grippers)
PAPER_PROTOCOL = {"gear gates, pinned": 256 * 4, "gear gates, table pick": 64 * 4, "bottle gates": 64 * 4,
                  "budget table": 200 * 4, "recovery sweep": 25 * 5 * 2}
SWEEP = ["--recovery", "supervisor", "--disturbance", "none", "slip_tilt", "--seed", "7200"]
RUNS = {"1 worker": ["--workers", "1"], "2 workers": ["--workers", "2"],
        "Ray local, 2 workers": ["--workers", "2", "--ray", "local"]}


def _sweep(name: str, how: list[str], episodes: int, out: Path) -> dict[str, Any]:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "forgeplus_eval.sweep", *SWEEP, "--episodes", str(episodes), *how,
                    "--out", str(out)], check=True, capture_output=True)
    wall = time.perf_counter() - start
    body = json.loads((out / "sweep.json").read_text())
    n = len(body["episodes"])
    print(f"  {name}: {n} episodes in {wall:.1f} s, {60 * n / wall:.1f} episodes/min", flush=True)
    return {"wall_s": wall, "episodes": n, "per_min": 60 * n / wall,
            "same": {"episodes": body["episodes"], "cells": body["cells"]}}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=24, help="episodes per cell of the sweep (2 cells)")
    p.add_argument("--rounds", type=int, default=2, help="runs of each runner, the order reversed every other round")
    p.add_argument("--graph-episodes", type=int, default=6, help="episodes per mode of the fast-loop part (0: skip)")
    p.add_argument("--out", type=Path, default=Path("results/bench_sweep"))
    args = p.parse_args(argv)
    if args.out.exists():
        shutil.rmtree(args.out)
    args.out.mkdir(parents=True)
    report: dict[str, Any] = {}
    if args.graph_episodes > 0:
        report["graph"] = _lockstep(list(range(args.graph_episodes)), args.out / "graph")
    print(f"\none sweep of 2 cells x {args.episodes} episodes, three ways, {args.rounds} round(s) "
          "(every other round in reverse order, so that a host whose speed drifts slows all alike)", flush=True)
    tries: dict[str, list[dict[str, Any]]] = {name: [] for name in RUNS}
    for k in range(args.rounds):
        for name in (list(RUNS) if k % 2 == 0 else list(RUNS)[::-1]):
            folder = args.out / f"{name.replace(' ', '_').replace(',', '')}.{k}"
            tries[name].append(_sweep(name, RUNS[name], args.episodes, folder))
    runs = {name: {"wall_s": sum(t["wall_s"] for t in ts), "episodes": sum(t["episodes"] for t in ts),
                   "per_min": 60 * sum(t["episodes"] for t in ts) / sum(t["wall_s"] for t in ts),
                   "rounds_per_min": [t["per_min"] for t in ts]} for name, ts in tries.items()}
    base = runs["1 worker"]["per_min"]
    same = all(t["same"] == tries["1 worker"][0]["same"] for ts in tries.values() for t in ts)
    print("\n| runner | episodes/min | ratio to 1 worker | per round |\n|---|---|---|---|")
    for name, r in runs.items():
        print(f"| {name} | {r['per_min']:.1f} | {r['per_min'] / base:.2f} | "
              f"{', '.join(f'{x:.1f}' for x in r['rounds_per_min'])} |")
    print(f"same episodes and rows in every run: {'yes' if same else 'NO'}")
    total = sum(PAPER_PROTOCOL.values())
    rate = runs["Ray local, 2 workers"]["per_min"]
    print(f"\nthe paper's protocol: {total} episodes ({', '.join(f'{k} {v}' for k, v in PAPER_PROTOCOL.items())}); "
          f"at {rate:.1f} episodes/min per machine (this run's mix: half of them clean, half a slip recovered):")
    projection = {n: total / (rate * n) for n in (1, 2, 4, 8, 16)}
    for n, minutes in projection.items():
        print(f"  {n:>2} machine(s): {minutes:.0f} min")
    report["sweeps"] = runs
    report.update({"same_episodes": same, "paper_protocol_episodes": total,
                   "projected_min_by_machines": projection})
    (args.out / "bench.json").write_text(json.dumps(report, indent=2))
    print(f"\nwritten: {args.out / 'bench.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
