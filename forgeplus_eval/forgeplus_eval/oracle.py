"""The best action of every failure, found by simulation.

    .venv/bin/python -m forgeplus_eval.oracle RESULTS --out DIR [--workers 2] [--resume]
    .venv/bin/python -m forgeplus_eval.sweep ... --oracle     # the same on the sweep's --out, into <out>/oracle

``RESULTS`` is a sweep's ``--out`` (its ``journal.jsonl`` and ``sweep.json``) or a preset's, whose
groups are sweeps. Every episode that reached a decision point is run again in this process, on
the gate's path (the same world, registered skill, F_max, step cap and seed; the verdict of
:mod:`.judge`), each decision answered as recorded (action, parameters, escalation). At every
decision point the whole episode is copied (:meth:`~forgeplus_control.episode.DecisionPoint.branch`:
MuJoCo's full data, the controller, clamp, skill, detector and every random stream) and each
menu action runs from the copy to the episode's end, under the same F_max and with the same
attempts left; **a branch answers every later decision of its own with the same action** (its
default parameters), so an action is credited only with what it does itself, not with a
selector's later choice. An action *works* where its branch ends with the task done and the part
not broken (the evaluator's success).

The replay must be the recorded episode: its result (seated, completed, peak contact to the
last bit, ticks, attempts, the actions) is compared with the record, and an episode that differs
(another checkpoint registered since, a realtime clock) is listed as not reproduced and its
decision points are not used. Branches are shared: the decision points of episodes with the same
world, skill, F_max, seed and decisions so far (the first decision of every selector on a seed,
above all) are branched once.

Output in ``--out``: ``oracle.jsonl``, a line per decision point (``cell``, ``seed``, ``attempt``,
``fault``, ``failure``, ``chosen``, and per action ``seated``, ``broken``, ``success``, ``ticks``,
``peak_contact_n``), written as each episode finishes (``--resume`` skips those done); and
``oracle.md`` / ``oracle.json`` (:mod:`.oracle_tables`): each selector's regret and the
confusion matrices.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from forgeplus_control.episode import episode_default

from .errors import EvalError
from .files import append_line, write_atomic

__all__ = ["EpisodeSpec", "OracleRun", "episode_specs", "main", "oracle_episode"]

# the fields of a replay that must equal the record's for the episode to count as reproduced
REPRODUCED_FIELDS = ("seated", "completed", "timed_out", "aborted", "attempts", "peak_contact_n", "ticks")


@dataclass(frozen=True)
class EpisodeSpec:
    """One recorded episode: what is needed to run it again, and what it recorded."""

    cell: str
    selector: str  # the cell's recovery, "supervisor:<backend>" for the supervisor's
    task: str
    gripper: str
    object_class: str
    disturbance: str
    flow: str
    policy: str
    f_max_n: float
    step_cap_s: float
    k_max: int
    allow_force_escalation: bool
    seed: int
    clock: str
    control: dict[str, Any]  # the control node's record (decisions, result)
    fault: dict[str, Any]
    recorded_success: bool  # the evaluator's verdict on the recorded episode

    @property
    def world_key(self) -> tuple[Any, ...]:
        return (self.task, self.gripper, self.object_class, self.disturbance, self.flow, self.policy)


def _sweep_dirs(results: Path) -> list[Path]:
    """The sweep folders under ``results``: itself, or a preset's groups."""
    if (results / "journal.jsonl").exists():
        return [results]
    found = sorted(p.parent for p in results.glob("*/journal.jsonl"))
    if not found:
        raise EvalError(f"{results} holds no sweep (no journal.jsonl in it or in a folder of it): give a sweep's "
                        "--out or a preset's")
    return found


