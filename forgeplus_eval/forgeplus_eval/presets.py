"""The paper's experiments as presets of ``sweep`` (``--preset NAME --scale SCALE``).

A preset is a list of groups; each group is one sweep (its cells, its protocol) into
``--out/<group>/``, run on whichever runner the sweep was given, so each group's results,
``--resume`` and bags are a sweep's like any other. ``--out/preset.json`` lists the groups
with their protocol, the command each ran, its exit code and wall time, rewritten as each
group finishes. Groups marked ``local model`` run the supervisor's ``openai`` backend
against the local ``llama-server`` (:mod:`forgeplus_llm.local_server`, started on
127.0.0.1 for the preset and stopped after), a labelled row of its own beside the
deterministic ``reasoned`` backend. Every group sets its budget through the budget setter
(``--budget supervisor``) unless it measures the budget baselines.

Scales: ``smoke`` (an episode or two per cell, to see that everything runs), ``standard``
(``sweep --preset all`` in under an hour on a 2-core machine) and ``full`` (the paper's
counts: 256 per pinned gear gate, 64 per table-pick and bottle gate, ~200 per budget cell,
25 per recovery cell). Seeds start at 7200 by default: no training run used them
(training seeds start at 100000, ``forgeplus_train``).
"""
from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from forgeplus_llm.baselines import SELECTORS
from forgeplus_sim.config import GRIPPERS

from .errors import EvalError
from .files import write_atomic
from .sweep_request import LIST_OPTIONS, SweepRequest

__all__ = ["PRESETS", "SCALES", "Group", "RECOVERY_STEP_CAP_S", "LOCAL_MODEL", "describe", "run_preset"]

SCALES = ("smoke", "standard", "full")
LOCAL_MODEL = "smollm2-135m-local"  # the label of the local model's rows (--model of the openai backend)
# The local model (SmolLM2-135M on llama-server, 2 CPU threads) took 3-70 s per recovery decision and
# 17 s per budget on this 2-core machine, depending on what else ran (forgeplus_llm.ask and a sweep
# episode, this session): past the graph's 10 s decision timeout, every decision was the timeout's safe
# default, a row of timeouts rather than of the model's judgement. Its rows wait longer (the lockstep
# sim waits for the decision, so the physics is the same).
LOCAL_DECISION_TIMEOUT_S = 150.0
LOCAL_LLM_TIMEOUT_S = 120.0

# The recovery sweep's step cap [s of simulated time after staging] must fit about three
# regrasp cycles (the paper's table 4 protocol: 1600 steps on the 2F-140, 700 on the Franka,
# for its own cycle lengths). Measured here on slip_tilt episodes with the learned default
# skill (sweep --recovery regrasp --disturbance slip_tilt, seeds 0-1): the hover is detected
# 454-707 ticks after the hand-off, and the scripted regrasp takes 1230 ticks (Franka hand)
# and 1254-1257 (2F-140) at 120 Hz, so one cycle (detect + regrasp) is ~1.7-1.9 k ticks,
# 14-16 s, on both grippers: three cycles and the final descent fit in 50 s on both.
RECOVERY_STEP_CAP_S = {"franka_hand": 50.0, "robotiq_2f140": 50.0}


@dataclass(frozen=True)
class Group:
    """One sweep of a preset: its cells as sweep options, and its episodes per cell at each scale."""

    name: str
    title: str
    paper: str  # what of the paper it measures
    options: dict[str, list[str]]  # sweep options of its cells (option name without "--" -> values)
    episodes: tuple[int, int, int]  # per cell at smoke, standard, full
    local_model: bool = False
    kind: str = "sweep"  # "sweep", or "identity" (the identity-robustness table: no episodes)
    notes: tuple[str, ...] = field(default_factory=tuple)

    def count(self, scale: str) -> int:
        return self.episodes[SCALES.index(scale)]

    def request(self, scale: str, passed: dict[str, Any], out: Path, base_url: str | None = None,
                resume: bool = False) -> SweepRequest:
        """This group's sweep at ``scale`` into ``out``: its cells, the options every group takes
        from the command line (``passed``), and for a local-model group its server at ``base_url``."""
        cells = {key.replace("-", "_"): values if key.replace("-", "_") in LIST_OPTIONS else values[0]
                 for key, values in self.options.items()}
        local = ({"backend": "openai", "base_url": base_url, "model": LOCAL_MODEL,
                  "decision_timeout_s": LOCAL_DECISION_TIMEOUT_S, "llm_timeout_s": LOCAL_LLM_TIMEOUT_S}
                 if self.local_model else {})
        return SweepRequest(**{**passed, **cells, "episodes": self.count(scale), "out": out, **local,
                               **({"resume": True} if resume else {})})

    def n_cells(self) -> int:
        n = 1
        for key in ("budget", "recovery", "gripper", "object-class", "disturbance"):
            n *= len(self.options.get(key, [""]))
        return n


