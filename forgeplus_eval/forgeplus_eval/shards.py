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
the shard fails (:class:`ShardFailed`, with what it finished, which is merged) and the
sweep goes on without the rest of it (``--resume`` runs that). A graph that does not come up
(no episode was started on it) is recorded as lost the same way and started again, up to
:data:`START_ATTEMPTS` in a row, whatever ``spec.restarts`` allows: ``--restarts 0`` means
"never rerun an episode after a node died", not "fail at the first slow discovery".
"""
from __future__ import annotations

import os
import time
import uuid
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from forgeplus_control.episode import episode_default

from .budget_baselines import baseline_budget
from .cells import Cell
from .errors import EvalError, StorageError
from .metrics import completed

__all__ = ["GRAPH_MODES", "GraphCache", "START_ATTEMPTS", "Shard", "ShardFailed", "SweepSpec", "ask_budgets",
           "episode_budget_n", "plan_shards", "run_shard"]

GRAPH_MODES = ("composed", "split")
Event = dict[str, Any]


START_ATTEMPTS = 3  # graphs in a row that may fail to come up before a shard fails for good


class ShardFailed(EvalError, RuntimeError):
    """A shard that could not be finished (its graph kept losing nodes, or would not start).
    ``result``: what it did finish, as :func:`run_shard` returns it (merged all the same)."""

    def __init__(self, message: str, result: dict[str, Any]) -> None:
        super().__init__(message)
        self.result = result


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
    decision_timeout_s: float = episode_default("decision_timeout_s")  # how long the control node waits for a decision [s]
    llm_timeout_s: float | None = None  # the HTTP backend's per-request timeout [s] (None: the backend's own)
    seed: int  # episode i of a cell: seed + i
    graph: Literal["composed", "split"] = "composed"
    restarts: int = Field(default=2, ge=0)  # graph restarts per shard after a node died
    recovery_baselines: tuple[str, ...] = ()  # recoveries the supervisor node serves as labelled baselines
    budgets: dict[str, float] = Field(default_factory=dict)  # the budget setter's F_max per class [N]


class Shard(BaseModel):
    """A cell and a run of its seeds."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    cell: Cell
    seeds: tuple[int, ...]

    @property
    def name(self) -> str:
        return self.cell.name

    @property
    def shard_id(self) -> str:
        return f"{self.name}.seeds{self.seeds[0]}-{self.seeds[-1]}"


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
    options = {k: v for k, v in (("base_url", spec.base_url), ("model", spec.model), ("timeout_s", spec.llm_timeout_s))
               if v}
    baseline = recovery in spec.recovery_baselines
    return GraphConfig(task=spec.task, gripper=gripper, object_class=object_class, flow=spec.flow,
                       disturbance=disturbance, recovery="supervisor" if baseline else recovery,
                       backend=recovery if baseline else spec.backend, backend_options={} if baseline else options,
                       allow_force_escalation=recovery == "press_harder", step_cap_s=spec.step_cap_s,
                       decision_timeout_s=spec.decision_timeout_s,
                       policy=spec.policy, compose=spec.graph == "composed", out_dir=str(out_dir))


