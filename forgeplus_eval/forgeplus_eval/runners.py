"""Who runs a sweep's shards: this process one after another (:class:`SerialRunner`), a pool of
worker processes on this machine (:class:`PoolRunner`, ``--workers N``), or a Ray cluster
(:class:`forgeplus_eval.ray_runner.RayRunner`, ``--ray``). Every runner tells the driver the
same three things, in the driver's thread: a shard finished (its result and the folder its
bags are in), a shard failed for good (its error), and the events of running shards.

A pool worker is a process of its own (``python -m forgeplus_eval.shard_worker FOLDER``) that
runs a shard at a time and keeps its graph up for the next shard of the same cell (a graph
start costs seconds); the runner hands a free worker a shard of the cell it ran last when
one is left. A worker that dies (killed, crashed) costs a retry of its shard in a new folder,
up to ``retries`` times, on a new worker; what it had finished of that shard is dropped, so
an episode is never merged twice or half-written. A shard that failed in its worker
(:class:`~.shards.ShardFailed`) is not retried: its graph already was.

A write that failed for space or permission (:class:`~.errors.StorageError`, in this process, a
worker or a node) is not retried either: what the shard finished is handed to the driver, and
the error stops the run (the other workers are stopped with it).
"""
from __future__ import annotations

import collections
import contextlib
import json
import queue
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any, Protocol

from forgeplus_sim.transport.exit_codes import STORAGE_EXIT_CODES, storage_exit_code

from .errors import StorageError
from .files import write_atomic
from .shards import Event, GraphCache, Shard, ShardFailed, SweepSpec, run_shard

__all__ = ["Handlers", "PoolRunner", "Runner", "SerialRunner", "serve", "shard_dir"]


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
    """The shards in this process, one after another, on one graph while the cell stays."""

    description = "serial (this process)"

    def run(self, spec: SweepSpec, shards: list[Shard], root: Path, on: Handlers) -> None:
        graphs = GraphCache(root / "shards" / f"serial.{uuid.uuid4().hex[:8]}")
        try:
            for shard in shards:
                work = shard_dir(root, shard)
                try:
                    result = run_shard(spec, shard, work, on.event, graphs)
                except ShardFailed as err:
                    on.done(shard, err.result, work)  # what it finished counts
                    on.failed(shard, str(err))
                    continue
                except StorageError as err:
                    if err.result is not None:
                        on.done(shard, err.result, work)  # what it finished counts; then the run stops
                    raise
                on.done(shard, result, work)
        finally:
            graphs.close()


class PoolRunner:
    """``workers`` worker processes, each given a shard at a time; a worker keeps its graph up
    for the next shard of the same cell, and is given one when any is left."""

    def __init__(self, workers: int, retries: int = 2) -> None:
        if workers < 1:
            raise ValueError(f"--workers must be at least 1, got {workers}")
        self.workers, self.retries = workers, retries
        self.description = f"local pool of {workers} worker process(es)"

    def run(self, spec: SweepSpec, shards: list[Shard], root: Path, on: Handlers) -> None:
        pending = collections.deque((shard, 0) for shard in shards)
        inbox: queue.Queue[tuple[_Worker, Event]] = queue.Queue()
        workers = [_Worker(root, inbox) for _ in range(min(self.workers, len(shards)))]
        try:
            while pending or any(w.task is not None for w in workers):
                for w in workers:
                    if w.task is None and pending:
                        w.assign(spec, _next_for(pending, w.last_cell), root)
                self._take(inbox, on)
                for i, w in enumerate(workers):
                    if w.proc.poll() is None:
                        continue
                    w.reader.join(timeout=5.0)
                    self._take(inbox, on)  # what it said before it died
                    if w.task is not None and w.proc.returncode in STORAGE_EXIT_CODES:  # it could not say more
                        raise StorageError.from_exit_codes({"worker": w.proc.returncode}, w.dir)
                    if w.task is not None:
                        shard, attempt, work = w.task
                        error = _died(w.proc.returncode, w.log)
                        if attempt >= self.retries:
                            on.failed(shard, f"{error}; given up after {attempt + 1} tries")
                        else:
                            on.event({"shard": shard.shard_id, "cell": shard.name, "retry": attempt + 1,
                                      "error": error})
                            pending.appendleft((shard, attempt + 1))
                    workers[i] = _Worker(root, inbox)
                time.sleep(0.02)
        finally:
            for w in workers:
                w.stop()

    @staticmethod
    def _take(inbox: queue.Queue[tuple[_Worker, Event]], on: Handlers) -> None:
        while True:
            try:
                worker, message = inbox.get_nowait()
            except queue.Empty:
                return
            if not {"done", "failed", "storage"} & set(message):
                on.event(message)
                continue
            assert worker.task is not None
            shard, _attempt, work = worker.task
            worker.task = None
            if "storage" in message:  # what it finished comes with it (no result.json on a full disk)
                storage = StorageError(**message["storage"])
                if storage.result is not None:
                    on.done(shard, storage.result, work)
                raise storage
            on.done(shard, dict(json.loads((work / "result.json").read_text())), work)  # all, or what it finished
            if "failed" in message:
                on.failed(shard, str(message["failed"]))


