"""``sweep``: cells of budget x recovery x gripper x class x disturbance x N episodes on the graph.

    .venv/bin/python -m forgeplus_eval.sweep --quick --out results/quick
    .venv/bin/python -m forgeplus_eval.sweep --gripper franka_hand robotiq_2f140 --disturbance slip \\
        --recovery supervisor none --episodes 16 --out results/slip

(``ros2 run forgeplus_eval sweep`` on a ROS 2 machine.) A sweep is cut into shards, a cell
and a run of its seeds (:mod:`.shards`); each shard runs on a graph of its own, started
through ``forgeplus_bringup`` on its own DDS domain (the composed graph by default, a process
per node with ``--graph split``). The shards run one after another (``--workers 1``), on a
pool of worker processes (``--workers N``, by default one per core) or as Ray tasks
(``--ray local`` or ``--ray ADDRESS``): episode i of a cell has seed ``--seed + i`` whoever
runs it, so the results are the same either way. A node that dies is noticed at once, its
episode recorded as lost to the infrastructure and rerun on a restarted graph; a worker that
dies costs a retry of its shard; a shard that fails for good is named with its error and the
rest go on; ``--resume`` continues an interrupted sweep. A write that fails for space or
permission (in ``--out``, or a node's) stops the sweep at once with one line naming the folder
and the command that continues it, keeping every episode it committed (exit code 3; not
retried as a node's death). One progress display counts per
cell, with episodes per minute and an ETA. Results (:mod:`.sweep_results`) are rewritten
as each shard finishes: ``sweep.json``, ``sweep.csv`` and ``sweep.md`` in ``--out``, each
cell's bags and ``episodes.jsonl`` under ``--out/<cell>/``.
``--policy`` is ``learned`` (the default: each gripper's registered checkpoint,
``forgeplus_control.checkpoints``), ``expert`` (the training-only scripted expert, and
every result file says so) or the path of a learned-policy checkpoint
(``forgeplus_train.train_bc``).

Each cell's row counts its ``backend_failures``: its episodes' decisions the supervisor's backend
gave no usable answer to (:func:`forgeplus_eval.metrics.backend_failures`), and one more when the
cell ran on a budget the budget setter gave for want of a usable reply (``sweep.json``'s
``budgets`` mark such a class ``backend_failure`` and name the cells that counted it). A sweep
with any ends on a warning line naming the cells; ``--strict-backend`` makes it exit 1.
"""
from __future__ import annotations

import argparse
import itertools
import math
import os
import shlex
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from forgeplus_control.episode import episode_default
from forgeplus_control.primitives import MENU
from forgeplus_llm.backends import BACKENDS
from forgeplus_llm.baselines import CELL_RECOVERIES, SELECTOR_BASELINES
from forgeplus_llm.budget import budget_backend_failed
from forgeplus_sim.config import DISTURBANCES, GRIPPERS, TASKS

from .budget_baselines import BUDGETS
from .cells import Cell
from .errors import EvalError, StorageError, option_errors
from .metrics import cell_metrics, facts_from_record, split_cell, write_metric_tables
from .presets import PRESETS, SCALES, describe, run_preset
from .progress import SweepProgress
from .provenance import append_run
from .runners import PoolRunner, Runner, SerialRunner
from .shards import GRAPH_MODES, START_ATTEMPTS, Shard, SweepSpec, ask_budgets, plan_shards
from .sweep_request import CELL_OPTIONS, SweepRequest
from .sweep_results import SweepResults

__all__ = ["BUDGETS", "main", "request_of", "run_sweep"]

PRESET_SEED = 7200  # a preset's first seed: no training run used it (training seeds start at 100000)
QUICK = {"gripper": ["franka_hand"], "object_class": ["abs_gear"], "disturbance": ["none", "slip_tilt"],
         "recovery": ["supervisor"], "budget": ["supervisor"], "episodes": 2}


