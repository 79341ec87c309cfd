"""``python -m forgeplus_train.train_all``: retrain every learned skill from scratch, in parallel.

    .venv/bin/python -m forgeplus_train.train_all --out checkpoints/new
    .venv/bin/python -m forgeplus_train.train_all --out /tmp/quick --episodes 8 --dagger-rounds 1 --stages bc soup

Each cell (task x gripper; each checkpoint serves both classes and both flows of its
gripper) runs three stages in turn, at most ``--jobs`` cells at a time (default: one per
core):

1. ``bc``: :mod:`forgeplus_train.train_bc` with the recipe of the registered checkpoint
   (:data:`RECIPES`; options after ``--`` are added to every cell's, and win), into
   ``<out>/bc/``;
2. ``soup``: :mod:`forgeplus_train.soup` of round ``--soup-round`` (the paper's ``bc3``)
   with the selected round, its alpha swept on validation seeds, into ``<out>/soup/<cell>/``;
3. ``head``: :mod:`forgeplus_train.release_head` on the chosen soup, into
   ``<out>/<task>_<gripper>.pt`` with its manifest (BC, soup and head): what
   ``python -m forgeplus_control.checkpoints register`` takes.

Every line a stage prints is in ``<out>/<cell>.<stage>.log``; its milestones (rounds,
alphas) are shown with the cell's name, and every ``--status-s`` seconds a status line
says each cell's stage and the whole run's ETA (from the milestones so far). Ends with each
cell's wall time and the run's, and exits 1 if any cell failed.
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

__all__ = ["CELLS", "main"]

CELLS: tuple[tuple[str, str], ...] = (("gear", "franka_hand"), ("gear", "robotiq_2f140"),
                                      ("bottle", "franka_hand"), ("bottle", "robotiq_2f140"))
# The recipe (train_bc options) of each cell's registered checkpoint: what a run trains by
# default, so that this one command retrains what is registered (each manifest has its args).
RECIPE: tuple[str, ...] = ("--episodes", "48", "--dagger-rounds", "7", "--dagger-epochs", "25", "--validate", "12")
RECIPES: dict[tuple[str, str], tuple[str, ...]] = {cell: RECIPE for cell in CELLS}  # one recipe serves every cell
STAGES = ("bc", "soup", "head")
SOUP_ROUND = 3  # the soup's second ingredient: this round of the BC run (the paper's bc3)
SOUP_ALPHAS = ("0", "0.15", "0.3", "0.5", "0.7", "0.85", "1")
_MILESTONE = {"bc": re.compile(r"^round (\d+): .* seated"), "soup": re.compile(r"^alpha [0-9.]+: "),
              "head": re.compile(r"^round (\d+): .* seated")}


@dataclass
class _Stage:
    name: str
    cmd: list[str]
    units: int  # milestones it prints (rounds, alphas)


@dataclass
class _Run:
    name: str
    stages: list[_Stage]
    out: Path
    proc: subprocess.Popen[str] | None = None
    stage: int = -1  # the one running (or last run)
    started_s: float = 0.0
    ended_s: float | None = None
    failed: str = ""
    done_units: int = 0
    reader: threading.Thread | None = None

    def progress(self) -> float:
        return self.done_units / max(1, sum(st.units for st in self.stages))

    def log(self, stage: _Stage) -> Path:
        return self.out / f"{self.name}.{stage.name}.log"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m forgeplus_train.train_all", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, required=True, help="folder of the checkpoints (<task>_<gripper>.pt, .json, .log)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="cells trained at once (default: cores)")
    p.add_argument("--episodes", type=int, default=None, help="per round (train_bc --episodes; default: the recipe's)")
    p.add_argument("--dagger-rounds", type=int, default=None, help="default: the recipe's")
    p.add_argument("--cells", nargs="+", default=[f"{t}_{g}" for t, g in CELLS],
                   choices=[f"{t}_{g}" for t, g in CELLS], help="the cells to train (default: all)")
    p.add_argument("--stages", nargs="+", default=list(STAGES), choices=STAGES,
                   help="the stages to run, in this order (default: all)")
    p.add_argument("--soup-round", type=int, default=SOUP_ROUND, help="the BC round souped with the selected one "
                                                                     "(the last round trained if fewer)")
    p.add_argument("--soup-alphas", nargs="+", default=list(SOUP_ALPHAS))
    p.add_argument("--soup-episodes", type=int, default=12, help="validation episodes per class and alpha")
    p.add_argument("--head-rounds", type=int, default=4)
    p.add_argument("--head-episodes", type=int, default=48, help="per round")
    p.add_argument("--status-s", type=float, default=30.0)
    p.add_argument("extra", nargs=argparse.REMAINDER, help="after --: more train_bc options for every cell")
    return p


def _reader(run: _Run, stage: _Stage, lock: threading.Lock) -> None:
    assert run.proc is not None and run.proc.stdout is not None
    with run.log(stage).open("w") as log:
        for line in run.proc.stdout:
            log.write(line)
            log.flush()
            line = line.rstrip()
            if _MILESTONE[stage.name].match(line):
                with lock:
                    run.done_units += 1
                    print(f"[{run.name} {stage.name}] {line}", flush=True)


def _status(runs: list[_Run], t0: float) -> str:
    elapsed = time.perf_counter() - t0
    done = sum(r.progress() for r in runs)
    eta = elapsed / done * (len(runs) - done) if done > 0 else float("nan")
    cells = ", ".join(f"{r.name} " + ("done" if r.ended_s is not None else
                                      f"{r.stages[max(r.stage, 0)].name} {100 * r.progress():.0f}%") for r in runs)
    return f"{elapsed:.0f} s: {cells}; ETA {eta:.0f} s" if done > 0 else f"{elapsed:.0f} s: {cells}; ETA after a round"


def _stages(task: str, gripper: str, args: argparse.Namespace, extra: list[str]) -> tuple[list[_Stage], Path]:
    """The commands of one cell, each reading what the one before wrote, and the trunk
    (the checkpoint the head stage extends)."""
    cell, py = f"{task}_{gripper}", sys.executable
    options = [*RECIPES[(task, gripper)], *extra]  # later options win (argparse)
    if args.episodes is not None:
        options += ["--episodes", str(args.episodes)]
    if args.dagger_rounds is not None:
        options += ["--dagger-rounds", str(args.dagger_rounds)]
    rounds = int([v for k, v in zip(options, options[1:]) if k == "--dagger-rounds"][-1])
    bc = args.out / "bc" / f"{cell}.pt"
    trunk = bc
    out: list[_Stage] = []
    if "bc" in args.stages:
        out.append(_Stage("bc", [py, "-m", "forgeplus_train.train_bc", "--task", task, "--gripper", gripper,
                                 *options, "--out", str(bc)], rounds + 1))
    soup_dir = args.out / "soup" / cell
    if "soup" in args.stages:
        ingredient = bc.with_suffix(f".round{min(args.soup_round, rounds)}.pt")
        out.append(_Stage("soup", [py, "-m", "forgeplus_train.soup", str(ingredient), str(bc), "--alphas",
                                   *args.soup_alphas, "--episodes", str(args.soup_episodes), "--out", str(soup_dir)],
                          len(args.soup_alphas)))
    if "soup" in args.stages or (soup_dir / f"{cell}.pt").is_file():  # a run's soup, made now or before
        trunk = soup_dir / f"{cell}.pt"
    if "head" in args.stages:
        out.append(_Stage("head", [py, "-m", "forgeplus_train.release_head", "--policy", str(trunk), "--task", task,
                                   "--gripper", gripper, "--rounds", str(args.head_rounds), "--episodes",
                                   str(args.head_episodes), "--out", str(args.out / f"{cell}.pt")], args.head_rounds))
    return out, trunk


def _publish(trunk: Path, final: Path) -> None:
    """Without the head stage, the last stage's checkpoint (and manifest) is the cell's."""
    shutil.copyfile(trunk, final)
    shutil.copyfile(trunk.with_suffix(".json"), final.with_suffix(".json"))


def _start(run: _Run, lock: threading.Lock) -> None:
    run.stage += 1
    stage = run.stages[run.stage]
    run.proc = subprocess.Popen(stage.cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                env={**os.environ, "OMP_NUM_THREADS": "1"})
    run.reader = threading.Thread(target=_reader, args=(run, stage, lock), daemon=True)
    run.reader.start()
    print(f"[{run.name} {stage.name}] started: {' '.join(stage.cmd[1:])}", flush=True)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.jobs < 1:
        print("error: --jobs must be at least 1", file=sys.stderr)
        return 2
    extra = [a for a in args.extra if a != "--"]
    args.out.mkdir(parents=True, exist_ok=True)
    runs, trunks = [], {}
    for task, gripper in (c for c in CELLS if f"{c[0]}_{c[1]}" in args.cells):
        stages, trunks[f"{task}_{gripper}"] = _stages(task, gripper, args, extra)
        runs.append(_Run(f"{task}_{gripper}", stages, args.out))
    lock = threading.Lock()
    t0 = time.perf_counter()
    pending, active = list(runs), list[_Run]()
    last_status = t0
    print(f"training {len(runs)} cells ({', '.join(args.stages)}), {args.jobs} at a time, into {args.out}", flush=True)
    while pending or active:
        while pending and len(active) < args.jobs:
            run = pending.pop(0)
            run.started_s = time.perf_counter()
            _start(run, lock)
            active.append(run)
        for run in list(active):
            assert run.proc is not None
            if run.proc.poll() is None:
                continue
            if run.reader is not None:
                run.reader.join(timeout=5)
            stage = run.stages[run.stage]
            if run.proc.returncode != 0:
                run.failed = f"{stage.name} exit {run.proc.returncode}, log {run.log(stage)}"
            elif run.stage + 1 < len(run.stages):
                _start(run, lock)
                continue
            elif "head" not in args.stages:
                _publish(trunks[run.name], args.out / f"{run.name}.pt")
            run.ended_s = time.perf_counter()
            active.remove(run)
            status = f"FAILED ({run.failed})" if run.failed else "done"
            print(f"[{run.name}] {status} in {run.ended_s - run.started_s:.0f} s", flush=True)
        now = time.perf_counter()
        if now - last_status >= args.status_s:
            with lock:
                print(_status(runs, t0), flush=True)
            last_status = now
        time.sleep(0.5)
    total = time.perf_counter() - t0
    failed = [r.name for r in runs if r.failed or r.ended_s is None]
    for r in runs:
        print(f"  {r.name}: {(r.ended_s or 0) - r.started_s:.0f} s", flush=True)
    print(f"trained {len(runs) - len(failed)}/{len(runs)} cells in {total:.0f} s ({total / 60:.1f} min)"
          + (f"; failed: {', '.join(failed)}" if failed else ""), flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