def _next_for(pending: collections.deque[tuple[Shard, int]], cell: tuple[str, ...] | None) -> tuple[Shard, int]:
    """The first pending shard of ``cell`` (its graph is up in that worker), else the first."""
    for i, (shard, attempt) in enumerate(pending):
        if shard.cell == cell:
            del pending[i]
            return shard, attempt
    return pending.popleft()


class _Worker:
    """A pool worker process (``python -m forgeplus_eval.shard_worker FOLDER``): it reads a work
    folder per line on stdin, runs the shard of its ``task.json`` and says ``done`` or ``failed``
    on stdout, between the shard's events."""

    def __init__(self, root: Path, inbox: queue.Queue[tuple[_Worker, Event]]) -> None:
        self.dir = root / "shards" / f"worker.{uuid.uuid4().hex[:8]}"  # its graphs
        self.dir.mkdir(parents=True)
        self.log = self.dir / "worker.log"
        with open(self.log, "ab") as log:
            self.proc = subprocess.Popen([sys.executable, "-m", "forgeplus_eval.shard_worker", str(self.dir)],
                                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=log,
                                         preexec_fn=_die_with_parent)
        self.task: tuple[Shard, int, Path] | None = None
        self.last_cell: tuple[str, ...] | None = None
        self.reader = threading.Thread(target=self._read, args=(inbox,), daemon=True)
        self.reader.start()

    def _read(self, inbox: queue.Queue[tuple[_Worker, Event]]) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with contextlib.suppress(json.JSONDecodeError):
                inbox.put((self, json.loads(line)))

    def assign(self, spec: SweepSpec, task: tuple[Shard, int], root: Path) -> None:
        shard, attempt = task
        work = shard_dir(root, shard)
        write_atomic(work / "task.json", json.dumps({"spec": spec.model_dump(mode="json"),
                                                     "shard": shard.model_dump(mode="json")}))
        self.task, self.last_cell = (shard, attempt, work), shard.cell
        assert self.proc.stdin is not None
        try:
            self.proc.stdin.write(f"{work}\n".encode())
            self.proc.stdin.flush()
        except BrokenPipeError:  # it died already: noticed by the runner's poll
            pass

    def stop(self, timeout_s: float = 30.0) -> None:
        """No more work (its graph stops cleanly); SIGTERM, then SIGKILL, if it does not leave."""
        with contextlib.suppress(BrokenPipeError, OSError):
            assert self.proc.stdin is not None
            self.proc.stdin.close()
        if self.task is not None:  # interrupted mid-shard
            with contextlib.suppress(ProcessLookupError):
                self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def _died(code: int, log: Path) -> str:
    how = f"killed by signal {-code}" if code < 0 else f"exit code {code}"
    return f"the worker process died ({how}); its log: {log}"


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


def serve(worker_dir: Path, tasks: IO[str], emit: Callable[[Event], None]) -> int:
    """A pool worker's body: a shard per work folder read from ``tasks``, on a graph kept under
    ``worker_dir`` while the cell stays; ``done`` (``result.json`` written) or ``failed`` each.
    A write that failed for space or permission ends it: ``storage`` (the error, with what the
    shard finished) and the exit code of :mod:`forgeplus_sim.transport.exit_codes`."""
    graphs = GraphCache(worker_dir)
    result: dict[str, Any] | None = None
    try:
        for line in tasks:
            result = None
            work = Path(line.strip())
            task = json.loads((work / "task.json").read_text())
            spec, shard = SweepSpec(**task["spec"]), Shard(**task["shard"])
            failed = ""
            try:
                result = run_shard(spec, shard, work, emit, graphs)
            except ShardFailed as err:
                result, failed = err.result, str(err)
            write_atomic(work / "result.json", json.dumps(result))
            emit({"failed": failed} if failed else {"done": shard.shard_id})
    except Exception as err:
        storage = StorageError.from_os_error(err, result)
        if storage is None:
            raise
        if storage.result is None:
            storage.result = result
        emit({"storage": {"err_no": storage.errno, "path": storage.path, "detail": storage.detail,
                          "result": storage.result}})
        return storage_exit_code(storage.errno)
    finally:
        graphs.close()
    return 0
