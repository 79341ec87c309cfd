"""Shards as Ray tasks (``sweep --ray ADDRESS`` or ``--ray local``).

Each shard is a task (one CPU) that runs :func:`~forgeplus_eval.shards.run_shard` in a
temporary folder of the worker's machine, on the graph its worker process keeps up from one
shard of a cell to the next (Ray runs a worker's tasks one after another), and returns its
result with the shard's bags and its graph's logs packed as a tar archive: the results come back to the driver's ``--out``
through Ray's object store, no shared filesystem needed. A worker process that dies mid-shard
(SIGKILL, a lost node) makes Ray run the task again, up to ``retries`` times; a shard that
failed for good is reported with its error and the rest go on. Events (an episode finished,
one lost) reach the driver through a small actor as they happen.

Confinement: ``--ray local`` starts a head for the run on 127.0.0.1 (no dashboard) and stops
it after. Ray left alone reports usage statistics off the machine and resolves a loopback
node address to the machine's external one (binding its servers there): both are switched
off in the environment before Ray is imported (:data:`RAY_ENV`); ``tests/test_sweep_parallel.py``
lists every socket the run opens. ``--ray ADDRESS`` joins a running cluster (one started by
``ray start``, with its token: :mod:`.ray_connect`), whose nodes must have this workspace
installed (``./dev setup``) at the same path; ``tests/test_sweep_ray_cluster.py`` runs a sweep
on a head and a second node on this machine's loopback.
"""
from __future__ import annotations

import atexit
import io
import logging
import os
import shutil
import tarfile
import tempfile
import uuid
from pathlib import Path
from typing import Any

from .errors import EvalError, StorageError
from .ray_connect import RAY_ENV, cluster_problem
from .runners import Handlers, shard_dir
from .shards import Event, GraphCache, Shard, ShardFailed, SweepSpec, run_shard

__all__ = ["RAY_ENV", "RayRunner"]

_TMP = Path(tempfile.gettempdir()) / "forgeplus-ray-shards"  # on each worker's machine
_TASK_NAME = "forgeplus_shard"  # the worker's process title while it runs a shard: ray::forgeplus_shard


class RayRunner:
    def __init__(self, address: str, workers: int, retries: int = 2, node_ip: str = "127.0.0.1") -> None:
        self.address, self.workers, self.retries, self.node_ip = address, workers, retries, node_ip
        self.description = ("Ray, a local head on 127.0.0.1 with " f"{workers} CPU(s)" if address == "local"
                            else f"Ray cluster at {address}")

    def run(self, spec: SweepSpec, shards: list[Shard], root: Path, on: Handlers) -> None:
        os.environ.update(RAY_ENV)  # read by Ray at import, and by the processes it starts
        import ray
        from ray._private import ray_constants

        # Ray imported before (by a test, a notebook) read the switch already: the same setting
        ray_constants.ENABLE_RAY_CLUSTER = False

        started = False
        if self.address == "local":
            ray.init(num_cpus=self.workers, include_dashboard=False, _node_ip_address=self.node_ip,
                     object_store_memory=256 * 1024 * 1024, log_to_driver=False, logging_level=logging.WARNING)
            started = True
        elif not ray.is_initialized():
            problem = cluster_problem(self.address, self.node_ip)  # in seconds, not Ray's 20 s of retries
            if problem:
                raise EvalError(problem)
            ray.init(address=self.address, _node_ip_address=self.node_ip, log_to_driver=False,
                     logging_level=logging.WARNING)
        sweep_id = uuid.uuid4().hex[:12]
        try:
            self._run(ray, spec, shards, root, on, sweep_id)
        finally:
            if started:
                ray.shutdown()  # its workers go, and their graphs with them
                shutil.rmtree(_TMP / sweep_id, ignore_errors=True)  # on this machine: the workers' folders

    def _run(self, ray: Any, spec: SweepSpec, shards: list[Shard], root: Path, on: Handlers, sweep_id: str) -> None:
        sink = ray.remote(num_cpus=0)(_EventSink).remote()
        task = ray.remote(num_cpus=1, max_retries=self.retries, retry_exceptions=False, name=_TASK_NAME)(_shard_task)
        spec_json = spec.model_dump(mode="json")
        refs = {task.remote(spec_json, s.model_dump(mode="json"), sink, sweep_id): s for s in shards}
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1, timeout=0.2)
            for event in ray.get(sink.drain.remote()):
                on.event(event)
            for ref in ready:
                shard = refs.pop(ref)
                try:
                    out = ray.get(ref)
                except ray.exceptions.RayError as err:  # the task died more often than it may be retried
                    cause = getattr(err, "cause", None)
                    if isinstance(cause, StorageError):  # a worker's disk is full: the sweep stops, as on a pool
                        raise cause from err
                    on.failed(shard, f"{type(err).__name__}: {str(err).splitlines()[0]}")
                    continue
                work = shard_dir(root, shard)
                with tarfile.open(fileobj=io.BytesIO(out["folder_tar"]), mode="r") as tar:
                    tar.extractall(work, filter="data")
                on.done(shard, out["result"], work)  # all of it, or what a shard that failed finished
                if out["failed"]:
                    on.failed(shard, out["failed"])
        for event in ray.get(sink.drain.remote()):
            on.event(event)


