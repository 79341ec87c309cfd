"""A sweep's shards: one cell and a run of its seeds, run on a graph of its own.

A shard is what a worker gets: the sweep's settings (:class:`SweepSpec`, the same for every
shard) and a cell with its seeds (:class:`Shard`). :func:`run_shard` starts the cell's graph
(composed by default, split when asked) on a DDS domain of its own, runs the seeds in order
and returns every episode's record with its bag folder, relative to the shard's work folder.
Episode i of a cell has seed ``spec.seed + i``, whichever shard or worker runs it, and an
episode depends on its seed alone: the same sweep sharded any way gives the same episodes.

A node that dies mid-shard is noticed at once (:class:`~forgeplus_bringup.errors.NodeDied`),
the episode is recorded as lost to the infrastructure (``lost``: not an outcome of the policy),
the graph restarted in a new folder and the episode rerun, up to ``spec.restarts`` times; then
the shard fails (:class:`ShardFailed`) and the sweep goes on without it.
"""
from __future__ import annotations

import time
import uuid
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from .budget_baselines import baseline_budget
from .errors import EvalError

__all__ = ["Cell", "GRAPH_MODES", "Shard", "ShardFailed", "SweepSpec", "cell_name", "plan_shards", "run_shard"]

Cell = tuple[str, str, str, str, str]  # budget setter, recovery, gripper, object class, disturbance
GRAPH_MODES = ("composed", "split")
Event = dict[str, Any]


class ShardFailed(EvalError, RuntimeError):
    """A shard that could not be finished (its graph kept losing nodes, or would not start)."""


class SweepSpec(BaseModel):
    """What every shard of one sweep shares (JSON through a pipe or Ray)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    task: str
    flow: str
    policy: str  # expert, learned, or an absolute checkpoint path
    backend: str  # the supervisor's, for the cells whose recovery is "supervisor"
    base_url: str | None = None
    model: str | None = None
    step_cap_s: float
    seed: int  # episode i of a cell: seed + i
    graph: Literal["composed", "split"] = "composed"
    restarts: int = Field(default=2, ge=0)  # graph restarts per shard after a node died
    recovery_baselines: tuple[str, ...] = ()  # recoveries the supervisor node serves as labelled baselines


class Shard(BaseModel):
    """A cell and a run of its seeds."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    cell: tuple[str, str, str, str, str]
    seeds: tuple[int, ...]

    @property
    def name(self) -> str:
        return cell_name(self.cell)

    @property
    def shard_id(self) -> str:
        return f"{self.name}.seeds{self.seeds[0]}-{self.seeds[-1]}"


def cell_name(cell: Sequence[str]) -> str:
    return "-".join(cell)


def plan_shards(cells: Iterable[Cell], seeds_of: Callable[[Cell], Sequence[int]], shard_size: int) -> list[Shard]:
    """Each cell's seeds still to run (``seeds_of``, in order), cut into shards of at most
    ``shard_size`` (0: one shard per cell); cells in order, then seeds."""
    shards: list[Shard] = []
    for cell in cells:
        seeds = list(seeds_of(cell))
        size = shard_size if shard_size > 0 else max(len(seeds), 1)
        shards += [Shard(cell=cell, seeds=tuple(seeds[i:i + size])) for i in range(0, len(seeds), size)]
    return shards


def graph_config(spec: SweepSpec, cell: Cell, out_dir: Path) -> Any:
    """The graph of one cell: a recovery baseline is served by the supervisor node, labelled."""
    from forgeplus_bringup.config import GraphConfig

    _budget, recovery, gripper, object_class, disturbance = cell
    options = {k: v for k, v in (("base_url", spec.base_url), ("model", spec.model)) if v}
    baseline = recovery in spec.recovery_baselines
    return GraphConfig(task=spec.task, gripper=gripper, object_class=object_class, flow=spec.flow,
                       disturbance=disturbance, recovery="supervisor" if baseline else recovery,
                       backend=recovery if baseline else spec.backend, backend_options={} if baseline else options,
                       allow_force_escalation=recovery == "press_harder", step_cap_s=spec.step_cap_s,
                       policy=spec.policy, compose=spec.graph == "composed", out_dir=str(out_dir))