def episode_specs(results: Path) -> list[EpisodeSpec]:
    """Every episode recorded under ``results`` (a sweep or a preset), in the journals' order."""
    from .metrics import selector_name
    from .sweep_results import read_journal

    specs = []
    for folder in _sweep_dirs(results):
        config = json.loads((folder / "sweep.json").read_text())["config"]
        for rec in read_journal(folder / "journal.jsonl"):
            vconf, control = rec["verdict"]["config"], rec["control"]
            specs.append(EpisodeSpec(
                cell=str(rec["cell"]), selector=selector_name(str(rec["cell"]), config), task=str(vconf["task"]),
                gripper=str(vconf["gripper"]),
                object_class=str(vconf["object_class"]), disturbance=str(vconf["disturbance"]),
                flow=str(vconf["flow"]), policy=str(control.get("policy", config.get("policy", "learned"))),
                f_max_n=float(rec["f_max_n"]), step_cap_s=float(config.get("step_cap_s") or episode_default("step_cap_s")),
                k_max=int(config.get("k_max", episode_default("k_max"))),
                allow_force_escalation=bool(vconf.get("allow_force_escalation")),
                seed=int(rec["seed"]), clock=str(control.get("clock", "lockstep")), control=control,
                fault=dict(control.get("fault") or {"family": str(vconf["disturbance"])}),
                recorded_success=bool(rec["verdict"].get("success"))))
    return specs


# ---- one episode ----------------------------------------------------------------------

class _Worlds:
    """The worlds and skills of one process, kept across episodes (a world build costs ~0.1 s)."""

    def __init__(self) -> None:
        self._cache: dict[tuple[Any, ...], tuple[Any, Any]] = {}

    def get(self, spec: EpisodeSpec) -> tuple[Any, Any]:
        if spec.world_key not in self._cache:
            from forgeplus_control.policy import load_skill
            from forgeplus_sim import World, default_config

            skill, _ = load_skill(spec.policy, spec.task, spec.gripper)
            world = World(default_config(spec.task, spec.gripper, spec.object_class, flow=spec.flow,
                                         disturbance=spec.disturbance))
            self._cache[spec.world_key] = (world, skill)
        return self._cache[spec.world_key]


def _recorded_hook(decisions: Sequence[dict[str, Any]]) -> Any:
    """A hook answering the recorded decisions in order (then the safe action, never reached when
    the replay is the recorded episode)."""
    from forgeplus_control.episode import RecoveryDecision
    from forgeplus_control.primitives import SAFE_ACTION

    answers = iter(decisions)

    def hook(request: Any) -> Any:
        d = next(answers, None)
        if d is None:
            return RecoveryDecision(SAFE_ACTION, {}, source="replay:beyond-record")
        escalation = d.get("escalation")
        return RecoveryDecision(str(d["action"]), dict(d.get("params") or {}), source="replay",
                                escalate_f_max_n=float(escalation) if isinstance(escalation, (int, float)) else None)

    return hook


def _prefix_key(spec: EpisodeSpec, attempt: int) -> tuple[Any, ...]:
    """What the state at decision ``attempt`` depends on: the world, skill, F_max, cap, seed and
    the decisions before it."""
    before = tuple((str(d["action"]), tuple(sorted((d.get("params") or {}).items())), str(d.get("escalation")))
                   for d in spec.control.get("decisions", [])[: attempt - 1])
    return (*spec.world_key, spec.f_max_n, spec.step_cap_s, spec.k_max, spec.seed, before)


def _outcome(spec: EpisodeSpec, result: Any) -> dict[str, Any]:
    from .judge import judge_episode

    verdict = judge_episode(spec.object_class, spec.seed, result.peak_contact_n, spec.f_max_n)
    return {"seated": bool(result.seated), "broken": bool(verdict.broken),
            "success": bool(result.completed and not verdict.broken), "ticks": int(result.ticks),
            "timed_out": bool(result.timed_out), "peak_contact_n": float(result.peak_contact_n),
            "actions": [str(d["action"]) for d in result.decisions]}


