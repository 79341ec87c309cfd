"""``python -m forgeplus_control.train_all``: retrain every learned skill from scratch, in parallel.

    .venv/bin/python -m forgeplus_control.train_all --out checkpoints/new
    .venv/bin/python -m forgeplus_control.train_all --out /tmp/quick --episodes 8 --dagger-rounds 1

One :mod:`forgeplus_control.train_bc` process per cell (task x gripper; each checkpoint
serves both classes and both flows of its gripper), at most ``--jobs`` at a time (default:
one per core), each with the recipe of its registered checkpoint (:data:`RECIPES`; options
after ``--`` are added to every cell's, and win). Every line a process prints is shown with its cell's name; every
``--status-s`` seconds a status line says each cell's round and the whole run's ETA (from
the rounds finished so far). Ends with each cell's wall time and the run's, and exits 1
if any cell failed (its log is in ``<out>/<cell>.log``).
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["CELLS", "main"]

CELLS: tuple[tuple[str, str], ...] = (("gear", "franka_hand"), ("gear", "robotiq_2f140"),
                                      ("bottle", "franka_hand"), ("bottle", "robotiq_2f140"))
# The recipe (train_bc options) of each cell's registered checkpoint: what a run trains by
# default, so that this one command retrains what is registered (each manifest has its args).
RECIPE: tuple[str, ...] = ("--episodes", "48", "--dagger-rounds", "7", "--dagger-epochs", "25", "--validate", "12")
RECIPES: dict[tuple[str, str], tuple[str, ...]] = {cell: RECIPE for cell in CELLS}  # one recipe serves every cell
_ROUND_DONE = re.compile(r"^round (\d+): .* seated")


@dataclass
class _Run:
    name: str
    cmd: list[str]
    log: Path
    rounds: int
    proc: subprocess.Popen[str] | None = None
    started_s: float = 0.0
    ended_s: float | None = None
    done_rounds: int = 0
    last: str = ""
    lines: list[str] = field(default_factory=list)

    def progress(self) -> float:
        return self.done_rounds / (self.rounds + 1)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m forgeplus_control.train_all", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, required=True, help="folder of the checkpoints (<task>_<gripper>.pt, .json, .log)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="cells trained at once (default: cores)")
    p.add_argument("--episodes", type=int, default=None, help="per round (train_bc --episodes; default: the recipe's)")
    p.add_argument("--dagger-rounds", type=int, default=None, help="default: the recipe's")
    p.add_argument("--status-s", type=float, default=30.0)
    p.add_argument("extra", nargs=argparse.REMAINDER, help="after --: more train_bc options for every cell")
    return p


def _reader(run: _Run, lock: threading.Lock) -> None:
    assert run.proc is not None and run.proc.stdout is not None
    with run.log.open("w") as log:
        for line in run.proc.stdout:
            log.write(line)
            log.flush()
            line = line.rstrip()
            with lock:
                run.last = line
                if _ROUND_DONE.match(line):
                    run.done_rounds += 1
                    print(f"[{run.name}] {line}", flush=True)


def _status(runs: list[_Run], t0: float) -> str:
    elapsed = time.perf_counter() - t0
    done = sum(r.progress() for r in runs)
    eta = elapsed / done * (len(runs) - done) if done > 0 else float("nan")
    cells = ", ".join(f"{r.name} {r.done_rounds}/{r.rounds + 1} rounds"
                      + (" (done)" if r.ended_s is not None else "") for r in runs)
    return f"{elapsed:.0f} s: {cells}; ETA {eta:.0f} s" if done > 0 else f"{elapsed:.0f} s: {cells}; ETA after a round"


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.jobs < 1:
        print("error: --jobs must be at least 1", file=sys.stderr)
        return 2
    extra = [a for a in args.extra if a != "--"]
    args.out.mkdir(parents=True, exist_ok=True)
    runs = []
    for task, gripper in CELLS:
        options = [*RECIPES[(task, gripper)], *extra]  # later options win (argparse)
        if args.episodes is not None:
            options += ["--episodes", str(args.episodes)]
        if args.dagger_rounds is not None:
            options += ["--dagger-rounds", str(args.dagger_rounds)]
        rounds = int([v for k, v in zip(options, options[1:]) if k == "--dagger-rounds"][-1])
        runs.append(_Run(f"{task}_{gripper}",
                         [sys.executable, "-m", "forgeplus_control.train_bc", "--task", task, "--gripper", gripper,
                          *options, "--out", str(args.out / f"{task}_{gripper}.pt")],
                         args.out / f"{task}_{gripper}.log", rounds))
    lock = threading.Lock()
    t0 = time.perf_counter()
    pending, active, readers = list(runs), [], []
    last_status = t0
    print(f"training {len(runs)} cells, {args.jobs} at a time, into {args.out}", flush=True)
    while pending or active:
        while pending and len(active) < args.jobs:
            run = pending.pop(0)
            run.started_s = time.perf_counter()
            run.proc = subprocess.Popen(run.cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                        env={**os.environ, "OMP_NUM_THREADS": "1"})
            reader = threading.Thread(target=_reader, args=(run, lock), daemon=True)
            reader.start()
            readers.append(reader)
            active.append(run)
            print(f"[{run.name}] started: {' '.join(run.cmd[1:])}", flush=True)
        for run in list(active):
            assert run.proc is not None
            if run.proc.poll() is not None:
                run.ended_s = time.perf_counter()
                active.remove(run)
                status = "done" if run.proc.returncode == 0 else f"FAILED (exit {run.proc.returncode}, log {run.log})"
                print(f"[{run.name}] {status} in {run.ended_s - run.started_s:.0f} s", flush=True)
        now = time.perf_counter()
        if now - last_status >= args.status_s:
            with lock:
                print(_status(runs, t0), flush=True)
            last_status = now
        time.sleep(0.5)
    for reader in readers:
        reader.join(timeout=5)
    total = time.perf_counter() - t0
    failed = [r.name for r in runs if r.proc is None or r.proc.returncode != 0]
    for r in runs:
        print(f"  {r.name}: {(r.ended_s or 0) - r.started_s:.0f} s", flush=True)
    print(f"trained {len(runs) - len(failed)}/{len(runs)} cells in {total:.0f} s ({total / 60:.1f} min)"
          + (f"; failed: {', '.join(failed)}" if failed else ""), flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