def _gate(name: str, title: str, task: str, classes: list[str], flow: str, episodes: tuple[int, int, int]) -> Group:
    return Group(name, title, "section 5.2, the clean-gates table (tab:gates)",
                 {"task": [task], "gripper": list(GRIPPERS), "object-class": classes, "flow": [flow],
                  "disturbance": ["none"], "recovery": ["none"], "budget": ["supervisor"]}, episodes,
                 notes=("recovery none: the skill alone, as the paper's gates",))


def _recovery(gripper: str, local: bool) -> Group:
    short = "franka" if gripper == "franka_hand" else "2f140"
    return Group(f"recovery-{short}{'-local' if local else ''}",
                 f"slip recovery on the {gripper}" + (" (the local model as the supervisor)" if local else ""),
                 "section 5.4, the recovery table (tab:sweep) and its figure (fig:sweep)",
                 {"task": ["gear"], "gripper": [gripper], "object-class": ["abs_gear"], "disturbance": ["slip_tilt"],
                  "recovery": ["supervisor"] if local else list(SELECTORS), "budget": ["supervisor"],
                  "step-cap-s": [f"{RECOVERY_STEP_CAP_S[gripper]:g}"]}, (1, 8, 25) if local else (1, 25, 25),
                 local_model=local,
                 notes=(*(("the local model's rows: 8 episodes at the standard scale, since a decision takes 3-70 s; "
                          f"decision timeout {LOCAL_DECISION_TIMEOUT_S:g} s",) if local else ()),
                        "slip_tilt: the 5 mm slip with a hand-set 7.5-9.5 deg tilt; the tilt does not emerge from "
                        "MuJoCo's pads (docs/findings-skill.md section 1), so this is a labelled, drawn tilt",
                        f"step cap {RECOVERY_STEP_CAP_S[gripper]:g} s: about three regrasp cycles (presets.py)"))


_BUDGET_OPTIONS = {"task": ["gear"], "gripper": ["franka_hand"], "object-class": ["abs_gear"],
                   "disturbance": ["none"], "recovery": ["none"]}
_CLEAN = (
    _gate("clean-gear-pinned", "gear gates, pinned staging", "gear", ["abs_gear", "steel_gear"], "pinned",
          (2, 24, 256)),
    _gate("clean-gear-table", "gear gates, table pick", "gear", ["abs_gear", "steel_gear"], "table_pick", (1, 8, 64)),
    _gate("clean-bottle", "bottle gates", "bottle", ["glass_bottle", "robust_bottle"], "pinned", (1, 8, 64)),
)
_BUDGET = (
    Group("budget", "budget setter against the baselines", "section 5.3, the budget table (tab:budget)",
          {**_BUDGET_OPTIONS, "budget": ["supervisor", "oracle", "fixed", "no_ceiling"]}, (2, 25, 200),
          notes=("recovery none: the budget alone decides",)),
    Group("budget-local", "the budget setter on the local model", "section 5.3, the budget table (tab:budget): a row of its own",
          {**_BUDGET_OPTIONS, "budget": ["supervisor"]}, (1, 25, 200), local_model=True),
)
_RECOVERY = (
    _recovery("franka_hand", False), _recovery("robotiq_2f140", False),
    _recovery("franka_hand", True), _recovery("robotiq_2f140", True),
    Group("recovery-physical-slip", "the physical 5 mm slip, as MuJoCo leaves it", "section 5.4's disturbance",
          {"task": ["gear"], "gripper": list(GRIPPERS), "object-class": ["abs_gear"], "disturbance": ["slip"],
           "recovery": ["supervisor", "none"], "budget": ["supervisor"]}, (1, 10, 25),
          notes=("the slip as physics leaves it: a displacement with no tilt (docs/findings-skill.md section 1)",)),
)
_BOTTLE = (
    Group("bottle-recovery", "rim wedge recovery, both classes", "section 5.1 (the rim-wedge recovery episodes)",
          {"task": ["bottle"], "gripper": list(GRIPPERS), "object-class": ["glass_bottle", "robust_bottle"],
           "disturbance": ["aim_error"], "recovery": ["supervisor", "none"], "budget": ["supervisor"]}, (1, 8, 25)),
)
# The recovery suite (issue 25): faults a selector must tell apart, every family drawn per seed
# (forgeplus_sim.faults; the drawn magnitudes are in every record's control.fault), on both
# grippers and both classes, each selector on the same seeds (pairs), so that one table shows
# which selector tells them apart; `sweep --oracle` then finds what would have worked.
SUITE_GEAR = ("tilt", "grasp_offset", "aim_error", "stall", "slip")
SUITE_BOTTLE = ("rim_wedge", "bottle_tilt")