def _differences(spec: EpisodeSpec, result: Any) -> list[str]:
    rec = spec.control
    diffs = [f"{k}: recorded {rec.get(k)!r}, replayed {getattr(result, k)!r}" for k in REPRODUCED_FIELDS
             if rec.get(k) != getattr(result, k)]
    recorded = [str(d["action"]) for d in rec.get("decisions", [])]
    replayed = [str(d["action"]) for d in result.decisions]
    if recorded != replayed:
        diffs.append(f"actions: recorded {recorded}, replayed {replayed}")
    return diffs


class _Stop(Exception):
    """The replay has branched its last decision point (``max_attempt``)."""


def _window_differences(request: Any, recorded: dict[str, Any] | None) -> list[str]:
    """The decision window of a replayed decision point against the recorded one (exact floats)."""
    attempt = request.attempt
    if recorded is None:
        return [f"decision {attempt}: not in the record"]
    replayed = {"failure": request.failure, "peak_axial_n": request.window.peak_axial_n,
                "net_descent_mm": request.window.net_descent_m * 1000}
    return [f"decision {attempt} {k}: recorded {recorded.get(k)!r}, replayed {v!r}" for k, v in replayed.items()
            if recorded.get(k) != v]


def oracle_episode(spec: EpisodeSpec, worlds: _Worlds, actions: Sequence[str],
                   cache: dict[tuple[Any, ...], dict[str, dict[str, Any]]],
                   max_attempt: int | None = None) -> dict[str, Any]:
    """Replay one recorded episode and branch every decision point into each of ``actions``.

    Each decision point's window (failure, peak axial force, net descent) must be the recorded
    one to the bit, and the replay's result the recorded result. With ``max_attempt``, the replay
    stops after branching that decision point (the rest of the episode is not run: only the
    windows up to it are compared).

    Returns ``{"reproduced": bool, "differences": [...], "points": [row, ...], "branches": n,
    "replayed_to": "end" or "decision N"}``."""
    from forgeplus_control.episode import EpisodeSettings, RecoveryDecision, fixed_decision, run_episode

    world, skill = worlds.get(spec)
    branched = {"n": 0}
    points: list[dict[str, Any]] = []
    decisions = list(spec.control.get("decisions", []))
    diffs: list[str] = []

    def at_decision(point: Any) -> None:
        attempt = point.request.attempt
        diffs.extend(_window_differences(point.request, decisions[attempt - 1] if attempt <= len(decisions) else None))
        key = _prefix_key(spec, attempt)
        if key not in cache:
            outcomes = {}
            for action in actions:
                result = point.branch().finish(RecoveryDecision(action, {}, source=f"oracle:{action}"),
                                               fixed_decision(action))
                outcomes[action] = _outcome(spec, result)
                branched["n"] += 1
            cache[key] = outcomes
        points.append({"attempt": attempt, "failure": point.request.failure, "outcomes": cache[key]})
        if max_attempt is not None and attempt >= max_attempt:
            raise _Stop

    settings = EpisodeSettings(k_max=spec.k_max, step_cap_s=spec.step_cap_s,
                               allow_force_escalation=spec.allow_force_escalation)
    replayed_to = "end"
    try:
        result = run_episode(world, spec.seed, spec.f_max_n, _recorded_hook(decisions), settings, skill=skill,
                             at_decision=at_decision)
        diffs.extend(_differences(spec, result))
    except _Stop:
        replayed_to = f"decision {max_attempt}"
    rows = []
    for p, d in zip(points, decisions):
        works = sorted(a for a, o in p["outcomes"].items() if o["success"])
        rows.append({"cell": spec.cell, "selector": spec.selector, "gripper": spec.gripper,
                     "object_class": spec.object_class, "seed": spec.seed, "attempt": p["attempt"],
                     "fault": spec.fault, "failure": p["failure"], "chosen": str(d["action"]),
                     "chosen_by": str(d.get("source", "")), "works": works,
                     "signature": str((d.get("slow_layer") or {}).get("signature_text", "")),
                     "chosen_works": str(d["action"]) in works, "actions": p["outcomes"]})
    return {"reproduced": not diffs, "differences": diffs, "points": rows, "branches": branched["n"],
            "replayed_to": replayed_to}


