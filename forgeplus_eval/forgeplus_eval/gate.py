"""``python -m forgeplus_eval.gate``: seeded episodes in one process, a JSON report.

    .venv/bin/python -m forgeplus_eval.gate --task gear --gripper franka_hand \\
        --object-class abs_gear --episodes 64 --flow pinned --json results/gate.json

The policy is ``--policy learned`` (the default: the registered checkpoint of the task x
gripper, :mod:`forgeplus_control.checkpoints`), ``--policy expert`` (the training-only
scripted expert: every report says so in its config) or a learned-policy checkpoint
(``--policy path.pt``, written by :mod:`forgeplus_train.train_bc`); the report names
the checkpoint and its sha256. Breakage is judged after each
episode by forgeplus_eval from a per-episode F_break draw the loop never sees. The
report is rewritten after every episode, so an interrupted run keeps what it finished.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from forgeplus_sim import DISTURBANCES, FLOWS, GRIPPERS, TASKS, ForgeplusError, World, default_config

from forgeplus_control.budgets import default_budget_n
from forgeplus_control.clamp import GLOBAL_CAP_N
from forgeplus_control.episode import EpisodeSettings, RecoveryHook, episode_default, fixed_decision, run_episode
from forgeplus_control.policy import POLICY_CHOICES, load_skill
from forgeplus_control.primitives import MENU
from forgeplus_llm.backends import BACKENDS, make_backend
from forgeplus_llm.baselines import IN_PROCESS_RECOVERIES, SELECTOR_BASELINES, make_baseline
from forgeplus_llm.hook import selector_hook
from forgeplus_llm.recovery import RecoverySelector

from .errors import EvalError, option_errors
from .judge import judge_episode
from .provenance import code_version, machine

__all__ = ["GateRequest", "main", "parse_request", "release_totals", "run_gate"]


class GateRequest(BaseModel):
    """What a gate runs (the command line fills it; a script builds it). Counts, seeds, the
    budget and the fixed choices are checked when it is made; the other names (recovery,
    disturbance, class, policy) when the gate starts, against the task."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)

    policy: str = "learned"
    task: Literal[TASKS] = "gear"  # type: ignore[valid-type]
    gripper: Literal[GRIPPERS] = "franka_hand"  # type: ignore[valid-type]
    object_class: str | None = None  # the task's fragile class
    episodes: int = Field(default=8, ge=1)
    seed: int = Field(default=0, ge=0)  # episode i has seed + i
    f_max: float | None = Field(default=None, gt=0.0, le=GLOBAL_CAP_N)  # None: the class budget [N]
    disturbance: str = "none"
    recovery: str = "none"
    base_url: str | None = None
    model: str | None = None
    flow: Literal[FLOWS] = "pinned"  # type: ignore[valid-type]
    k_max: int = Field(default=episode_default("k_max"), ge=0)
    step_cap_s: float = Field(default=episode_default("step_cap_s"), gt=0.0)
    kill_switch: float | None = Field(default=None, gt=0.0)  # None: off
    json_path: Path | None = Field(default=None, alias="json")  # the report, rewritten after every episode

    def record(self) -> dict[str, Any]:
        """The request as the report's config (the command line's names)."""
        return {k: (str(v) if isinstance(v, Path) else v) for k, v in self.model_dump(by_alias=True).items()}


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m forgeplus_eval.gate", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", default="learned", help=POLICY_CHOICES)
    p.add_argument("--task", choices=TASKS, default="gear")
    p.add_argument("--gripper", choices=GRIPPERS, default="franka_hand")
    p.add_argument("--object-class", default=None, help="default: the task's fragile class")
    p.add_argument("--episodes", type=int, default=8)
    p.add_argument("--seed", type=int, default=0, help="first episode seed; episode i uses seed + i")
    p.add_argument("--f-max", type=float, default=None, help="budget [N]; default: the class's budget")
    p.add_argument("--disturbance", default="none",
                   help="; ".join(f"{task}: {', '.join(names)}" for task, names in DISTURBANCES.items())
                        + " (slip: the physical 5 mm displacement; slip_tilt: the slip with a hand-set 7.5-9.5 deg "
                          "tilt, a labelled option)")
    p.add_argument("--recovery", default="none",
                   help=f"none; a fixed menu action ({', '.join(MENU)}); a slow-layer backend "
                        f"({', '.join(BACKENDS)}); or a baseline ({', '.join(SELECTOR_BASELINES)})")
    p.add_argument("--base-url", default=None, help="openai/ollama backends: server URL (or FORGEPLUS_LLM_BASE_URL)")
    p.add_argument("--model", default=None, help="openai/ollama backends: model name (or FORGEPLUS_LLM_MODEL)")
    p.add_argument("--flow", choices=FLOWS, default="pinned")
    p.add_argument("--k-max", type=int, default=episode_default("k_max"))
    p.add_argument("--step-cap-s", type=float, default=episode_default("step_cap_s"), help="simulated seconds after staging")
    p.add_argument("--kill-switch", type=float, default=None, metavar="FRACTION",
                   help="back off when contact passes FRACTION x F_max (off when not given)")
    p.add_argument("--json", type=Path, default=None, help="write the report here")
    return p


def parse_request(argv: list[str] | None = None) -> GateRequest:
    """The gate's command line as a request; an invalid value is an EvalError naming the option."""
    args = vars(_parser().parse_args(argv))
    try:
        return GateRequest(**args)
    except ValidationError as err:
        raise option_errors(err) from err


