"""Replay analysis of recorded episodes: what happened, from the bags alone.

    .venv/bin/python -m forgeplus_eval.replay results/quick --out results/quick/replay --series

Finds every episode bag (a folder with ``metadata.yaml``) under the given folders (a
graph's ``out_dir`` or a whole sweep), reads it with ``rosbags`` (the message types come
from the bag itself: no ROS install needed) and recomputes from the recorded topics:
ticks, the peak contact force on the part, the ticks whose contact exceeded F_max, the
peak commanded force after the clamp and the saturated ticks, the wrist's peak force,
the time in each phase, the attempts, and the recovery decisions; next to the
evaluator's private records (the ``F_break`` draw and the verdict). Each episode is then
checked: its contact reports are complete (one per tick the control node counted, none
missing), so are its clamped commands (one per tick, the same ticks), the recorded verdict's peak
is the replayed one, the breakage re-judged from the replayed peak and the recorded draw
is the recorded verdict, and no commanded force went above F_max. Writes
``replay.json``, ``replay.csv`` and ``replay.md`` to ``--out`` and, with ``--series``,
one CSV per episode with every tick (to plot), ``series/<run>__<bag>_ticks.csv``. Exit code 1 if any check fails.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import subprocess
import sys
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from .bag_read import read_messages, stamp_ns
from .metrics import EpisodeFacts, backend_failures, cell_metrics, completed, write_metric_tables
from .recording import PRIVATE_TOPIC
from .tables import write_tables

__all__ = ["BagData", "EpisodeReplay", "facts_from_replay", "find_bags", "main", "metrics_rows", "parser", "read_bag",
           "replay_bag"]

CONTACT, COMMAND, WRENCH, EVENTS, POSE = ("/forgeplus/contact", "/forgeplus/command", "/forgeplus/wrench",
                                          "/forgeplus/episode_events", "/forgeplus/part_pose")
SERIES_COLUMNS = ("tick", "time_s", "phase", "attempt", "contact_peak_n", "contact_single_peak_n", "grip_normal_n",
                  "command_applied_n", "command_asked_n", "saturated", "f_max_n", "wrist_fx_n", "wrist_fy_n",
                  "wrist_fz_n", "part_z_m")
TABLE_COLUMNS = ("bag", "seed", "object_class", "gripper", "disturbance", "recovery", "ticks", "seated", "broken",
                 "f_break_n", "peak_contact_n", "ticks_over_f_max", "peak_command_n", "f_max_n", "saturated_ticks",
                 "attempts", "decisions", "checks")


@dataclass
class EpisodeReplay:
    """One episode as its bag tells it (forces [N], times [s] of sim time)."""

    bag: str
    seed: int = -1
    object_class: str = ""
    task: str = ""
    gripper: str = ""
    disturbance: str = ""
    recovery: str = ""
    policy: str = ""
    ticks: int = 0  # contact reports
    duration_s: float = 0.0
    seated: bool | None = None
    broken: bool | None = None  # the recorded verdict
    f_break_n: float = math.nan  # the recorded draw
    peak_contact_n: float = 0.0  # replayed from the contact reports
    ticks_over_f_max: int = 0
    peak_command_n: float = 0.0  # replayed from the commands, after the clamp
    saturated_ticks: int = 0
    f_max_n: float = 0.0  # the highest ceiling of any command (press-harder raises it)
    f_max_start_n: float = 0.0  # the budget the episode started with
    completed: bool = False  # the control node's: the task done, broken or not
    timed_out: bool = False
    bad_release: bool = False
    release_contact_n: float | None = None
    peak_wrist_n: float = 0.0
    attempts: int = 0
    decisions: list[str] = field(default_factory=list)
    backend_failures: int = 0  # decisions the slow layer's backend gave no usable answer to (metrics.backend_failures)
    phase_ticks: dict[str, int] = field(default_factory=dict)
    checks: dict[str, bool] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(self.checks.values()) and not self.problems


def find_bags(folders: Iterable[Path]) -> list[Path]:
    """Every episode bag under ``folders`` (a folder holding ``metadata.yaml``), sorted."""
    bags: set[Path] = set()
    for folder in folders:
        folder = Path(folder)
        if (folder / "metadata.yaml").is_file():
            bags.add(folder)
        bags.update(p.parent for p in folder.rglob("metadata.yaml"))
    return sorted(bags)


def _norm(v: Any) -> float:
    return math.sqrt(v.x * v.x + v.y * v.y + v.z * v.z)


@dataclass
class BagData:
    """What one bag holds, by tick (contacts, commands) or stamp [ns] (wrenches, poses)."""

    counts: dict[str, int] = field(default_factory=dict)  # messages per topic
    contacts: dict[int, Any] = field(default_factory=dict)
    commands: dict[int, Any] = field(default_factory=dict)
    wrenches: dict[int, Any] = field(default_factory=dict)
    poses: dict[int, float] = field(default_factory=dict)
    pose_full: dict[int, Any] = field(default_factory=dict)  # the part's whole pose, by stamp
    private: list[dict[str, Any]] = field(default_factory=list)
    events: list[tuple[str, dict[str, Any]]] = field(default_factory=list)


def read_bag(bag: Path, poses_full: bool = False, private: bool = True) -> BagData:
    """What ``bag`` holds of the replayed topics (with ``private``, the evaluator's records too;
    with ``poses_full``, the part's whole pose and not only its height)."""
    d = BagData()
    read = read_messages(bag, (CONTACT, COMMAND, WRENCH, EVENTS, POSE, *((PRIVATE_TOPIC,) if private else ())))
    d.counts = read.counts
    for topic, msg in read.messages:
        if topic == CONTACT:
            d.contacts[int(msg.tick)] = msg
        elif topic == COMMAND:
            d.commands[int(msg.tick)] = msg
        elif topic == WRENCH:
            d.wrenches[stamp_ns(msg.header)] = msg.wrench.force
        elif topic == POSE:
            d.poses[stamp_ns(msg.header)] = float(msg.pose.position.z)
            if poses_full:
                d.pose_full[stamp_ns(msg.header)] = msg.pose
        elif topic == EVENTS:
            d.events.append((str(msg.event), json.loads(msg.detail_json or "{}")))
        else:
            d.private.append(json.loads(msg.data))
    return d


def replay_bag(bag: Path, series: Path | None = None) -> EpisodeReplay:
    """Replay one bag; with ``series``, write its per-tick CSV there."""
    d = read_bag(bag)
    r = EpisodeReplay(bag=str(bag))
    started = next((e for name, e in d.events if name == "started"), {})
    ended = next((e for name, e in d.events if name == "ended"), None)
    result = (ended or {}).get("result", {})
    verdict = next((p["verdict"] for p in d.private if "verdict" in p), None)
    _fill_record(r, d, started, result, verdict)
    ticks = sorted(d.contacts)
    _replay_ticks(r, d, ticks, started)
    _check(r, d, ticks, ended, result, verdict)
    if series is not None:
        _write_series(series / f"{_label(Path(bag)).replace('/', '__')}_ticks.csv", ticks, d.contacts, d.commands,
                      d.wrenches, d.poses)
    return r


def _fill_record(r: EpisodeReplay, d: BagData, started: dict[str, Any], result: dict[str, Any],
                 verdict: dict[str, Any] | None) -> None:
    """The episode as the bag's events and the evaluator's private records tell it."""
    draw = next((p for p in d.private if "f_break_n" in p and "verdict" not in p), {})
    r.seed = int(draw.get("seed", (verdict or {}).get("seed", -1)))
    r.object_class = str(started.get("object_class", draw.get("object_class", "")))
    for key in ("task", "gripper", "disturbance", "recovery"):
        setattr(r, key, str(started.get(key, "")))
    r.policy = str(result.get("policy", "expert" if result else ""))
    r.f_break_n = float(draw.get("f_break_n", math.nan))
    r.seated = result.get("seated")
    r.completed, r.timed_out = completed(result), bool(result.get("timed_out"))
    r.bad_release = bool(result.get("bad_release"))
    release = result.get("release_contact_n")
    r.release_contact_n = None if release is None else float(release)
    r.f_max_start_n = float(started.get("f_max_n", 0.0))
    r.attempts = int(result.get("attempts", 0))
    r.decisions = [str(x.get("action")) for x in result.get("decisions", [])]
    r.backend_failures = backend_failures(result.get("decisions", []))


def _replay_ticks(r: EpisodeReplay, d: BagData, ticks: list[int], started: dict[str, Any]) -> None:
    """Peaks, ticks over the ceiling, saturations and phases, from the per-tick messages alone."""
    r.ticks = len(ticks)
    if ticks:
        r.duration_s = (stamp_ns(d.contacts[ticks[-1]].header) - stamp_ns(d.contacts[ticks[0]].header)) / 1e9
    f_max_by_tick = {t: float(c.f_max_n) for t, c in d.commands.items()}
    r.f_max_n = max(f_max_by_tick.values(), default=float(started.get("f_max_n", 0.0)))
    default_f_max = float(started.get("f_max_n", r.f_max_n))
    for t in ticks:
        peak = float(d.contacts[t].peak_env_normal_n)
        r.peak_contact_n = max(r.peak_contact_n, peak)
        if peak > f_max_by_tick.get(t, default_f_max):
            r.ticks_over_f_max += 1
    for c in d.commands.values():
        r.peak_command_n = max(r.peak_command_n, _norm(c.force_applied_n))
        r.saturated_ticks += bool(c.saturated)
        r.phase_ticks[str(c.phase)] = r.phase_ticks.get(str(c.phase), 0) + 1
    r.peak_wrist_n = max((_norm(f) for f in d.wrenches.values()), default=0.0)


def _check(r: EpisodeReplay, d: BagData, ticks: list[int], ended: dict[str, Any] | None, result: dict[str, Any],
           verdict: dict[str, Any] | None) -> None:
    """The bag's own consistency: complete, the verdict re-judged, every command under its ceiling."""
    if ended is None:
        r.problems.append("no 'ended' event: the episode did not finish in this bag")
    if verdict is None:
        r.problems.append("no verdict among the evaluator's private records")
    if ticks:  # every tick of the episode, staging included, as the control node counted them
        expected = int(result.get("ticks", 0)) + int(result.get("staging_ticks", 0)) if result else len(ticks)
        r.checks["contact_reports_complete"] = ticks == list(range(ticks[0], ticks[-1] + 1)) and (
            d.counts.get(CONTACT, 0) == len(ticks) == expected)
        r.checks["commands_complete"] = sorted(d.commands) == ticks and d.counts.get(COMMAND, 0) == len(ticks)
    if verdict is not None:
        r.broken = bool(verdict["broken"])
        r.checks["verdict_peak_is_the_replayed_peak"] = math.isclose(float(verdict["peak_contact_n"]),
                                                                    r.peak_contact_n, rel_tol=1e-12, abs_tol=1e-12)
        r.checks["breakage_rejudged_agrees"] = (r.peak_contact_n > r.f_break_n) == r.broken
    if d.commands:
        r.checks["command_within_f_max"] = all(_norm(c.force_applied_n) <= float(c.f_max_n) + 1e-9
                                               for c in d.commands.values())


def _write_series(path: Path, ticks: list[int], contacts: dict[int, Any], commands: dict[int, Any],
                  wrenches: dict[int, Any], poses: dict[int, float]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(SERIES_COLUMNS)
        for t in ticks:
            c, cmd = contacts[t], commands.get(t)
            stamp = stamp_ns(c.header)
            force = wrenches.get(stamp)
            w.writerow([t, f"{stamp / 1e9:.6f}", cmd.phase if cmd else "", cmd.attempt if cmd else "",
                        c.peak_env_normal_n, c.peak_single_env_normal_n, c.grip_normal_n,
                        _norm(cmd.force_applied_n) if cmd else "", _norm(cmd.force_asked_n) if cmd else "",
                        int(cmd.saturated) if cmd else "", cmd.f_max_n if cmd else "",
                        *((force.x, force.y, force.z) if force is not None else ("", "", "")),
                        poses.get(stamp, "")])


def facts_from_replay(r: EpisodeReplay) -> EpisodeFacts:
    """The metrics' facts of one replayed episode: the peak from its contact reports, the
    breakage re-judged against its recorded draw, the saturations from its commands, the rest
    from its ``started`` and ``ended`` events; the cell is the bag's folder (a sweep's cell)."""
    return EpisodeFacts(
        cell=Path(r.bag).parent.name, seed=r.seed, seated=r.completed, timed_out=r.timed_out,
        broken=r.peak_contact_n > r.f_break_n, f_max_n=r.f_max_start_n, f_break_n=r.f_break_n,
        peak_contact_n=r.peak_contact_n, saturated_ticks=r.saturated_ticks, attempts=r.attempts,
        actions=tuple(r.decisions), bad_release=r.bad_release, release_contact_n=r.release_contact_n,
        backend_failures=r.backend_failures)


def metrics_rows(replays: Iterable[EpisodeReplay]) -> list[dict[str, Any]]:
    """The seven metrics per cell (:mod:`.metrics`), from replayed episodes alone, cells sorted."""
    by_cell: dict[str, list[EpisodeFacts]] = {}
    for r in replays:
        if r.ok:
            f = facts_from_replay(r)
            by_cell.setdefault(f.cell, []).append(f)
    return [cell_metrics(cell, sorted(facts, key=lambda f: f.seed)) for cell, facts in sorted(by_cell.items())]


def _label(bag: Path) -> str:
    """A bag's name with its run's (a sweep's cells hold bags of the same names)."""
    return f"{bag.parent.name}/{bag.name}"


def _row(r: EpisodeReplay) -> dict[str, Any]:
    row = {k: getattr(r, k) for k in TABLE_COLUMNS if k not in ("decisions", "checks", "bag")}
    row["bag"] = _label(Path(r.bag))
    row["decisions"] = " ".join(r.decisions) or "-"
    row["checks"] = "ok" if r.ok else "FAILED: " + ", ".join([k for k, v in r.checks.items() if not v] + r.problems)
    for key in ("f_break_n", "peak_contact_n", "peak_command_n", "f_max_n"):
        row[key] = round(float(row[key]), 3)
    return row


def parser() -> argparse.ArgumentParser:
    """The command line of ``replay`` (and of its counterfactual, :mod:`.counterfactual`)."""
    p = argparse.ArgumentParser(prog="python -m forgeplus_eval.replay", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("folders", type=Path, nargs="+", help="a graph's out_dir, a sweep's --out, or bags")
    p.add_argument("--out", type=Path, default=None, help="where replay.{json,csv,md} go (default: the first folder)")
    p.add_argument("--series", action="store_true", help="also one per-tick CSV per episode (under --out/series)")
    cf = p.add_argument_group("counterfactual replay (forgeplus_eval.counterfactual)")
    cf.add_argument("--counterfactual", nargs="+", default=None, metavar="SELECTOR",
                    help="ask these selectors what they would have chosen at every recorded failure: "
                         "reasoned, rules, vision_proxy, press_harder, openai, ollama")
    cf.add_argument("--local-model", action="store_true",
                    help="add the openai backend against the local llama-server (started for the run)")
    cf.add_argument("--base-url", default=None, help="the openai/ollama backend's server")
    cf.add_argument("--model", default=None)
    cf.add_argument("--limit", type=int, default=0,
                    help="ask an LLM server (openai, ollama) at most this many failures, spread evenly (0: all)")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser().parse_args(argv)
    if args.counterfactual or args.local_model:
        # the selectors (the agent stack) run in a process of their own, never beside the evaluator's
        # records; the counterfactual reads the bags' public topics only
        return subprocess.call([sys.executable, "-m", "forgeplus_eval.counterfactual", *argv])
    missing = [str(f) for f in args.folders if not f.exists()]
    if missing:
        print(f"error: no such folder: {', '.join(missing)}", file=sys.stderr)
        return 2
    bags = find_bags(args.folders)
    if not bags:
        print(f"error: no episode bags (folders with metadata.yaml) under {', '.join(map(str, args.folders))}",
              file=sys.stderr)
        return 2
    out = args.out or args.folders[0]
    replays = []
    for i, bag in enumerate(bags, 1):
        try:
            replays.append(replay_bag(bag, out / "series" if args.series else None))
        except Exception as err:  # noqa: BLE001 - an unreadable bag is reported, the rest replayed
            replays.append(EpisodeReplay(bag=str(bag), problems=[f"unreadable: {type(err).__name__}: {err}"]))
        print(f"[{i}/{len(bags)}] {bag}: {_row(replays[-1])['checks']}", file=sys.stderr, flush=True)
    out.mkdir(parents=True, exist_ok=True)
    (out / "replay.json").write_text(json.dumps([asdict(r) | {"ok": r.ok} for r in replays], indent=1))
    print("\n".join(write_tables(out, "replay", TABLE_COLUMNS, [_row(r) for r in replays])))
    rows = metrics_rows(replays)
    transfer = write_metric_tables(out, "metrics", rows, "The seven metrics per cell, from the bags alone.")
    (out / "metrics.json").write_text(json.dumps({"cells": rows, "transfer": transfer}, indent=1))
    failed = sum(not r.ok for r in replays)
    print(f"replay: {len(replays)} episode(s), {failed} with a failed check; results in {out}/replay.{{json,csv,md}}, "
          f"the metrics per cell in {out}/metrics.{{json,csv,md}}"
          + (f", per-tick series in {out}/series" if args.series else ""), file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