# ---- a run over many episodes -----------------------------------------------------------

_WORLDS: _Worlds | None = None


def _run_group(specs: list[EpisodeSpec], actions: tuple[str, ...],
               max_attempt: int | None = None) -> list[tuple[EpisodeSpec, dict[str, Any]]]:
    """A worker's task: the episodes of one world and seed (their first decision points shared)."""
    global _WORLDS
    if _WORLDS is None:
        _WORLDS = _Worlds()
    cache: dict[tuple[Any, ...], dict[str, dict[str, Any]]] = {}
    return [(spec, oracle_episode(spec, _WORLDS, actions, cache, max_attempt)) for spec in specs]


def _groups(specs: Iterable[EpisodeSpec]) -> list[list[EpisodeSpec]]:
    by: dict[tuple[Any, ...], list[EpisodeSpec]] = {}
    for s in specs:
        by.setdefault((*s.world_key, s.f_max_n, s.step_cap_s, s.seed), []).append(s)
    return list(by.values())


def _episode_id(cell: str, seed: int) -> str:
    return f"{cell}/{seed}"


class OracleRun:
    """The oracle over the episodes of ``results``, written to ``out`` as it goes."""

    def __init__(self, results: Path, out: Path, actions: Sequence[str], workers: int, resume: bool,
                 limit: int | None = None, max_attempt: int | None = None) -> None:
        self.results, self.out, self.actions = Path(results), Path(out), tuple(actions)
        self.max_attempt = max_attempt
        self.workers, self.resume, self.limit = max(1, workers), resume, limit
        self.jsonl, self.episodes_jsonl = self.out / "oracle.jsonl", self.out / "oracle_episodes.jsonl"

    def _pending(self) -> tuple[list[EpisodeSpec], int, list[EpisodeSpec]]:
        specs = episode_specs(self.results)
        with_points = [s for s in specs if s.control.get("decisions")]
        done: set[str] = set()
        if self.resume and self.episodes_jsonl.exists():
            from .sweep_results import read_journal

            done = {_episode_id(r["cell"], int(r["seed"])) for r in read_journal(self.episodes_jsonl)}
        elif self.jsonl.exists() or self.episodes_jsonl.exists():
            raise EvalError(f"{self.out} already holds an oracle run: give --resume to continue it, or another --out")
        todo = [s for s in with_points if _episode_id(s.cell, s.seed) not in done]
        if self.limit is not None:
            todo = todo[: self.limit]
        return todo, len(specs) - len(with_points), specs

    def run(self) -> int:
        self.out.mkdir(parents=True, exist_ok=True)
        todo, without, _ = self._pending()
        config = {"results": str(self.results), "actions": list(self.actions), "max_attempt": self.max_attempt}
        config_path = self.out / "oracle_config.json"
        if self.resume and config_path.exists():
            was = json.loads(config_path.read_text())
            changed = [k for k in ("actions", "max_attempt") if was.get(k) != config[k]]
            if changed:
                raise EvalError(f"--resume with another oracle run in {self.out}: "
                                + ", ".join(f"{k} was {was.get(k)!r}, now {config[k]!r}" for k in changed))
        write_atomic(config_path, json.dumps(config, indent=1))
        groups = _groups(todo)
        total, finished, t0 = len(todo), 0, time.monotonic()
        print(f"oracle: {total} episode(s) with decision points to branch ({without} without any), "
              f"{len(groups)} group(s), actions {', '.join(self.actions)}, {self.workers} worker(s)",
              file=sys.stderr, flush=True)
        for spec, out in self._results(groups):
            finished += 1
            self._write(spec, out)
            elapsed = time.monotonic() - t0
            eta = elapsed / finished * (total - finished)
            works = ", ".join(f"{p['attempt']}:{'+'.join(p['works']) or '-'}" for p in out["points"])
            print(f"[{finished}/{total}] {spec.cell} seed {spec.seed}: "
                  f"{'reproduced' if out['reproduced'] else 'NOT REPRODUCED'}, {out['branches']} branch(es), "
                  f"works {works} | {elapsed / 60:.1f} min, ETA {eta / 60:.1f} min", file=sys.stderr, flush=True)
        from .oracle_tables import write_oracle_tables

        write_oracle_tables(self.out)
        return 0

    def _results(self, groups: list[list[EpisodeSpec]]) -> Iterator[tuple[EpisodeSpec, dict[str, Any]]]:
        if self.workers == 1 or len(groups) <= 1:
            for g in groups:
                yield from _run_group(g, self.actions, self.max_attempt)
            return
        with ProcessPoolExecutor(max_workers=self.workers) as pool:
            running: set[Future[list[tuple[EpisodeSpec, dict[str, Any]]]]] = {
                pool.submit(_run_group, g, self.actions, self.max_attempt) for g in groups}
            while running:
                finished, running = wait(running, return_when=FIRST_COMPLETED)
                for f in finished:
                    yield from f.result()

    def _write(self, spec: EpisodeSpec, out: dict[str, Any]) -> None:
        if out["reproduced"]:
            for row in out["points"]:
                append_line(self.jsonl, json.dumps(row, sort_keys=True) + "\n")
        append_line(self.episodes_jsonl, json.dumps({
            "cell": spec.cell, "selector": spec.selector, "seed": spec.seed, "fault": spec.fault,
            "reproduced": out["reproduced"], "differences": out["differences"], "decision_points": len(out["points"]),
            "branches": out["branches"], "replayed_to": out["replayed_to"],
            "recorded_success": spec.recorded_success}, sort_keys=True) + "\n")