def _suite(task: str, local: bool) -> Group:
    gear = task == "gear"
    classes = (["abs_gear", "steel_gear"] if gear else ["glass_bottle", "robust_bottle"])[: 1 if local else 2]
    options = {"task": [task], "gripper": list(GRIPPERS), "object-class": classes,
               "disturbance": list(SUITE_GEAR if gear else SUITE_BOTTLE),
               "recovery": ["supervisor"] if local else list(SELECTORS), "budget": ["supervisor"]}
    if gear:
        options["step-cap-s"] = [f"{RECOVERY_STEP_CAP_S['franka_hand']:g}"]
    return Group(f"suite-{task}{'-local' if local else ''}",
                 f"the recovery suite, {task}" + (" (the local model as the supervisor, the fragile class)" if local else ""),
                 "section 5.4's claim: a force signature tells failures apart (issue 25's fault suite)",
                 options, (1, 2, 6) if local else (1, 4, 12), local_model=local,
                 notes=("faults: " + ", ".join(SUITE_GEAR if gear else SUITE_BOTTLE) + " (forgeplus_sim.faults); tilt and "
                        "bottle_tilt are hand-set (labelled), the others physical",
                        *((f"step cap {RECOVERY_STEP_CAP_S['franka_hand']:g} s: about three regrasp cycles",) if gear else ()),
                        *(("the local model's rows: fewer episodes, since a decision takes 3-70 s",) if local else ())))


_SUITE = (_suite("gear", False), _suite("bottle", False), _suite("gear", True), _suite("bottle", True))

# The step budget in regrasp cycles (issue 25). The cycle measured here with the paced regrasp
# (docs/findings-recovery.md section 2b: benchmarks/probes/probe_regrasp_cycle.py, slip_tilt, seeds
# 920000-920011): detection 3.6-3.9 s + regrasp 9.66 s (Franka hand) / 9.42 s (2F-140) = 13.3 s on
# both, then 2.6-2.9 s of skill to the seat. A cap of n cycles: n x 13.3 s + 3 s, the same on both
# grippers (the paper sized its cap to about three of its own cycles of ~450 steps).
CYCLE_S, SEAT_S = 13.3, 3.0
STEP_CAPS_S = {n: n * CYCLE_S + SEAT_S for n in (1, 2, 3)}


def _cap_group(cycles: int) -> Group:
    cap = STEP_CAPS_S[cycles]
    return Group(f"cap-{cycles}-cycle{'s' if cycles > 1 else ''}", f"the tilt at a step cap of {cycles} regrasp "
                 f"cycle{'s' if cycles > 1 else ''} ({cap:g} s)", "section 5.4's step budget (table 4's protocol)",
                 {"task": ["gear"], "gripper": list(GRIPPERS), "object-class": ["abs_gear"], "disturbance": ["tilt"],
                  "recovery": list(SELECTORS), "budget": ["supervisor"], "step-cap-s": [f"{cap:g}"]}, (1, 6, 25),
                 notes=(f"step cap {cap:g} s = {cycles} x {CYCLE_S:g} s (a measured regrasp cycle) + {SEAT_S:g} s "
                        "(the skill from the hand-off to the seat)",))


_CAPS = tuple(_cap_group(n) for n in (1, 2, 3))
_IDENTITY = (
    Group("identity", "identity robustness of the budget setter", "section 6 (limitations: LLM scope)", {},
          (0, 0, 0), local_model=True, kind="identity",
          notes=("paraphrased, misleading, adversarial and unseen identities (forgeplus_eval/data/identities.yaml) "
                 "asked of reasoned and the local model",)),
)
PRESETS: dict[str, tuple[Group, ...]] = {
    "clean": _CLEAN, "budget": _BUDGET, "recovery": _RECOVERY, "bottle": _BOTTLE, "identity": _IDENTITY,
    "all": (*_CLEAN, *_BUDGET, *_RECOVERY, *_BOTTLE, *_IDENTITY),
    "recovery-suite": _SUITE,  # not in "all": issue 25's benchmark, run beside the paper's experiments
    "step-caps": _CAPS,  # not in "all": the tilt at caps of one, two and three regrasp cycles
}


def describe() -> str:
    """Every preset's groups, cells, counts and protocol (the sweep's --help epilog)."""
    lines = ["presets (--preset NAME; episodes per cell at --scale smoke / standard / full):"]
    for name, groups in PRESETS.items():
        if name == "all":
            lines.append(f"  all: every group of the presets above ({sum(1 for _ in groups)} groups); those below run "
                         "on their own")
            continue
        lines.append(f"  {name}:")
        for g in groups:
            cells = ", ".join(f"{k} {' '.join(v)}" for k, v in g.options.items())
            counts = "no episodes" if g.kind != "sweep" else "/".join(map(str, g.episodes))
            lines.append(f"    {g.name} ({counts}{'; local model' if g.local_model else ''}): {g.title}; "
                         f"{g.paper}" + (f"; {cells}" if cells else ""))
    return "\n".join(lines)


