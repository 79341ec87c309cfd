"""``sweep``: cells of budget x recovery x gripper x class x disturbance x N episodes on the graph.

    .venv/bin/python -m forgeplus_eval.sweep --quick --out results/quick
    .venv/bin/python -m forgeplus_eval.sweep --gripper franka_hand robotiq_2f140 --disturbance slip \\
        --recovery supervisor none --episodes 16 --out results/slip

(``ros2 run forgeplus_eval sweep`` on a ROS 2 machine.) Each cell starts its own graph
through ``forgeplus_bringup`` (evaluator, sim, supervisor and control nodes, each in its
own process), runs seeded episodes (episode i of a cell uses seed ``--seed + i``, so a
cell is reproducible), prints progress and a paper-style table, and writes
``sweep.json``, ``sweep.csv`` and ``sweep.md`` to ``--out``, with each cell's bags and
``episodes.jsonl`` under ``--out/<cell>/``. Results are rewritten after every episode.
``--policy`` is ``learned`` (the default: each gripper's registered checkpoint,
``forgeplus_control.checkpoints``), ``expert`` (the training-only scripted expert, and
every result file says so) or the path of a learned-policy checkpoint
(``forgeplus_train.train_bc``).
"""
from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from forgeplus_control.primitives import MENU
from forgeplus_llm.backends import BACKENDS
from forgeplus_llm.baselines import SELECTOR_BASELINES
from forgeplus_sim.config import DISTURBANCES, GRIPPERS, TASKS

from .budget_baselines import BUDGET_BASELINES, baseline_budget
from .tables import write_tables

__all__ = ["main", "BUDGETS"]

BUDGETS = ("default", "supervisor", *BUDGET_BASELINES)  # default: the class budget of the paper
RECOVERY_BASELINES = SELECTOR_BASELINES  # served by the supervisor node, labelled ("none" is a recovery of its own here)
QUICK = {"gripper": ["franka_hand"], "object_class": ["abs_gear"], "disturbance": ["none", "slip_tilt"],
         "recovery": ["supervisor"], "budget": ["default"], "episodes": 2}
COLUMNS = ("cell", "episodes", "success", "breaks", "timeouts", "attempts_mean", "peak_mean_n", "peak_max_n",
           "over_budget", "bad_releases", "release_mean_n", "f_max_mean_n", "wall_s")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m forgeplus_eval.sweep", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="gear", choices=TASKS)
    p.add_argument("--gripper", nargs="+", default=["franka_hand"], help=", ".join(GRIPPERS))
    p.add_argument("--object-class", nargs="+", default=["abs_gear"])
    p.add_argument("--disturbance", nargs="+", default=["slip"],
                   help="; ".join(f"{task}: {', '.join(names)}" for task, names in DISTURBANCES.items()))
    p.add_argument("--recovery", nargs="+", default=["supervisor"],
                   help=f"supervisor (its --backend decides), none, a fixed menu action ({', '.join(MENU)}), or a "
                        f"baseline: {', '.join(RECOVERY_BASELINES)}")
    p.add_argument("--budget", nargs="+", default=["default"], help=f"budget setters: {', '.join(BUDGETS)}")
    p.add_argument("--backend", default="reasoned", help=f"the supervisor's backend: {', '.join(BACKENDS)}")
    p.add_argument("--base-url", default=None)
    p.add_argument("--model", default=None)
    p.add_argument("--episodes", type=int, default=4)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--flow", default="pinned")
    p.add_argument("--policy", default="learned",
                   help="learned (the default: each gripper's registered checkpoint), expert (the training-only "
                        "scripted expert) or the path of a learned-policy checkpoint")
    p.add_argument("--step-cap-s", type=float, default=30.0)
    p.add_argument("--quick", action="store_true", help="the README's small sweep (2 cells x 2 episodes)")
    p.add_argument("--out", type=Path, default=Path("results/sweep"))
    return p


def _row(name: str, records: list[dict[str, Any]], wall_s: float) -> dict[str, Any]:
    peaks = np.array([float(r["verdict"]["peak_contact_n"]) for r in records]) if records else np.zeros(1)
    released = [float(r["control"]["release_contact_n"]) for r in records
                if r["control"].get("release_contact_n") is not None]
    return {
        "cell": name, "episodes": len(records),
        "success": sum(bool(r["control"]["success"]) for r in records),
        "breaks": sum(bool(r["verdict"]["broken"]) for r in records),
        "timeouts": sum(bool(r["control"]["timed_out"]) for r in records),
        "attempts_mean": round(float(np.mean([r["control"]["attempts"] for r in records])) if records else 0.0, 2),
        "peak_mean_n": round(float(peaks.mean()), 2), "peak_max_n": round(float(peaks.max()), 2),
        "over_budget": sum(bool(r["verdict"]["over_budget"]) for r in records),
        "bad_releases": sum(bool(r["control"].get("bad_release")) for r in records),
        "release_mean_n": round(float(np.mean(released)), 2) if released else None,
        "f_max_mean_n": round(float(np.mean([r["f_max_n"] for r in records])) if records else 0.0, 2),
        "wall_s": round(wall_s, 1),
    }


def _write(out: Path, config: dict[str, Any], rows: list[dict[str, Any]], episodes: list[dict[str, Any]]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "sweep.json").write_text(json.dumps({"config": config, "cells": rows, "episodes": episodes}, indent=1))
    write_tables(out, "sweep", COLUMNS, rows, preamble=f"Policy: {config['policy_note']}.")