def _parser() -> argparse.ArgumentParser:
    from forgeplus_control.primitives import MENU

    p = argparse.ArgumentParser(prog="python -m forgeplus_eval.oracle", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("results", type=Path, help="a sweep's --out (or a preset's, its groups)")
    p.add_argument("--out", type=Path, default=None, help="where oracle.jsonl and oracle.md go (default RESULTS/oracle)")
    p.add_argument("--actions", nargs="+", default=list(MENU), help=f"the branches (default the menu: {', '.join(MENU)})")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes (default one per core)")
    p.add_argument("--resume", action="store_true", help="continue an oracle run in --out")
    p.add_argument("--limit", type=int, default=None, help="branch at most this many episodes")
    p.add_argument("--max-attempt", type=int, default=None,
                   help="branch only the decision points of attempts 1..N (the replay stops there; its windows are "
                        "still checked against the record); default: every decision point")
    p.add_argument("--tables", action="store_true", help="only write oracle.md again from --out's oracle.jsonl")
    return p


def main(argv: list[str] | None = None) -> int:
    from forgeplus_control.primitives import MENU

    args = _parser().parse_args(argv)
    out = args.out if args.out is not None else args.results / "oracle"
    unknown = [a for a in args.actions if a not in MENU]
    if unknown:
        print(f"oracle: unknown action(s) {', '.join(unknown)}; the menu is: {', '.join(MENU)}", file=sys.stderr)
        return 2
    try:
        if args.tables:
            from .oracle_tables import write_oracle_tables

            write_oracle_tables(out)
            return 0
        if args.max_attempt is not None and args.max_attempt < 1:
            raise EvalError(f"--max-attempt is an attempt number, 1 or more, not {args.max_attempt}")
        return OracleRun(args.results, out, args.actions, args.workers, args.resume, args.limit,
                         args.max_attempt).run()
    except EvalError as err:
        print(f"oracle: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