def _at_least(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer of at least ``minimum``."""
    def parse(text: str) -> int:
        value = int(text)
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {value}")
        return value
    return parse


def _positive(text: str) -> float:
    """An argparse type: a number above 0."""
    value = float(text)
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f"must be above 0, got {text}")
    return value


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m forgeplus_eval.sweep", description=__doc__, epilog=describe(),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", default=None, choices=PRESETS,
                   help="run one of the paper's experiments (its groups of cells: below) into --out/<group>/; "
                        "the cell options are then the preset's")
    p.add_argument("--scale", default="standard", choices=SCALES,
                   help="a preset's episodes per cell: smoke, standard (all in under an hour on 2 cores), full "
                        "(the paper's counts)")
    p.add_argument("--task", default=None, help=f"{', '.join(TASKS)} (default gear)")
    p.add_argument("--gripper", nargs="+", default=None, help=", ".join(GRIPPERS) + " (default franka_hand)")
    p.add_argument("--object-class", nargs="+", default=None, help="(default abs_gear)")
    p.add_argument("--disturbance", nargs="+", default=None,
                   help="; ".join(f"{task}: {', '.join(names)}" for task, names in DISTURBANCES.items()))
    p.add_argument("--recovery", nargs="+", default=None,
                   help=f"supervisor (its --backend decides), none, a fixed menu action ({', '.join(MENU)}), or a "
                        f"baseline: {', '.join(SELECTOR_BASELINES)}")
    p.add_argument("--budget", nargs="+", default=None,
                   help=f"budget setters: {', '.join(BUDGETS)} (supervisor, the default: the budget setter from the "
                        "object's identity, once per class; the others are labelled baselines)")
    p.add_argument("--backend", default="reasoned", help=f"the supervisor's backend: {', '.join(BACKENDS)}")
    p.add_argument("--base-url", default=None)
    p.add_argument("--model", default=None)
    p.add_argument("--episodes", type=_at_least(1), default=None, help="per cell (default 4; a preset's come from --scale)")
    p.add_argument("--seed", type=_at_least(0), default=None, help="episode i of a cell has seed --seed + i (default 0; "
                                                          f"{PRESET_SEED} with a preset: seeds no training used)")
    p.add_argument("--flow", default=None, help="pinned, table_pick (default pinned)")
    p.add_argument("--policy", default="learned",
                   help="learned (the default: each gripper's registered checkpoint), expert (the training-only "
                        "scripted expert) or the path of a learned-policy checkpoint")
    p.add_argument("--step-cap-s", type=_positive, default=None,
                   help=f"simulated seconds after staging (default {episode_default('step_cap_s'):g})")
    p.add_argument("--decision-timeout-s", type=_positive, default=episode_default("decision_timeout_s"),
                   help="how long the control node waits for a recovery decision before its safe default [s]")
    p.add_argument("--llm-timeout-s", type=_positive, default=None,
                   help="the HTTP backend's per-request timeout [s] (default: the backend's, 10 s)")
    p.add_argument("--strict-backend", action="store_true",
                   help="exit 1 when any backend call failed (a decision or a budget taken from the fallback for want "
                        "of a usable reply; counted per cell as backend_failures)")
    p.add_argument("--quick", action="store_true", help="the small sweep of ./dev main (2 cells x 2 episodes)")
    p.add_argument("--oracle", action="store_true",
                   help="then branch every decision point of the sweep into each menu action, by simulation "
                        "(forgeplus_eval.oracle: regret and confusion matrices in --out/oracle/)")
    p.add_argument("--out", type=Path, default=Path("results/sweep"))
    run = p.add_argument_group("how the shards are run (the episodes are the same whichever)")
    run.add_argument("--graph", default="composed", choices=GRAPH_MODES,
                     help="composed: sim, control and evaluator in one process (the bulk runner); split: a process "
                          "per node")
    run.add_argument("--workers", type=_at_least(1), default=os.cpu_count() or 1,
                     help="worker processes on this machine, or Ray CPUs for --ray local (default: one per core; "
                          "1: the shards one after another in this process)")
    run.add_argument("--ray", default=None, metavar="ADDRESS",
                     help="run the shards as Ray tasks: 'local' starts a Ray head on 127.0.0.1 for the run, or the "
                          "address of a running cluster")
    run.add_argument("--ray-node-ip", default="127.0.0.1", help="this node's address for Ray (loopback by default)")
    run.add_argument("--shard-size", type=_at_least(0), default=0,
                     help="episodes per shard (0: a cell per shard when serial, else up to 8, enough for every worker)")
    run.add_argument("--retries", type=_at_least(0), default=2, help="tries again of a shard whose worker process died")
    run.add_argument("--restarts", type=_at_least(0), default=2,
                     help="graph restarts within a shard after one of its nodes died (the episode rerun); a graph "
                          f"that does not come up is started again up to {START_ATTEMPTS} times in a row regardless")
    run.add_argument("--resume", action="store_true",
                     help="continue the sweep in --out from the episodes it finished")
    run.add_argument("--overwrite", action="store_true", help="replace the sweep --out holds (./dev main does)")
    return p


def _row(name: str, records: list[dict[str, Any]], budgets: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """A cell's metrics; its ``backend_failures`` with the budget setter's failed answer it ran on."""
    row = cell_metrics(name, [facts_from_record(name, r) for r in records])
    parts = split_cell(name)
    budget = budgets.get(parts.get("object_class", "")) if parts.get("budget") == "supervisor" else None
    if records and budget is not None and budget_backend_failed(budget):
        row["backend_failures"] += 1
    return row


def _note_budget_failures(budgets: dict[str, dict[str, Any]], cells: list[Cell]) -> None:
    """Mark each budget the setter gave for want of a usable reply, with the cells that count it."""
    for object_class, b in budgets.items():
        b["backend_failure"] = budget_backend_failed(b)
        b["backend_failure_counted_in"] = sorted(c.name for c in cells if c.budget == "supervisor"
                                                 and c.object_class == object_class) if b["backend_failure"] else []


def _warn_backend_failures(rows: list[dict[str, Any]]) -> int:
    """The warning line (stderr) naming the cells with backend failures; how many there were."""
    failing = [(str(r["cell"]), int(r["backend_failures"])) for r in rows if r.get("backend_failures")]
    total = sum(n for _, n in failing)
    if total:
        print(f"sweep: WARNING: {total} backend failure(s), each replaced by the slow layer's safe default or "
              f"fallback budget: {', '.join(f'{c} {n}' for c, n in failing)} (backend_failures in sweep.json)",
              file=sys.stderr)
    return total


def _check(args: SweepRequest) -> str:
    """What is wrong with the requested cells ("" if nothing), naming the valid choices."""
    from forgeplus_sim import default_config
    from forgeplus_sim.errors import ForgeplusError

    bad = [r for r in args.recovery if r not in CELL_RECOVERIES]
    if bad:
        return f"unknown recovery {bad[0]!r}; valid: {', '.join(CELL_RECOVERIES)}"
    if "supervisor" in args.budget and args.backend in SELECTOR_BASELINES:
        return f"--budget supervisor needs an LLM backend ({', '.join(BACKENDS)}), not {args.backend!r}"
    for gripper, object_class, disturbance in itertools.product(args.gripper, args.object_class, args.disturbance):
        try:
            default_config(args.task, gripper, object_class, flow=args.flow, disturbance=disturbance)
        except ForgeplusError as err:
            return str(err)
    return ""


# what every group of a preset takes from the command line: how it runs, the policy, the seeds, the backend
PRESET_PASSED = ("graph", "workers", "ray", "ray_node_ip", "shard_size", "retries", "restarts", "overwrite", "seed",
                 "policy", "backend", "base_url", "model", "strict_backend")


STORAGE_EXIT_CODE = 3  # stopped by a write that failed for space or permission; --resume continues


def main(argv: list[str] | None = None) -> int:
    """The sweep (or preset) of ``argv``; its exit code: 0 done, 1 a shard failed for good, 2 a
    request refused, :data:`STORAGE_EXIT_CODE` stopped for storage (the one line on stderr says
    what to free and the command that continues it)."""
    args = _parser().parse_args(argv)
    given = list(sys.argv[1:] if argv is None else argv)
    try:
        return _sweep(args, given)
    except Exception as err:
        storage = StorageError.from_os_error(err)
        if storage is None:
            raise
        resumable = (args.out / "sweep.json").exists() or (args.out / "preset.json").exists()
        print(storage.stop_line(args.out, _command(given, resumable)), file=sys.stderr, flush=True)
        return STORAGE_EXIT_CODE


def _command(given: list[str], resume: bool) -> str:
    """The command line of this sweep again, continuing it (``--resume``) if ``resume``."""
    python = os.path.relpath(sys.executable)
    words = [python if not python.startswith("..") else sys.executable, "-m", "forgeplus_eval.sweep",
             *(w for w in given if w != "--resume" and not (resume and w == "--overwrite"))]
    return shlex.join([*words, "--resume"] if resume else words)


def _sweep(args: argparse.Namespace, given: list[str]) -> int:
    """The command line's sweep or preset."""
    if args.preset:
        rc = _run_preset(args)
        if args.preset in ("recovery-suite", "step-caps") and rc in (0, 1):
            from .suite_table import write_suite

            write_suite(args.out)  # fault family x selector: suite.md
            print(f"suite: the table in {args.out}/suite.md", file=sys.stderr)
        if args.oracle and rc in (0, 1):
            rc = max(rc, _oracle(args.out, args.resume, args.overwrite, args.workers))
        return rc
    try:
        request = request_of(args)
    except EvalError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return run_sweep(request, given)


def request_of(args: argparse.Namespace) -> SweepRequest:
    """The sweep the command line (not a preset) asks for: the options given, the defaults for
    the rest, and ``--quick``'s cells."""
    values = {k: v for k, v in vars(args).items() if v is not None and k in SweepRequest.model_fields}
    if args.quick:
        values.update(QUICK)
    try:
        return SweepRequest(**values)
    except ValidationError as err:
        raise option_errors(err) from err


def run_sweep(request: SweepRequest, argv: list[str] | None = None) -> int:
    """Run ``request`` (``argv``: the command line recorded with it; default, its own); then,
    with ``request.oracle``, the oracle on its decision points. Its exit code: 0 done, 1 a
    shard failed for good, 2 the request refused."""
    rc = _sweep_cells(request, request.command() if argv is None else argv)
    if request.oracle and rc in (0, 1):
        rc = max(rc, _oracle(request.out, request.resume, request.overwrite, request.workers))
    return rc


def _oracle(results: Path, resume: bool, overwrite: bool, workers: int) -> int:
    """``--oracle``: the best action of every decision point of the sweep, into ``results/oracle``."""
    from .oracle import main as oracle_main

    out = results / "oracle"
    again = resume and (out / "oracle_episodes.jsonl").exists()
    if overwrite and (out / "oracle_episodes.jsonl").exists():
        shutil.rmtree(out)  # a preset's oracle: the groups' sweeps were replaced
    return oracle_main([str(results), "--out", str(out), "--workers", str(max(1, workers)),
                        *(["--resume"] if again else [])])


def _sweep_cells(args: SweepRequest, argv: list[str]) -> int:
    if args.task not in TASKS:
        print(f"error: unknown task {args.task!r}; valid: {', '.join(TASKS)}", file=sys.stderr)
        return 2
    bad = [b for b in args.budget if b not in BUDGETS]
    if bad:
        print(f"error: unknown budget {bad[0]!r}; valid: {', '.join(BUDGETS)}", file=sys.stderr)
        return 2
    problem = _check(args)
    if not problem and args.ray not in (None, "local"):
        from .ray_connect import cluster_problem

        problem = cluster_problem(args.ray, args.ray_node_ip)  # unreachable, or without the cluster's token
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
    config = args.record()
    config["policy_note"] = note
    for key in ("strict_backend", "oracle"):  # how the sweep ends, not what it measures (--resume may differ)
        del config[key]
    cells = [Cell(*axes) for axes in itertools.product(args.budget, args.recovery, args.gripper, args.object_class,
                                                       args.disturbance)]
    results = SweepResults(args.out, config, cells, lambda name, records: _row(name, records, results.budgets),
                           lambda out, rows: write_metric_tables(out, "sweep", rows, f"Policy: {note}.",
                                                                     config=config))
    try:
        already = results.open(args.resume, args.overwrite)
    except EvalError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    append_run(args.out, argv)
    return _run(args, cells, results, already)


def _run(args: SweepRequest, cells: list[Cell], results: SweepResults, already: int) -> int:
    """Plan the shards still to run, run them on the chosen runner, merge as they finish."""
    seeds = [args.seed + i for i in range(args.episodes)]
    runner = _runner(args)
    shard_size = args.shard_size or _auto_shard_size(args, len(cells), runner)
    shards = plan_shards(cells, lambda c: [s for s in seeds if s not in results.done_seeds(c)], shard_size)
    spec = SweepSpec(task=args.task, flow=args.flow, backend=args.backend, base_url=args.base_url, model=args.model,
                     step_cap_s=args.step_cap_s, decision_timeout_s=args.decision_timeout_s,
                     llm_timeout_s=args.llm_timeout_s, seed=args.seed, graph=args.graph, restarts=args.restarts,
                     policy=args.policy if args.policy in ("expert", "learned") else str(Path(args.policy).resolve()),
                     recovery_baselines=tuple(SELECTOR_BASELINES))
    classes = sorted({c.object_class for c in cells if c.budget == "supervisor"} - set(results.budgets))
    if classes and shards:
        results.budgets.update(ask_budgets(spec, next(c for c in cells if c.budget == "supervisor"), classes,
                                           args.out / "shards" / "budgets"))
        for object_class in classes:
            b = results.budgets[object_class]
            print(f"budget {object_class}: F_max {b['f_max_n']:g} N from the budget setter ({b['backend']}"
                  f"{'' if b['valid'] else ', fallback: ' + b['fallback_reason']})", file=sys.stderr, flush=True)
        _note_budget_failures(results.budgets, cells)
    spec = spec.model_copy(update={"budgets": {k: float(v["f_max_n"]) for k, v in results.budgets.items()}})
    progress = SweepProgress({c.name: len(seeds) for c in cells},
                             {c.name: len(results.done_seeds(c)) for c in cells})
    print(f"sweep: {len(cells)} cell(s) x {len(seeds)} episode(s) on the {args.graph} graph, {len(shards)} "
          f"shard(s) of {f'up to {shard_size} episodes' if shard_size else 'a cell each'} on {runner.description}"
          f"{f'; {already} episode(s) resumed' if already else ''}", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    merger = _Merger(results, progress, t0, runner.description)
    merger.write()  # the config is on disk before the first episode: --resume can read it
    try:
        runner.run(spec, shards, args.out, merger)
    finally:
        progress.close()
        merger.write()
    print((args.out / "sweep.md").read_text())
    n_lost, n_failed = len(results.lost), len(results.failed)
    print(f"sweep: {len(cells)} cell(s), {len(results.records)} episode(s) in {time.perf_counter() - t0:.0f} s"
          f"{f', {n_lost} lost to the infrastructure and rerun' if n_lost else ''}"
          f"{f', {n_failed} shard(s) FAILED: ' + '; '.join(f['shard'] for f in results.failed) if n_failed else ''}; "
          f"results in {args.out}/sweep.{{json,csv,md}}, bags under {args.out}/<cell>/", file=sys.stderr)
    n_backend = _warn_backend_failures(results.rows)  # as the last write of the results counted them
    return 1 if n_failed or (args.strict_backend and n_backend) else 0


def _run_preset(args: argparse.Namespace) -> int:
    """``--preset``: each of its groups a sweep of its own into ``--out/<group>/`` (:mod:`.presets`)."""
    given = [k for k in CELL_OPTIONS if getattr(args, k) is not None] + (["quick"] if args.quick else [])
    if given:
        print(f"error: --preset {args.preset} sets the cells itself; drop --{given[0].replace('_', '-')} "
              "(--scale sets the episodes)", file=sys.stderr)
        return 2
    passed = {key: getattr(args, key) for key in PRESET_PASSED if getattr(args, key) is not None}
    passed.setdefault("seed", PRESET_SEED)

    def identity(out: Path, base_url: str | None) -> dict[str, Any]:
        from .identity_robustness import run_for_preset

        return run_for_preset(out, base_url)

    try:
        return run_preset(args.preset, args.scale, args.out, passed, args.resume, run_sweep, identity)
    except StorageError:
        raise  # the preset stops: main says how to continue it
    except EvalError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


def _runner(args: SweepRequest) -> Runner:
    if args.ray:
        from .ray_runner import RayRunner

        return RayRunner(args.ray, args.workers, args.retries, args.ray_node_ip)
    return SerialRunner() if args.workers == 1 else PoolRunner(args.workers, args.retries)


def _auto_shard_size(args: SweepRequest, n_cells: int, runner: Runner) -> int:
    """Serial: a cell per shard (one graph). Else about four shards per worker, so that a
    worker done with a short cell helps with a long one: up to 4 episodes on a local pool
    (its workers keep their graph from one shard of a cell to the next) and up to 8 on Ray
    (a task starts a graph of its own, a few seconds); a retry costs at most that many."""
    if isinstance(runner, SerialRunner):
        return 0
    cap = 4 if isinstance(runner, PoolRunner) else 8
    per_cell = max(1, math.ceil(4 * args.workers / max(n_cells, 1)))
    return max(1, min(cap, math.ceil(args.episodes / per_cell)))


_REWRITE_S = 5.0


class _Merger:
    """The runner's handlers: finished shards merged into the results, which are rewritten."""

    def __init__(self, results: SweepResults, progress: SweepProgress, t0: float, runner: str) -> None:
        self.results, self.progress, self.t0 = results, progress, t0
        self.shard_wall_s: dict[str, float] = {}
        self.runner = runner
        self._runs: dict[str, set[str]] = {}  # shard -> the runs of it that told of an episode
        self._written = 0.0

    def done(self, shard: Shard, result: dict[str, Any], work_dir: Path) -> None:
        self.results.commit(result, work_dir)  # journaled at once: what --resume reads
        self.shard_wall_s[shard.name] = self.shard_wall_s.get(shard.name, 0.0) + float(result["wall_s"])
        if time.perf_counter() - self._written > _REWRITE_S:  # the result files: every few seconds, and at the end
            self.write()

    def failed(self, shard: Shard, error: str) -> None:
        self.results.fail(shard.shard_id, error)
        self.progress.failed(shard.shard_id, error)
        self.write()

    def event(self, event: dict[str, Any]) -> None:
        self.progress.event(event)
        shard = str(event.get("shard", ""))
        if "retry" in event:  # a pool worker died: the runner says so
            self.results.retries[shard] = int(event["retry"])
        elif "run" in event:  # a Ray task retried: its events come from a new run
            runs = self._runs.setdefault(shard, set())
            runs.add(str(event["run"]))
            if len(runs) > 1:
                self.results.retries[shard] = max(self.results.retries.get(shard, 0), len(runs) - 1)

    def write(self) -> None:
        self._written = time.perf_counter()
        wall = self._written - self.t0
        new = self.progress.done_this_run()
        self.results.timing = {"runner": self.runner, "wall_s": round(wall, 1), "episodes_this_run": new,
                               "episodes_per_min": round(60.0 * new / max(wall, 1e-9), 2),
                               "shard_wall_s_per_cell": {k: round(v, 1) for k, v in self.shard_wall_s.items()}}
        self.results.write()


if __name__ == "__main__":
    sys.exit(main())
