"""The episode state machine: staging, skill, detect, await a decision, primitive, resume.

Up to ``k_max`` recovery attempts within a step cap given in seconds of simulated time.
Every control tick is labelled with its phase (``learned``/``scripted``/``expert``) and
the attempt number. The decision hook is a plain callable (the slow layer fills it);
whatever it returns, F_max stays the clamp's, fixed for the episode, unless the episode
allows force escalation (the labelled press_harder baseline alone), which builds a new
clamp at the escalated ceiling for the next attempt.

An episode can be copied where its selector is asked (``at_decision``: a
:class:`DecisionPoint`, whose :meth:`~DecisionPoint.branch` runs on from an exact copy of
everything the episode holds): the oracle's branches (``forgeplus_eval.oracle``).

Its length (about 450 lines) is the episode and the records it exchanges with the slow
layer and the nodes (the decision request and answer, the per-tick command, the result);
the run itself is in phases (:class:`_Run`).
"""
from __future__ import annotations

import copy
import enum
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import mujoco
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from forgeplus_sim.config import CLOCKS
from forgeplus_sim.outcome import task_outcome
from forgeplus_sim.staging import stage
from forgeplus_sim.world import Observation, World

from .clamp import GLOBAL_CAP_N, ForceClamp
from .detector import Failure, FailureDetector, RawWindow, WindowStats
from .errors import ControlError
from .expert import ScriptedExpert
from .impedance import ImpedanceController
from .policy import Skill, SkillFactory
from .primitives import SAFE_ACTION, PrimitiveContext, check_action, run_primitive

__all__ = [
    "Phase",
    "DecisionRequest",
    "RecoveryDecision",
    "RecoveryHook",
    "PendingDecision",
    "EpisodeSettings",
    "episode_default",
    "EpisodeResult",
    "TickCommand",
    "run_episode",
    "fixed_decision",
    "DecisionPoint",
    "Branch",
]


class Phase(enum.Enum):
    STAGING = "staging"
    SKILL = "skill"
    AWAIT_DECISION = "await_decision"
    PRIMITIVE = "primitive"
    DONE = "done"


@dataclass(frozen=True)
class DecisionRequest:
    """What the recovery selector is told: never F_break, only force-grounded facts."""

    failure: str  # "jam" or "hover"
    attempt: int  # 1-based number of the attempt being decided
    f_max_n: float  # read-only echo of the ceiling
    window: WindowStats
    raw: RawWindow  # the raw history the window was judged on (the encoder's input)
    previous: tuple[tuple[str, str], ...] = ()  # (failure, action) of the earlier attempts


@dataclass(frozen=True)
class RecoveryDecision:
    action: str
    params: dict[str, float] = field(default_factory=dict)
    source: str = "hook"
    # A higher ceiling for the next attempt: honoured only when the episode allows
    # escalation (the press_harder baseline cell); ignored and recorded otherwise.
    escalate_f_max_n: float | None = None
    record: dict[str, object] = field(default_factory=dict)  # what the slow layer said


class PendingDecision(Protocol):
    """A decision asked of a slow layer in another process: ``poll`` returns it once it
    has arrived (and may spin the caller's middleware meanwhile), else None."""

    def poll(self) -> RecoveryDecision | None: ...


RecoveryHook = Callable[[DecisionRequest], "RecoveryDecision | PendingDecision"]


def fixed_decision(action: str) -> RecoveryHook:
    """A hook that always answers ``action`` (for tests and baselines)."""
    check_action(action)

    def hook(request: DecisionRequest) -> RecoveryDecision:
        del request
        return RecoveryDecision(action, {}, source=f"fixed:{action}")

    return hook