class _EventSink:
    """A Ray actor holding the shards' events until the driver takes them."""

    def __init__(self) -> None:
        self.events: list[Event] = []

    def put(self, event: Event) -> None:
        self.events.append(event)

    def drain(self) -> list[Event]:
        events, self.events = self.events, []
        return events


# a Ray worker process runs one task after another: its graph stays up for the next shard of
# the same cell of the same sweep (a graph start is seconds), like a pool worker's
_GRAPHS: dict[str, GraphCache] = {}


def _graphs_for(sweep_id: str, root: Path) -> GraphCache:
    for other in [k for k in _GRAPHS if k != sweep_id]:  # a sweep before on this worker: done
        _GRAPHS.pop(other).close()
    if sweep_id not in _GRAPHS:
        _GRAPHS[sweep_id] = GraphCache(root / f"worker.{os.getpid()}")
        atexit.register(_GRAPHS[sweep_id].close)
    return _GRAPHS[sweep_id]


def _shard_task(spec_json: dict[str, Any], shard_json: dict[str, Any], sink: Any, sweep_id: str) -> dict[str, Any]:
    """A Ray task: one shard, on this worker's graph of the cell; its result with its bags and
    its graph's logs, packed (``bags/``, ``logs/``)."""
    spec, shard = SweepSpec(**spec_json), Shard(**shard_json)
    root = _TMP / sweep_id
    graphs = _graphs_for(sweep_id, root)
    work = root / shard.shard_id
    shutil.rmtree(work, ignore_errors=True)  # a try of this shard that was killed left it behind
    work.mkdir(parents=True)
    failed = ""
    try:
        try:
            result = run_shard(spec, shard, work, lambda event: sink.put.remote(event), graphs)
        except ShardFailed as err:
            result, failed = err.result, str(err)  # what it finished comes back too
        bags = [(work / record["bag"]).resolve() for record in result["records"]]
        buffer = io.BytesIO()
        with tarfile.open(fileobj=buffer, mode="w") as tar:
            for record, bag in zip(result["records"], bags, strict=True):
                record["bag"] = f"bags/{bag.name}"
                tar.add(bag, arcname=record["bag"])
            for logs in sorted(graphs.root.glob("graph*/logs")):
                tar.add(logs, arcname=f"logs/{logs.parent.name}")
        for bag in bags:  # packed: the driver keeps them
            shutil.rmtree(bag, ignore_errors=True)
        return {"result": result, "folder_tar": buffer.getvalue(), "failed": failed}
    finally:
        shutil.rmtree(work, ignore_errors=True)