def groups_of(preset: str) -> tuple[Group, ...]:
    if preset not in PRESETS:
        raise EvalError(f"unknown preset {preset!r}; valid: {', '.join(PRESETS)}")
    return PRESETS[preset]


@contextmanager
def _local_model(needed: bool) -> Iterator[str | None]:
    """The local llama-server's base URL for the preset's local-model groups (None if none)."""
    if not needed:
        yield None
        return
    from forgeplus_llm.local_server import LocalServer

    with LocalServer() as server:  # installs llama-server and the model first if needed
        print(f"preset: local model server at {server.base_url} ({server.model.name})", file=sys.stderr, flush=True)
        yield server.base_url


SweepMain = Callable[[SweepRequest], int]
IdentityRun = Callable[[Path, str | None], dict[str, Any]]


def run_preset(preset: str, scale: str, out: Path, passed: dict[str, Any], resume: bool, sweep: SweepMain,
               identity: IdentityRun) -> int:
    """Run every group of ``preset`` at ``scale`` into ``out/<group>/``; 1 if any group failed.

    ``passed``: the sweep options every group shares (how it runs, the policy, seeds: fields of
    :class:`.sweep_request.SweepRequest`); ``sweep`` runs one group's request, ``identity`` the
    identity table."""
    groups = groups_of(preset)
    if scale not in SCALES:
        raise EvalError(f"unknown scale {scale!r}; valid: {', '.join(SCALES)}")
    out.mkdir(parents=True, exist_ok=True)
    state = _PresetState(out, preset, scale, groups, resume)
    with _local_model(any(g.local_model for g in groups)) as base_url:
        for i, g in enumerate(groups, 1):
            print(f"preset {preset} [{i}/{len(groups)}] {g.name}: {g.title}", file=sys.stderr, flush=True)
            t0 = time.perf_counter()
            if g.kind == "identity":
                identity(out / g.name, base_url)
                rc, argv = 0, ["identity_robustness", "--backend", "reasoned", "--local-model"]
            else:
                request = g.request(scale, passed, out / g.name, base_url,
                                    resume=resume and (out / g.name / "sweep.json").exists())
                argv = request.command()
                rc = sweep(request)
            state.finished(g, argv, rc, time.perf_counter() - t0)
    failed = [name for name, entry in state.groups.items() if entry.get("rc")]
    print(f"preset {preset} at scale {scale}: {len(groups)} group(s) in {state.wall_s():.0f} s"
          f"{'; FAILED: ' + ', '.join(failed) if failed else ''}; results in {out}/<group>/, the list in "
          f"{out}/preset.json", file=sys.stderr)
    return 1 if failed else 0


class _PresetState:
    """``preset.json``: the groups, their protocol, and each one's command, exit code and wall time."""

    def __init__(self, out: Path, preset: str, scale: str, groups: tuple[Group, ...], resume: bool) -> None:
        self.path = out / "preset.json"
        before: dict[str, Any] = json.loads(self.path.read_text()) if resume and self.path.exists() else {}
        if before and (before.get("preset"), before.get("scale")) != (preset, scale):
            raise EvalError(f"--resume with another preset in {out}: it holds {before.get('preset')} at scale "
                            f"{before.get('scale')}")
        self.t0 = time.perf_counter()
        self.before_s = float(before.get("wall_s", 0.0))
        self.preset, self.scale = preset, scale
        was = before.get("groups", {})
        self.groups: dict[str, dict[str, Any]] = {
            g.name: {"title": g.title, "paper": g.paper, "kind": g.kind, "local_model": g.local_model,
                     "cells": g.n_cells() if g.kind == "sweep" else 0, "episodes_per_cell": g.count(scale),
                     "options": g.options, "notes": list(g.notes),
                     **{k: was[g.name][k] for k in ("runs", "rc") if k in was.get(g.name, {})}}
            for g in groups}
        self.write()

    def wall_s(self) -> float:
        return self.before_s + time.perf_counter() - self.t0

    def finished(self, g: Group, argv: list[str], rc: int, wall_s: float) -> None:
        runs = [*self.groups[g.name].get("runs", []), {"argv": argv, "rc": rc, "wall_s": round(wall_s, 1)}]
        self.groups[g.name].update(runs=runs, rc=rc)
        self.write()

    def write(self) -> None:
        doc = {"preset": self.preset, "scale": self.scale, "wall_s": round(self.wall_s(), 1),
               "recovery_step_cap_s": RECOVERY_STEP_CAP_S, "groups": self.groups}
        write_atomic(self.path, json.dumps(doc, indent=1))