class EpisodeSettings(BaseModel):
    """How an episode runs: the one declaration of these settings and their defaults (the
    control node's parameters, a graph's configuration and the sweep's and gate's options all
    take them from here). Checked when made; an error names the field and the valid values."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    k_max: int = Field(default=5, ge=0)  # recovery attempts
    step_cap_s: float = Field(default=30.0, gt=0.0)  # simulated seconds after staging
    kill_switch_fraction: float = Field(default=0.0, ge=0.0)  # 0: off; else back off when contact > fraction * F_max
    allow_force_escalation: bool = False  # the press_harder baseline only: F_max may grow
    # A pending decision (another process) waits at most this long [s of wall time].
    decision_timeout_s: float = Field(default=10.0, gt=0.0)
    # "lockstep": the clock stops while a decision is pending (episodes stay deterministic);
    # "realtime": the arm holds under the clamp, one tick after another, meanwhile.
    clock: Literal[CLOCKS] = "lockstep"  # type: ignore[valid-type]


def episode_default(name: str) -> Any:
    """The default of one of :class:`EpisodeSettings`' fields (for the options that offer it)."""
    return EpisodeSettings.model_fields[name].default


@dataclass
class EpisodeResult:
    """One episode as the loop saw it (no F_break here: that is the evaluator's)."""

    seed: int
    seated: bool  # the part in its seat at the end (the strict true seat, forgeplus_sim.outcome)
    # the task's criterion at the end, broken or not (gear: seated; bottle: seated, released, the hand
    # clear): the loop cannot tell a break, only the evaluator, whose success is completed and not broken
    completed: bool
    timed_out: bool
    aborted: bool
    attempts: int
    peak_contact_n: float  # over the whole episode, staging included
    peak_command_n: float
    overshoot_n: float
    final_tilt_deg: float
    decisions: list[dict[str, object]]
    detections: list[dict[str, object]]  # every failure flagged: tick, kind, peak contact until then
    ticks: int  # after staging
    staging_ticks: int
    phase_log: list[tuple[int, str, int]]  # (first tick, phase label, attempt), run-length
    saturations: int
    kill_switch_ticks: int
    # The skill's release (the first tick its action opened the gripper; primitives' own
    # openings are not it): when, the part's contact force then [N], whether the part had
    # geometrically reached its seat then (TaskOutcome.reached_seat: upright, on target, not
    # above the seat tolerance), and ``bad_release``: it opened before the seat, or the part
    # did not stand seated after it (fallen, tilted, lifted with the gripper).
    release_tick: int | None = None
    release_contact_n: float | None = None
    seated_at_release: bool | None = None
    release_height_m: float | None = None  # the part's height over its seat then (truth)
    bad_release: bool = False
    # the disturbance the episode was staged with and what was drawn of it (forgeplus_sim's
    # StagingResult.fault: {"family": ..., magnitudes}); truth the evaluator and the oracle read,
    # never shown to the skill or the selector
    fault: dict[str, object] = field(default_factory=dict)


@dataclass(frozen=True)
class TickCommand:
    """What one tick commanded (forces [N] in the world frame; zero on the joint drives)."""

    tick: int  # of the episode, from 1
    joint_torque_nm: tuple[float, ...]
    grip_closed: bool
    force_asked_n: tuple[float, ...]  # (3,) by the impedance law, before the clamp
    force_applied_n: tuple[float, ...]  # (3,) after it
    f_max_n: float
    saturated: bool
    phase: str  # the tick's label (staging, expert, await_decision, scripted)
    attempt: int


class _TickLog:
    """Counts every tick of the world and keeps the episode's peak contact; tells
    ``on_tick`` what each tick commanded."""

    def __init__(self, f_max_n: float, on_tick: Callable[[TickCommand], None] | None = None) -> None:
        self.f_max_n = f_max_n
        self.ticks = 0
        self.peak_contact_n = 0.0
        self.label = "staging"
        self.attempt = 0
        self.log: list[tuple[int, str, int]] = []
        self.on_tick = on_tick
        self.ctrl: ImpedanceController | None = None
        self._law_ticks = 0

    def __call__(self, world: World) -> None:
        self.ticks += 1
        self.peak_contact_n = max(self.peak_contact_n, world.last_contact.peak_env_normal_n)
        if not self.log or self.log[-1][1:] != (self.label, self.attempt):
            self.log.append((self.ticks, self.label, self.attempt))
        if self.on_tick is not None:
            self.on_tick(self._command(world))

    def _command(self, world: World) -> TickCommand:
        ctrl = self.ctrl
        law = ctrl is not None and ctrl.law_ticks != self._law_ticks  # else the joint drives ran it
        zero = (0.0, 0.0, 0.0)
        asked: tuple[float, ...] = zero
        applied: tuple[float, ...] = zero
        f_max = self.f_max_n
        if ctrl is not None:
            self._law_ticks = ctrl.law_ticks
            f_max = ctrl.clamp.f_max_n
            if law:
                asked, applied = ctrl.last_asked_n, tuple(ctrl.last_force_n.tolist())
        saturated = law and math.hypot(*applied) < math.hypot(*asked) - 1e-12
        return TickCommand(self.ticks, tuple(world.data.ctrl[world.arm_act_ids].tolist()), world.grip_closed,
                           asked, applied, f_max, saturated, self.label, self.attempt)