def _check(args: argparse.Namespace) -> str:
    """What is wrong with the requested cells ("" if nothing), naming the valid choices."""
    from forgeplus_bringup.config import GRAPH_RECOVERIES
    from forgeplus_sim import default_config
    from forgeplus_sim.errors import ForgeplusError

    recoveries = (*GRAPH_RECOVERIES, *RECOVERY_BASELINES)
    bad = [r for r in args.recovery if r not in recoveries]
    if bad:
        return f"unknown recovery {bad[0]!r}; valid: {', '.join(recoveries)}"
    if "supervisor" in args.budget and args.backend in RECOVERY_BASELINES:
        return f"--budget supervisor needs an LLM backend ({', '.join(BACKENDS)}), not {args.backend!r}"
    for gripper, object_class, disturbance in itertools.product(args.gripper, args.object_class, args.disturbance):
        try:
            default_config(args.task, gripper, object_class, flow=args.flow, disturbance=disturbance)
        except ForgeplusError as err:
            return str(err)
    return ""


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.quick:
        for key, value in QUICK.items():
            setattr(args, key, value)
    bad = [b for b in args.budget if b not in BUDGETS]
    if bad:
        print(f"error: unknown budget {bad[0]!r}; valid: {', '.join(BUDGETS)}", file=sys.stderr)
        return 2
    problem = _check(args)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    from forgeplus_control.errors import PolicyError
    from forgeplus_control.policy import policy_note

    try:
        note = "; ".join(f"{g}: {policy_note(args.policy, args.task, g)}" for g in args.gripper)
    except PolicyError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    config = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}
    config["policy_note"] = note
    rows: list[dict[str, Any]] = []
    episodes: list[dict[str, Any]] = []
    cells = list(itertools.product(args.budget, args.recovery, args.gripper, args.object_class, args.disturbance))
    t_sweep = time.perf_counter()
    for n_cell, cell in enumerate(cells, 1):
        name = "-".join(cell)
        t_cell = time.perf_counter()

        def progress(records: list[dict[str, Any]]) -> None:
            _write(args.out, config, [*rows, _row(name, records, time.perf_counter() - t_cell)], episodes)

        records = _run_cell(args, cell, f"[cell {n_cell}/{len(cells)} {name}]", episodes, progress)
        rows.append(_row(name, records, time.perf_counter() - t_cell))
        _write(args.out, config, rows, episodes)
    print((args.out / "sweep.md").read_text())
    print(f"sweep: {len(cells)} cell(s), {len(episodes)} episode(s) in {time.perf_counter() - t_sweep:.0f} s; "
          f"results in {args.out}/sweep.{{json,csv,md}}, bags under {args.out}/<cell>/", file=sys.stderr)
    return 0


def _graph_config(args: argparse.Namespace, cell: tuple[str, str, str, str, str]) -> Any:
    """The graph of one cell (budget, recovery, gripper, object class, disturbance): a
    recovery baseline is served by the supervisor node, labelled."""
    from forgeplus_bringup.config import GraphConfig

    _budget, recovery, gripper, object_class, disturbance = cell
    options = {k: v for k, v in (("base_url", args.base_url), ("model", args.model)) if v}
    baseline = recovery in RECOVERY_BASELINES
    return GraphConfig(task=args.task, gripper=gripper, object_class=object_class, flow=args.flow,
                       disturbance=disturbance, recovery="supervisor" if baseline else recovery,
                       backend=recovery if baseline else args.backend, backend_options={} if baseline else options,
                       allow_force_escalation=recovery == "press_harder", step_cap_s=args.step_cap_s,
                       policy=args.policy if args.policy in ("expert", "learned") else str(Path(args.policy).resolve()),
                       out_dir=str(args.out / "-".join(cell)))


def _run_cell(args: argparse.Namespace, cell: tuple[str, str, str, str, str], label: str,
              episodes: list[dict[str, Any]], progress: Callable[[list[dict[str, Any]]], None]) -> list[dict[str, Any]]:
    """One cell's episodes on a graph of its own (episode i: seed ``--seed + i``); each is added
    to ``episodes`` and ``progress`` told after it. The cell's records."""
    from forgeplus_bringup.graph import Graph

    budget, _recovery, _gripper, object_class, _disturbance = cell
    name = "-".join(cell)
    records: list[dict[str, Any]] = []
    with Graph(_graph_config(args, cell)) as graph:
        shared = graph.set_budget(object_class)["f_max_n"] if budget == "supervisor" else 0.0
        for i in range(args.episodes):
            seed = args.seed + i
            f_max = shared if budget == "supervisor" else (
                0.0 if budget == "default" else baseline_budget(budget, object_class, seed).f_max_n)
            result = graph.run_episode(seed, f_max)
            control, verdict = result["control"], result["verdict"]
            record = {"cell": name, "seed": seed, "f_max_n": control["f_max_n"], "control": control, "verdict": verdict}
            records.append(record)
            episodes.append({k: v for k, v in record.items() if k != "control"} | {
                "success": control["success"], "attempts": control["attempts"],
                "decisions": [d["action"] for d in control["decisions"]]})
            print(f"{label} episode {i + 1}/{args.episodes} seed {seed}: "
                  f"{'SEATED' if control['success'] else 'fail'}{' BROKEN' if verdict['broken'] else ''} "
                  f"peak {verdict['peak_contact_n']:.1f} N, decisions {[d['action'] for d in control['decisions']]}",
                  file=sys.stderr, flush=True)
            progress(records)
    return records


if __name__ == "__main__":
    sys.exit(main())