class GraphCache:
    """The graph a worker keeps up between shards of one cell (a graph start is seconds:
    the node processes, their imports, discovery), started under ``root`` as ``graph<k>/``.
    A graph of another cell, or one that lost a node, is stopped and a new one started."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        self.started = 0
        self.cell: Cell | None = None
        self.graph: Any = None
        self.dir = self.root

    def graph_for(self, spec: SweepSpec, cell: Cell) -> Any:
        from forgeplus_bringup.graph import Graph

        if self.graph is not None and self.cell == cell and not self.graph.dead_nodes():
            return self.graph
        self.close()
        self.dir = self.root / f"graph{self.started}"
        self.started += 1
        self.graph = Graph(graph_config(spec, cell, self.dir)).start()
        self.cell = cell
        return self.graph

    def close(self) -> None:
        if self.graph is not None:
            self.graph.stop()
        self.graph, self.cell = None, None


def run_shard(spec: SweepSpec, shard: Shard, work_dir: Path, on_event: Callable[[Event], None] = lambda e: None,
              graphs: GraphCache | None = None) -> dict[str, Any]:
    """Run ``shard``: on the graph of ``graphs`` if it is the cell's (else a new one there; by
    default a cache of its own under ``work_dir``, stopped at the end). Returns the shard, its
    episodes' ``records`` in seed order (each with ``bag``, its folder relative to
    ``work_dir``), what was ``lost`` to the infrastructure, and ``wall_s``. ``on_event`` hears
    every finished (``episode``) and lost (``lost``) episode, with the ``shard`` and this
    ``run`` of it (a retried shard's events come from a new run)."""
    from forgeplus_bringup.errors import EpisodeMismatch, NodeDied

    run = uuid.uuid4().hex[:12]

    def tell(event: Event) -> None:
        on_event({"shard": shard.shard_id, "cell": shard.name, "run": run, **event})

    own = graphs is None
    cache = GraphCache(work_dir) if graphs is None else graphs
    t0 = time.perf_counter()
    todo = list(shard.seeds)
    records: list[dict[str, Any]] = []
    lost: list[dict[str, Any]] = []
    restarts = 0  # graphs that lost a node: bounded by spec.restarts
    unstarted = 0  # graphs in a row that did not come up: bounded by START_ATTEMPTS

    def result() -> dict[str, Any]:
        return {"shard": shard.model_dump(mode="json"), "records": records, "lost": lost,
                "wall_s": time.perf_counter() - t0}

    def lose(err: BaseException) -> None:
        entry = {"cell": shard.name, "seed": todo[0], "graph": cache.dir.name, "error": str(err)}
        lost.append(entry)
        tell({"lost": entry})

    try:
        while todo:
            try:
                try:
                    cache.graph_for(spec, shard.cell)
                except TimeoutError as err:  # discovery never saw it whole: no episode was touched
                    cache.close()
                    lose(err)
                    unstarted += 1
                    if unstarted >= START_ATTEMPTS:
                        raise ShardFailed(f"shard {shard.shard_id}: {START_ATTEMPTS} graph(s) in a row did not "
                                          f"come up; last: {err}", result()) from err
                    continue
                unstarted = 0
                _run_on(spec, cache, Path(work_dir), shard, todo, records, tell)
            except (NodeDied, TimeoutError, _SlowLayerDied, EpisodeMismatch) as err:
                cache.close()
                if isinstance(err, NodeDied) and err.storage:  # its folder is full: a restart would be too
                    raise StorageError.from_exit_codes(err.storage, err.log_dir, result()) from err
                lose(err)
                restarts += 1
                if restarts > spec.restarts:
                    raise ShardFailed(f"shard {shard.shard_id}: {len(todo)} episode(s) not run after {restarts} "
                                      f"graph(s) lost nodes; last: {err}", result()) from err
            except OSError as err:  # this process's own write (a graph's folder, its logs) for space or permission
                storage = StorageError.from_os_error(err, result())
                if storage is None:
                    raise
                cache.close()
                raise storage from err
    finally:
        if own:
            cache.close()
    return result()


class _SlowLayerDied(RuntimeError):
    """The supervisor or encoder died during an episode: the control node took the safe
    default, so the episode does not show the selector it was meant to measure."""


def _run_on(spec: SweepSpec, cache: GraphCache, work_dir: Path, shard: Shard, todo: list[int],
            records: list[dict[str, Any]], on_event: Callable[[Event], None]) -> None:
    """Run seeds off the front of ``todo`` on the cache's graph until it is empty or a node dies."""
    while todo:
        seed = todo[0]
        result = cache.graph.run_episode(seed, episode_budget_n(spec, shard.cell, seed))
        if result["infrastructure"]:
            raise _SlowLayerDied(f"episode seed {seed}: {'; '.join(result['infrastructure'])}")
        control, verdict = result["control"], result["verdict"]
        _check_cell(spec, shard.cell, seed, control, verdict)
        record = {"cell": shard.name, "seed": seed, "f_max_n": control["f_max_n"], "control": control,
                  "verdict": verdict, "bag": os.path.relpath(cache.dir / verdict["bag"], work_dir),
                  "episode_wall_s": result["episode_wall_s"]}
        records.append(record)
        todo.pop(0)
        on_event({"episode": summary(record)})


def _check_cell(spec: SweepSpec, cell: Cell, seed: int, control: dict[str, Any], verdict: dict[str, Any]) -> None:
    """That the episode the graph answered with is of ``cell``'s configuration and ``seed``, as
    the evaluator recorded it (its ``started`` event) and as the control node ran it; else
    :class:`~forgeplus_bringup.errors.EpisodeMismatch`: the episode is lost, never a result."""
    from forgeplus_bringup.errors import EpisodeMismatch

    want = graph_config(spec, cell, Path("."))
    expected = {"task": want.task, "gripper": want.gripper, "object_class": want.object_class, "flow": want.flow,
                "disturbance": want.disturbance, "recovery": want.recovery}
    started = verdict.get("config", {})
    wrong = {k: started.get(k) for k, v in expected.items() if started.get(k) != v}
    if int(verdict.get("seed", -1)) != seed or int(control.get("seed", -1)) != seed:
        wrong["seed"] = (verdict.get("seed"), control.get("seed"))
    if control.get("policy") != spec.policy:
        wrong["policy"] = control.get("policy")
    if wrong:
        raise EpisodeMismatch(f"episode seed {seed} of {cell.name} came back as another episode: "
                              + ", ".join(f"{k} {v!r} where {expected.get(k, seed if k == 'seed' else spec.policy)!r} "
                                          "was asked" for k, v in wrong.items()))


def episode_budget_n(spec: SweepSpec, cell: Cell, seed: int) -> float:
    """The F_max [N] an episode of ``cell`` is given: the budget setter's for its class
    (``supervisor``), 0 for the control node's class table (``class_table``), or a baseline's."""
    budget, object_class = cell.budget, cell.object_class
    if budget == "supervisor":
        if object_class not in spec.budgets:
            raise EvalError(f"no budget of the budget setter for {object_class!r} (ask_budgets first)")
        return spec.budgets[object_class]
    if budget == "class_table":
        return 0.0  # the control node applies the class budget
    return baseline_budget(budget, object_class, seed).f_max_n


def ask_budgets(spec: SweepSpec, cell: Cell, classes: Sequence[str], out_dir: Path) -> dict[str, dict[str, Any]]:
    """The budget setter's answer for each object class, asked once through the supervisor node
    of ``cell``'s graph, started alone (so every shard of a class gets the same F_max, whichever
    backend). The budget setter is the sweep's backend, also where ``cell``'s recovery is a
    baseline served by the supervisor node (a baseline sets no budgets)."""
    from forgeplus_bringup.graph import Graph

    budget_cell = cell._replace(recovery="supervisor")
    with Graph(graph_config(spec, budget_cell, out_dir), only=("supervisor",)) as graph:
        answers = {c: graph.set_budget(c) for c in classes}
    return {c: {k: a[k] for k in ("f_max_n", "valid", "backend", "fallback_reason", "rationale")}
            for c, a in answers.items()}


def summary(record: dict[str, Any]) -> dict[str, Any]:
    """An episode as the sweep's results list it (its record without the control node's log)."""
    control = record["control"]
    return {"cell": record["cell"], "seed": record["seed"], "f_max_n": record["f_max_n"], "verdict": record["verdict"],
            "success": completed(control) and not record["verdict"]["broken"], "attempts": control["attempts"],
            "decisions": [d["action"] for d in control["decisions"]]}