def run_episode(
    world: World, seed: int, f_max_n: float, hook: RecoveryHook | None, settings: EpisodeSettings | None = None,
    on_tick: Callable[[TickCommand], None] | None = None, skill: SkillFactory | None = None,
    at_decision: Callable[[DecisionPoint], None] | None = None,
) -> EpisodeResult:
    """Stage and run one episode of ``skill`` (default: the scripted expert; see
    :func:`~forgeplus_control.policy.skill_factory`) with recovery through ``hook``;
    ``on_tick`` is told every tick's command (the control node publishes it).

    ``at_decision`` is shown every decision point before ``hook`` is asked (the oracle's
    way in: :meth:`DecisionPoint.branch` copies the whole episode there); it must leave
    the episode as it found it."""
    cfg = settings if settings is not None else EpisodeSettings()
    log = _TickLog(f_max_n, on_tick)
    world.tick_observers.append(log)
    try:
        run = _Run(world, seed, f_max_n, cfg, log, skill)
        run.at_decision = at_decision
        run.loop(hook)
        return run.result()
    finally:
        world.tick_observers.remove(log)


class DecisionPoint:
    """An episode stopped where its selector is asked (``request``): :meth:`branch` gives
    an independent copy of the whole episode there (the world's full MuJoCo data, the
    controller, clamp, skill, detector, the tick log and every random stream), which
    :meth:`Branch.finish` runs to its end with a decision of its own."""

    def __init__(self, run: _Run, failure: Failure, request: DecisionRequest) -> None:
        self._run, self.failure, self.request = run, failure, request

    @property
    def seed(self) -> int:
        return self._run.seed

    def branch(self) -> Branch:
        run = self._run
        world = run.world
        # the model is never changed by an episode: shared; a tick callback (a publisher) is not copied
        memo: dict[int, object] = {id(world.model): world.model, id(run.log.on_tick): None,
                                   id(run.at_decision): None}
        copy_run = copy.deepcopy(run, memo)
        copy_run.log.on_tick = None
        copy_run.at_decision = None
        return Branch(copy_run, self.failure, copy.deepcopy(self.request, memo))


class Branch:
    """A copy of an episode at a decision point (:meth:`DecisionPoint.branch`)."""

    def __init__(self, run: _Run, failure: Failure, request: DecisionRequest) -> None:
        self.run, self.failure, self.request = run, failure, request
        self._finished = False

    def finish(self, decision: RecoveryDecision, hook: RecoveryHook | None) -> EpisodeResult:
        """Answer the decision point with ``decision`` and run on to the episode's end, later
        decision points answered by ``hook`` (once: a branch is used up)."""
        if self._finished:
            raise ControlError("a branch runs once; take another branch of the decision point")
        self._finished = True
        run = self.run
        if run.apply(self.failure, self.request, decision):
            run.aborted = True
        else:
            run.loop(hook)
        run.log.label = "done"
        return run.result()