def run_shard(spec: SweepSpec, shard: Shard, work_dir: Path, on_event: Callable[[Event], None] = lambda e: None,
              ) -> dict[str, Any]:
    """Run ``shard`` under ``work_dir`` (``graph<k>/`` per graph started). Returns the shard,
    its episodes' ``records`` in seed order (each with ``bag``, its folder relative to
    ``work_dir``), what was ``lost`` to the infrastructure, and ``wall_s``. ``on_event`` hears
    every finished (``episode``) and lost (``lost``) episode, with the ``shard`` and this
    ``run`` of it (a retried shard's events come from a new run)."""
    from forgeplus_bringup.errors import NodeDied

    run = uuid.uuid4().hex[:12]

    def tell(event: Event) -> None:
        on_event({"shard": shard.shard_id, "cell": shard.name, "run": run, **event})

    t0 = time.perf_counter()
    todo = list(shard.seeds)
    records: list[dict[str, Any]] = []
    lost: list[dict[str, Any]] = []
    attempt = 0
    while todo:
        graph_dir = Path(work_dir) / f"graph{attempt}"
        try:
            _run_graph(spec, shard, graph_dir, todo, records, tell)
        except (NodeDied, TimeoutError, _SlowLayerDied) as err:
            entry = {"cell": shard.name, "seed": todo[0], "graph": attempt, "error": str(err)}
            lost.append(entry)
            tell({"lost": entry})
            attempt += 1
            if attempt > spec.restarts:
                raise ShardFailed(f"shard {shard.shard_id}: {len(todo)} episode(s) not run after {attempt} "
                                  f"graph(s) lost nodes; last: {err}") from err
    return {"shard": shard.model_dump(mode="json"), "records": records, "lost": lost,
            "wall_s": time.perf_counter() - t0}


class _SlowLayerDied(RuntimeError):
    """The supervisor or encoder died during an episode: the control node took the safe
    default, so the episode does not show the selector it was meant to measure."""


def _run_graph(spec: SweepSpec, shard: Shard, graph_dir: Path, todo: list[int], records: list[dict[str, Any]],
               on_event: Callable[[Event], None]) -> None:
    """Run seeds off the front of ``todo`` on one graph until it is empty or a node dies."""
    from forgeplus_bringup.graph import Graph

    budget, _recovery, _gripper, object_class, _disturbance = shard.cell
    with Graph(graph_config(spec, shard.cell, graph_dir)) as graph:
        shared = graph.set_budget(object_class)["f_max_n"] if budget == "supervisor" else 0.0
        while todo:
            seed = todo[0]
            f_max = shared if budget == "supervisor" else (
                0.0 if budget == "default" else baseline_budget(budget, object_class, seed).f_max_n)
            result = graph.run_episode(seed, f_max)
            if result["infrastructure"]:
                raise _SlowLayerDied(f"episode seed {seed}: {'; '.join(result['infrastructure'])}")
            control, verdict = result["control"], result["verdict"]
            record = {"cell": shard.name, "seed": seed, "f_max_n": control["f_max_n"], "control": control,
                      "verdict": verdict, "bag": f"{graph_dir.name}/{verdict['bag']}",
                      "episode_wall_s": result["episode_wall_s"]}
            records.append(record)
            todo.pop(0)
            on_event({"episode": summary(record)})


def summary(record: dict[str, Any]) -> dict[str, Any]:
    """An episode as the sweep's results list it (its record without the control node's log)."""
    control = record["control"]
    return {"cell": record["cell"], "seed": record["seed"], "f_max_n": record["f_max_n"], "verdict": record["verdict"],
            "success": control["success"], "attempts": control["attempts"],
            "decisions": [d["action"] for d in control["decisions"]]}
