"""Who runs a sweep's shards: this process one after another (:class:`SerialRunner`), a pool of
worker processes on this machine (:class:`PoolRunner`, ``--workers N``), or a Ray cluster
(:class:`forgeplus_eval.ray_runner.RayRunner`, ``--ray``). Every runner tells the driver the
same three things, in the driver's thread: a shard finished (its result and the folder its
bags are in), a shard failed for good (its error), and the events of running shards.

A pool worker is a process of its own (``python -m forgeplus_eval.shard_worker FOLDER``): it
reads ``task.json``, prints its events as JSON lines, writes ``result.json`` when done and
exits 0. A worker that dies (killed, crashed) costs a retry of its shard in a new folder, up
to ``retries`` times; what it had finished is dropped, so an episode is never merged twice
or half-written. A shard that failed in its worker (:class:`~.shards.ShardFailed`: exit code 3)
is not retried: its graph already was.
"""
from __future__ import annotations

import collections
import contextlib
import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any, Protocol

from .shards import Event, Shard, ShardFailed, SweepSpec, run_shard

__all__ = ["FAILED_EXIT", "Handlers", "PoolRunner", "Runner", "SerialRunner", "shard_dir"]

FAILED_EXIT = 3  # a pool worker's exit code for a shard that failed for good


class Handlers(Protocol):
    def done(self, shard: Shard, result: dict[str, Any], work_dir: Path) -> None: ...
    def failed(self, shard: Shard, error: str) -> None: ...
    def event(self, event: Event) -> None: ...


class Runner(Protocol):
    description: str

    def run(self, spec: SweepSpec, shards: list[Shard], root: Path, on: Handlers) -> None: ...


def shard_dir(root: Path, shard: Shard) -> Path:
    """A new work folder for a try of ``shard``, under the sweep's ``shards/``: ``try<k>``, the
    first k not taken (by an earlier try, or by the run a ``--resume`` continues)."""
    base = root / "shards" / shard.shard_id
    k = 0
    while (base / f"try{k}").exists():
        k += 1
    (base / f"try{k}").mkdir(parents=True)
    return base / f"try{k}"


class SerialRunner:
    """The shards in this process, one after another."""

    description = "serial (this process)"

    def run(self, spec: SweepSpec, shards: list[Shard], root: Path, on: Handlers) -> None:
        for shard in shards:
            work = shard_dir(root, shard)
            try:
                result = run_shard(spec, shard, work, on.event)
            except ShardFailed as err:
                on.failed(shard, str(err))
                continue
            on.done(shard, result, work)


class PoolRunner:
    """Up to ``workers`` shards at once, each in a worker process of its own."""

    def __init__(self, workers: int, retries: int = 2) -> None:
        if workers < 1:
            raise ValueError(f"--workers must be at least 1, got {workers}")
        self.workers, self.retries = workers, retries
        self.description = f"local pool of {workers} worker process(es)"

    def run(self, spec: SweepSpec, shards: list[Shard], root: Path, on: Handlers) -> None:
        pending = collections.deque((shard, 0) for shard in shards)
        running: dict[subprocess.Popen[bytes], tuple[Shard, int, Path, threading.Thread]] = {}
        events: queue.Queue[Event] = queue.Queue()
        try:
            while pending or running:
                while pending and len(running) < self.workers:
                    shard, attempt = pending.popleft()
                    work = shard_dir(root, shard)
                    proc, reader = _start_worker(spec, shard, work, events)
                    running[proc] = (shard, attempt, work, reader)
                _drain(events, on)
                for proc in [p for p in running if p.poll() is not None]:
                    shard, attempt, work, reader = running.pop(proc)
                    reader.join(timeout=5.0)
                    _drain(events, on)
                    outcome = _outcome(proc.returncode, work)
                    if isinstance(outcome, dict):
                        on.done(shard, outcome, work)
                    elif proc.returncode == FAILED_EXIT or attempt >= self.retries:
                        on.failed(shard, outcome if proc.returncode == FAILED_EXIT else
                                  f"{outcome}; given up after {attempt + 1} tries")
                    else:
                        on.event({"shard": shard.shard_id, "cell": shard.name, "retry": attempt + 1, "error": outcome})
                        pending.appendleft((shard, attempt + 1))
                time.sleep(0.05)
        finally:
            for proc in running:  # interrupted: stop the workers (their graphs stop with them)
                with contextlib.suppress(ProcessLookupError):
                    proc.send_signal(signal.SIGTERM)
            for proc in running:
                with contextlib.suppress(subprocess.TimeoutExpired):
                    proc.wait(timeout=30.0)


def _start_worker(spec: SweepSpec, shard: Shard, work: Path,
                  events: queue.Queue[Event]) -> tuple[subprocess.Popen[bytes], threading.Thread]:
    (work / "task.json").write_text(json.dumps({"spec": spec.model_dump(mode="json"),
                                                "shard": shard.model_dump(mode="json")}))
    log = open(work / "worker.log", "ab")  # noqa: SIM115 - the worker owns it until it exits
    proc = subprocess.Popen([sys.executable, "-m", "forgeplus_eval.shard_worker", str(work)], stdout=subprocess.PIPE,
                            stderr=log, stdin=subprocess.DEVNULL, preexec_fn=_die_with_parent)
    log.close()
    assert proc.stdout is not None
    reader = threading.Thread(target=_read_events, args=(proc.stdout, events), daemon=True)
    reader.start()
    return proc, reader


def _read_events(stream: IO[bytes], events: queue.Queue[Event]) -> None:
    for line in stream:
        with contextlib.suppress(json.JSONDecodeError):
            events.put(json.loads(line))


def _drain(events: queue.Queue[Event], on: Handlers) -> None:
    while True:
        try:
            on.event(events.get_nowait())
        except queue.Empty:
            return


def _outcome(code: int, work: Path) -> dict[str, Any] | str:
    """A finished worker's result, or what went wrong."""
    result = work / "result.json"
    if code == 0 and result.exists():
        return dict(json.loads(result.read_text()))
    failed = work / "failed.txt"
    if code == FAILED_EXIT and failed.exists():
        return failed.read_text()
    how = f"killed by signal {-code}" if code < 0 else f"exit code {code}"
    return f"the worker process died ({how}); its log: {work / 'worker.log'}"


def _die_with_parent() -> None:
    """In a worker before exec: SIGTERM when the driver dies (Linux), so that no worker and no
    graph outlives a killed sweep; and SIGINT, SIGTERM at their default actions (not ignored
    because the driver's parent ignored them)."""
    signal.pthread_sigmask(signal.SIG_SETMASK, set())  # none blocked either (inherited through exec too)
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM, 0, 0, 0)


def worker_main(work: Path, emit: Callable[[Event], None]) -> int:
    """A pool worker's body: the shard of ``work/task.json``, run in ``work``."""
    task = json.loads((work / "task.json").read_text())
    spec, shard = SweepSpec(**task["spec"]), Shard(**task["shard"])
    try:
        result = run_shard(spec, shard, work, emit)
    except ShardFailed as err:
        (work / "failed.txt").write_text(str(err))
        return FAILED_EXIT
    tmp = work / "result.json.tmp"
    tmp.write_text(json.dumps(result))
    os.replace(tmp, work / "result.json")
    return 0