class _Run:
    """One episode's state between its phases: staged, the skill's ticks, a failure's
    recovery (decision and primitive), the result."""

    def __init__(self, world: World, seed: int, f_max_n: float, cfg: EpisodeSettings, log: _TickLog,
                 skill: SkillFactory | None) -> None:
        self.world, self.seed, self.f_max_n, self.cfg, self.log = world, seed, f_max_n, cfg, log
        self.staging = stage(world, seed)
        self.clamps = [ForceClamp(f_max_n)]
        self.ctrl = ImpedanceController(world, self.clamps[0])
        log.ctrl = self.ctrl
        self.skill: Skill = (skill or ScriptedExpert)(world, self.ctrl, self.clamps[0].f_max_n)
        self.detector = FailureDetector()
        self.start = log.ticks
        self.cap = self.start + round(cfg.step_cap_s / world.config.ctrl_dt_s)
        self.attempts, self.aborted, self.kill_ticks = 0, False, 0
        self.decisions: list[dict[str, object]] = []
        self.detections: list[dict[str, object]] = []
        self.seen: list[Observation] = []  # the observation of the last tick
        self.release: tuple[int, float, bool, float] | None = None  # the skill's release: tick, force [N], seated, height [m]
        self.label = "expert" if isinstance(self.skill, ScriptedExpert) else "learned"
        self.phase = ""  # the skill's phase of the last tick
        self.at_decision: Callable[[DecisionPoint], None] | None = None

    def tick(self) -> bool:
        ctrl = self.ctrl
        self.seen[:] = [ctrl.tick()]
        ctrl.clamp.record_contact(self.world.last_contact.peak_env_normal_n)
        return self.log.ticks < self.cap

    def skill_tick(self) -> None:
        """One tick of the skill: its action under the clamp (and the kill switch, if on)."""
        world, ctrl, log = self.world, self.ctrl, self.log
        log.label, log.attempt = self.label, self.attempts
        action = self.skill.act(self.seen[0] if self.seen else None)
        f_cmd = action.f_cmd_n
        dpos = action.dpos_m
        kill = self.cfg.kill_switch_fraction
        if kill > 0.0 and world.last_contact.peak_env_normal_n > kill * ctrl.clamp.f_max_n:
            dpos = np.array([0.0, 0.0, 0.0005])  # back off, stop pressing
            f_cmd = np.zeros(3)
            self.kill_ticks += 1
        ctrl.command(dpos, action.drot_rad, f_cmd)
        if action.release and self.release is None:
            at = task_outcome(world)
            self.release = (log.ticks - self.start + 1, float(world.last_contact.peak_env_normal_n), at.reached_seat,
                            at.height_error_m)
        world.set_grip(closed=not action.release)
        self.tick()
        self.phase = action.phase

    def detect(self) -> Failure | None:
        """The failure detector on this tick's observation, if the skill's phase is watched."""
        if not self.skill.detects(self.phase):
            return None
        obs = self.seen[0]
        failure = self.detector.update(obs.ft_force_n, float(obs.part_pos_m[2] - obs.target_pos_m[2]), _grip_tilt_deg(obs))
        if failure is not None:
            self.detections.append({"tick": self.log.ticks - self.start, "failure": failure.value,
                                    "peak_contact_so_far_n": self.log.peak_contact_n})
        return failure

    def loop(self, hook: RecoveryHook | None) -> None:
        """The skill's ticks, each failure's recovery, until the cap, the skill's end or an abort."""
        log, cfg = self.log, self.cfg
        while log.ticks < self.cap and not self.skill.done:
            self.skill_tick()
            failure = self.detect()
            if failure is None:
                continue
            if hook is None or self.attempts >= cfg.k_max:
                self.detector.reset()  # no recovery left: the skill carries on until the cap
                continue
            if self.recover(failure, hook):
                self.aborted = True
                break
        log.label = "done"

    def recover(self, failure: Failure, hook: RecoveryHook) -> bool:
        """Ask ``hook`` (the arm holding under the clamp meanwhile), run the chosen primitive,
        record the decision; whether the primitive ends the episode."""
        request = self.request(failure)
        if self.at_decision is not None:
            self.at_decision(DecisionPoint(self, failure, request))
        return self.apply(failure, request, _await(hook(request), self.cfg, self.tick))

    def request(self, failure: Failure) -> DecisionRequest:
        """The next attempt's decision request (what the selector is told)."""
        world, ctrl, log, detector = self.world, self.ctrl, self.log, self.detector
        self.attempts += 1
        log.label, log.attempt = "await_decision", self.attempts
        span = detector.p.hover_window_ticks if failure is Failure.HOVER else None
        previous = tuple((str(d["failure"]), str(d["action"])) for d in self.decisions)
        return DecisionRequest(failure.value, self.attempts, ctrl.clamp.f_max_n, detector.window(span),
                               detector.raw(span, world.config.ctrl_dt_s), previous)

    def apply(self, failure: Failure, request: DecisionRequest, decision: RecoveryDecision) -> bool:
        """Run the decided primitive and record the decision; whether it ends the episode."""
        world, ctrl, log = self.world, self.ctrl, self.log
        window = request.window
        escalation = self._escalate(decision)
        self.tick()  # the arm holds under the clamp while the decision is taken
        log.label = "scripted"
        ctx = PrimitiveContext(world, ctrl, self.tick, self.skill.aim_correction_m, window.lateral_force_n,
                               self.staging.aim_error_m)
        result = run_primitive(ctx, decision.action, decision.params)
        self.decisions.append({
            "attempt": self.attempts, "failure": failure.value, "action": decision.action,
            "params": result.params, "source": decision.source, "ticks": result.ticks,
            "completed": result.completed, "peak_axial_n": window.peak_axial_n,
            "net_descent_mm": window.net_descent_m * 1000, "f_max_n": ctrl.clamp.f_max_n,
            "escalation": escalation, "slow_layer": decision.record,
        })
        self.detector.reset()
        self.skill.reset()
        return result.ends_episode

    def _escalate(self, decision: RecoveryDecision) -> float | str | None:
        """A new clamp for the next attempt, if the decision asks and the episode allows it
        (the press_harder baseline); the old one stays as it was."""
        if decision.escalate_f_max_n is None:
            return None
        if not self.cfg.allow_force_escalation:
            return "refused: this episode does not allow force escalation"
        clamp = ForceClamp(min(float(decision.escalate_f_max_n), GLOBAL_CAP_N))
        self.clamps.append(clamp)
        self.ctrl.clamp = clamp
        self.skill.f_max_n = clamp.f_max_n
        return clamp.f_max_n

    def result(self) -> EpisodeResult:
        outcome = task_outcome(self.world)
        log, release = self.log, self.release
        return EpisodeResult(
            seed=self.seed,
            seated=outcome.seated,
            completed=outcome.success,
            timed_out=(not outcome.success and not self.aborted and log.ticks >= self.cap),
            aborted=self.aborted,
            attempts=self.attempts,
            peak_contact_n=log.peak_contact_n,
            peak_command_n=max(c.stats.peak_command_n for c in self.clamps),
            overshoot_n=max(0.0, log.peak_contact_n - self.f_max_n),
            final_tilt_deg=outcome.tilt_deg if math.isfinite(outcome.tilt_deg) else 0.0,
            decisions=self.decisions,
            detections=self.detections,
            ticks=log.ticks - self.start,
            staging_ticks=self.start,
            phase_log=log.log,
            saturations=sum(c.stats.saturations for c in self.clamps),
            kill_switch_ticks=self.kill_ticks,
            release_tick=None if release is None else release[0],
            release_contact_n=None if release is None else release[1],
            seated_at_release=None if release is None else release[2],
            release_height_m=None if release is None else release[3],
            bad_release=release is not None and not (release[2] and outcome.seated),
            fault=dict(self.staging.fault),
        )


def _grip_tilt_deg(obs: Observation) -> float:
    """Observed angle between the part's axis and the tool axis [deg]."""
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, obs.ee_quat)
    tool_axis = rot.reshape(3, 3)[:, 2]
    c = abs(float(np.dot(tool_axis, obs.part_up)))
    return math.degrees(math.acos(min(1.0, c)))


def _await(answer: RecoveryDecision | PendingDecision, cfg: EpisodeSettings, tick: Callable[[], bool]) -> RecoveryDecision:
    """The decision, waiting for a pending one up to the timeout (then the safe default)."""
    if isinstance(answer, RecoveryDecision):
        return answer
    deadline = time.monotonic() + cfg.decision_timeout_s
    while True:
        decision = answer.poll()
        if decision is not None:
            return decision
        if time.monotonic() > deadline:
            return RecoveryDecision(SAFE_ACTION, {}, source="timeout",
                                    record={"fallback_reason": f"no decision within {cfg.decision_timeout_s:g} s"})
        if cfg.clock == "realtime":
            tick()  # hold under the clamp while the slow layer thinks