def _recovery_hook(args: GateRequest, task: str, seed: int, selector: object | None) -> RecoveryHook | None:
    """The episode's decision hook for ``--recovery`` (a new one per episode: seeded)."""
    if args.recovery == "none":
        return None
    if args.recovery in MENU:
        return fixed_decision(args.recovery)
    chosen = make_baseline(args.recovery, seed) if args.recovery in SELECTOR_BASELINES else selector
    return selector_hook(chosen, task, args.k_max)  # type: ignore[arg-type]


def _llm_selector(args: GateRequest) -> object | None:
    """One selector (one backend client) for the whole gate, if ``--recovery`` names a backend."""
    if args.recovery not in BACKENDS:
        return None
    options = {k: v for k, v in (("base_url", args.base_url), ("model", args.model)) if v is not None}
    return RecoverySelector(make_backend(args.recovery, **options))


def _totals(records: list[dict[str, Any]], wall_s: float, ticks: int) -> dict[str, object]:
    peaks = np.array([float(r["peak_contact_n"]) for r in records]) if records else np.zeros(1)
    return {
        "episodes": len(records),
        "success": sum(bool(r["success"]) for r in records),  # the task done and the part not broken
        "seated": sum(bool(r["seated"]) for r in records),  # in the seat at the end, broken or not
        "breaks": sum(bool(r["broken"]) for r in records),
        "timeouts": sum(bool(r["timed_out"]) for r in records),
        "over_budget": sum(bool(r["over_budget"]) for r in records),
        "attempts_mean": float(np.mean([int(r["attempts"]) for r in records])) if records else 0.0,
        "peak_contact_n": {"mean": float(peaks.mean()), "p95": float(np.percentile(peaks, 95)), "max": float(peaks.max())},
        "overshoot_n_max": max((float(r["overshoot_n"]) for r in records), default=0.0),
        **release_totals(records),
        "wall_s": wall_s,
        "ticks_per_s": ticks / wall_s if wall_s > 0 else 0.0,
    }


def release_totals(records: list[dict[str, Any]]) -> dict[str, object]:
    """How the skill's releases went over episode ``records`` (:class:`EpisodeResult`
    fields): how many fired, how many were bad, and the contact force when they fired [N]."""
    released = [r for r in records if r.get("release_tick") is not None]
    forces = np.array([float(r["release_contact_n"]) for r in released])
    return {
        "releases": int(forces.size),
        "bad_releases": sum(bool(r.get("bad_release")) for r in records),
        # the two ways a release is bad: it opened before the seat; the part did not stand seated after
        "early_releases": sum(not r["seated_at_release"] for r in released),
        "releases_not_seated_after": sum(not r["seated"] for r in released),
        "release_contact_n": ({"mean": float(forces.mean()), "p95": float(np.percentile(forces, 95)),
                               "max": float(forces.max())} if forces.size else None),
    }


def run_gate(args: GateRequest, progress: bool = True) -> dict[str, object]:
    """Run the gate ``args`` asks for; returns (and writes) the report."""
    skill, note = load_skill(str(args.policy), args.task, args.gripper)
    if args.recovery not in IN_PROCESS_RECOVERIES:
        raise EvalError(f"unknown recovery {args.recovery!r}; valid: {', '.join(IN_PROCESS_RECOVERIES)}")
    if args.disturbance not in DISTURBANCES[args.task]:
        raise EvalError(f"disturbance {args.disturbance!r} is not one of {', '.join(DISTURBANCES[args.task])} for {args.task}")
    cfg = default_config(args.task, args.gripper, args.object_class, flow=args.flow, disturbance=args.disturbance)
    f_max = args.f_max if args.f_max is not None else default_budget_n(cfg.object_class)
    world = World(cfg)
    selector = _llm_selector(args)
    kill = {} if args.kill_switch is None else {"kill_switch_fraction": args.kill_switch}
    settings = EpisodeSettings(k_max=args.k_max, step_cap_s=args.step_cap_s, **kill,
                               allow_force_escalation=args.recovery == "press_harder")
    config = args.record()
    config.update({"object_class": cfg.object_class, "f_max_n": f_max, "code_version": code_version(),
                   "machine": machine(), "policy_note": note})
    records: list[dict[str, Any]] = []
    report: dict[str, object] = {"config": config, "episodes": records, "totals": {}}
    t0, ticks = time.perf_counter(), 0
    for i in range(args.episodes):
        seed = args.seed + i
        hook = _recovery_hook(args, cfg.task, seed, selector)
        result = run_episode(world, seed, f_max, hook, settings, skill=skill)
        verdict = judge_episode(cfg.object_class, seed, result.peak_contact_n, f_max)
        rec = asdict(result)
        rec.update({"success": result.completed and not verdict.broken, "broken": verdict.broken,
                    "f_break_n": verdict.f_break_n, "over_budget": verdict.over_budget})
        del rec["phase_log"]
        rec["phases"] = [list(p) for p in result.phase_log]
        records.append(rec)
        ticks += result.ticks
        report["totals"] = _totals(records, time.perf_counter() - t0, ticks)
        if progress:
            print(f"[{i + 1}/{args.episodes}] seed {seed}: {'SUCCESS' if rec['success'] else 'fail'}"
                  f"{' seated' if result.seated else ''}{' BROKEN' if verdict.broken else ''}"
                  f"{' timeout' if result.timed_out else ''}"
                  f"{' BAD-RELEASE' if result.bad_release else ''} "
                  f"attempts {result.attempts} peak {result.peak_contact_n:.1f} N "
                  f"decisions {[d['action'] for d in result.decisions]}", file=sys.stderr, flush=True)
        if args.json_path is not None:
            args.json_path.parent.mkdir(parents=True, exist_ok=True)
            args.json_path.write_text(json.dumps(report, indent=1))
    return report


def main(argv: list[str] | None = None) -> int:
    try:
        report = run_gate(parse_request(argv))
    except ForgeplusError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(json.dumps(report["totals"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
