"""``control_node``: the fast loop as a ROS 2 node, in lockstep with the sim node.

A thin node over :func:`~forgeplus_control.episode.run_episode`: the ``run_episode``
service (:class:`forgeplus_interfaces.srv.RunEpisode`) runs one seeded episode whose
physics is stepped by the sim node (one round trip per control tick), with the
ForceClamp and the impedance law here. Recovery decisions are asked of the supervisor
node (``select_recovery``) asynchronously: the episode waits for the answer with its
clock stopped (lockstep) up to ``decision_timeout_s``, after which the safe default is
taken. F_max is this node's: the class budget, ``f_max`` if set, never the supervisor's.

Parameters: ``task``, ``gripper``, ``object_class``, ``flow``, ``disturbance`` (as the sim
node's), ``policy`` (``learned``, the default: the registered checkpoint of the task x
gripper, :mod:`forgeplus_control.checkpoints`; ``expert``: the training-only scripted
expert; or the path of a learned-policy checkpoint, :mod:`forgeplus_control.policy`), ``recovery``
(``none``, a fixed menu action, or ``supervisor``), ``f_max`` (0: the class budget),
``k_max``, ``step_cap_s``, ``decision_timeout_s``, ``allow_force_escalation`` (the
press_harder baseline's cell alone: a decision may raise F_max), ``clock`` (``lockstep``, or ``realtime``:
the sim ticks on the wall clock, the arm holds under the clamp while a decision is
pending, and the record gets the episode's tick periods and missed deadlines).
"""
from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import asdict
from typing import Literal

import numpy as np
import rclpy
from pydantic import ConfigDict, Field
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from forgeplus_interfaces.msg import ClampedCommand, EpisodeEvent
from forgeplus_interfaces.srv import EncodeSignature, RunEpisode, SelectRecovery
from forgeplus_sim import World, default_config
from forgeplus_sim.transport import cdr
from forgeplus_sim.errors import ForgeplusError
from forgeplus_sim.transport.intra import IntraProcessBus, publish
from forgeplus_sim.transport.lockstep import PhysicsLink, RosPhysicsLink, doubles
from forgeplus_sim.transport.qos import RECORDED_QOS
from forgeplus_sim.transport.matching import wait_until
from forgeplus_sim.transport.names import COMMAND, ENCODE_SIGNATURE, EPISODE_EVENTS, RUN_EPISODE, SELECT_RECOVERY
from forgeplus_sim.transport.node_main import pause_gc, resume_gc, run_node
from forgeplus_sim.transport.params import CellParameters, declare_parameters

from .budgets import default_budget_n
from .clamp import GLOBAL_CAP_N
from .episode import (DecisionRequest, EpisodeSettings, RecoveryDecision, RecoveryHook, TickCommand, fixed_decision,
                      run_episode)
from .policy import load_skill
from .primitives import MENU, RECOVERIES, SAFE_ACTION

__all__ = ["ControlNode", "close_control", "main"]



class _PendingAnswer:
    """A decision in flight: the encoder node's signature of the window, then the
    supervisor's answer to it. ``poll`` spins the I/O node (up to ``wait_s``).

    Each request goes out only once its client has matched the server (``service_is_ready``):
    a request sent before discovery has matched both directions is dropped by DDS and its
    answer never comes, which under load cost whole decisions to the timeout.

    ``due_s`` (time.monotonic() [s]) is when the episode stops waiting: the supervisor's request
    says how long that still is (``answer_within_s``), so that it asks its backend nothing after
    it; :meth:`cancel` drops an answer that came too late for the episode."""

    def __init__(self, encode: rclpy.client.Client, encode_request: EncodeSignature.Request,
                 ask: SelectRecovery.Request, select: rclpy.client.Client,
                 executor: SingleThreadedExecutor, wait_s: float, due_s: float) -> None:
        self._encode, self._encode_request, self._ask, self._select = encode, encode_request, ask, select
        self._executor, self._wait_s, self._due_s = executor, wait_s, due_s
        self._future: rclpy.task.Future | None = None
        self._selecting = False

    def _send(self) -> None:
        client = self._select if self._selecting else self._encode
        if client.service_is_ready():
            if self._selecting:
                self._ask.answer_within_s = max(self._due_s - time.monotonic(), 1e-3)  # 0 would be no limit
            self._future = client.call_async(self._ask if self._selecting else self._encode_request)
        else:
            self._executor.spin_once(timeout_sec=max(self._wait_s, 0.001))  # discovery goes on

    def poll(self) -> RecoveryDecision | None:
        if self._future is None:
            self._send()
            return None
        if not self._future.done():
            self._executor.spin_once(timeout_sec=self._wait_s)
        if not self._future.done():
            return None
        if not self._selecting:  # the signature came: ask the supervisor about it
            encoded = self._future.result()
            if not encoded.ok:
                return RecoveryDecision(SAFE_ACTION, {}, source="encoder",
                                        record={"fallback_reason": f"encoder: {encoded.error}"})
            self._ask.signature = encoded.signature
            self._future, self._selecting = None, True
            self._send()
            return None
        r = self._future.result()
        record = json.loads(r.record_json) if r.record_json else {}
        return RecoveryDecision(r.action, json.loads(r.params_json or "{}"), source=r.backend or "supervisor",
                                escalate_f_max_n=float(r.escalate_f_max_n) if r.escalate_f_max_n > 0 else None,
                                record=record)

    def cancel(self) -> None:
        """Forget a request still in flight: its answer, if it comes, is dropped."""
        if self._future is not None and not self._future.done():
            (self._select if self._selecting else self._encode).remove_pending_request(self._future)
            self._future.cancel()


def _encode_request(task: str, request: DecisionRequest) -> EncodeSignature.Request:
    raw = request.raw
    out = EncodeSignature.Request(task=task, failure=request.failure, ctrl_dt_s=float(raw.ctrl_dt_s))
    out.ft_force_n = doubles(np.asarray(raw.ft_force_n, dtype=float).ravel())
    out.height_above_target_m = doubles(raw.height_above_target_m)
    out.grip_tilt_deg = doubles(raw.grip_tilt_deg)
    return out


class ControlParameters(CellParameters, EpisodeSettings):
    """The control node's parameters (their names, defaults and valid values)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    policy: str = "learned"  # learned, expert or a checkpoint path (checked when loaded)
    recovery: Literal[RECOVERIES] = "none"  # type: ignore[valid-type]
    f_max: float = Field(default=0.0, ge=0.0, le=GLOBAL_CAP_N)  # 0: the class budget
    graph_id: str = ""  # the graph this node is part of: carried by every episode event and record

    def settings(self) -> EpisodeSettings:
        """How this node's episodes run."""
        return EpisodeSettings(**self.model_dump(include=set(EpisodeSettings.model_fields)))


class ControlNode(Node):
    """``link``: how the physics is reached from the control node's I/O node (default: the
    lockstep topics to a sim node in another process); ``bus``: a composed process's
    intra-process bus."""

    def __init__(self, link: Callable[[Node], PhysicsLink] | None = None, bus: IntraProcessBus | None = None) -> None:
        super().__init__("control")
        self.bus = bus
        p = declare_parameters(self, ControlParameters)
        self.policy = p.policy
        self.skill, self.policy_note = load_skill(self.policy, p.task, p.gripper)  # a PolicyError names the choices
        self.config = default_config(p.task, p.gripper, p.object_class or None, flow=p.flow, disturbance=p.disturbance)
        self.f_max_n = p.f_max or default_budget_n(self.config.object_class)
        self.recovery = p.recovery
        self.graph_id = p.graph_id
        self.settings = p.settings()
        # The lockstep link and the supervisor client live on a second node with its own
        # executor, spun from inside the run_episode callback.
        self.io = rclpy.create_node("control_io", context=self.context)
        self.link: PhysicsLink = (link or (lambda io: RosPhysicsLink(
            io, timeout_s=30.0, realtime=self.settings.clock == "realtime")))(self.io)
        self._select = self.io.create_client(SelectRecovery, SELECT_RECOVERY)
        self._encode = self.io.create_client(EncodeSignature, ENCODE_SIGNATURE)
        self._events = self.create_publisher(EpisodeEvent, EPISODE_EVENTS, RECORDED_QOS)
        self._commands = self.create_publisher(ClampedCommand, COMMAND, RECORDED_QOS)
        self._episodes = 0
        self.create_service(RunEpisode, RUN_EPISODE, self._on_run)
        self.get_logger().info(f"control up: {self.config.task} x {self.config.gripper} ({self.config.object_class}), "
                               f"F_max {self.f_max_n:g} N, recovery {self.recovery}, policy: {self.policy_note}")

    def _hook(self, seed: int) -> RecoveryHook | None:
        if self.recovery == "none":
            return None
        if self.recovery in MENU:
            return fixed_decision(self.recovery)
        task, k_max, timeout_s = self.config.task, self.settings.k_max, self.settings.decision_timeout_s
        wait_s = 0.0 if self.settings.clock == "realtime" else 0.005  # in real time the next tick is due
        asked: list[_PendingAnswer] = []  # the episode's last decision asked

        def hook(request: DecisionRequest) -> _PendingAnswer:
            if asked:
                asked.pop().cancel()  # answered, or given up on by the episode
            ask = SelectRecovery.Request(task=task, episode_seed=seed, attempt=request.attempt, k_max=k_max,
                                         f_max_n=request.f_max_n, previous_failures=[f for f, _ in request.previous],
                                         previous_actions=[a for _, a in request.previous])
            # the episode's wait starts as the hook returns (episode._await): this deadline is a little earlier
            answer = _PendingAnswer(self._encode, _encode_request(task, request), ask, self._select,
                                    self.link.executor, wait_s, time.monotonic() + timeout_s)
            asked.append(answer)
            answer.poll()  # sends the encoding request now if the encoder is matched
            return answer

        return hook

    def _publish_command(self, world: World, cmd: TickCommand) -> None:
        """The tick's command after the ForceClamp, on /forgeplus/command (stamped in sim
        time; written as CDR directly, :mod:`forgeplus_sim.transport.cdr`), sent once the next
        tick's request is out (:meth:`PhysicsLink.after_request`)."""
        sec, nsec = cdr.stamp(float(world.data.time))
        data = cdr.clamped_command(
            sec, nsec, "", self.link.last_tick, cmd.joint_torque_nm, cmd.grip_closed, 0.0, cmd.force_asked_n,
            cmd.force_applied_n, cmd.f_max_n, cmd.saturated, cmd.phase, cmd.attempt)
        self.link.after_request(lambda: publish(self.bus, self._commands, data))

    def _wait_for_listener(self, timeout_s: float) -> None:
        """Give the evaluator's readers time to match ours (events and commands): a message
        published before that is lost."""
        if self.bus is not None and self.bus.has_subscriber(EPISODE_EVENTS):
            return
        wait_until(lambda: self._events.get_subscription_count() > 0 and self._commands.get_subscription_count() > 0,
                   timeout_s, lambda: self.link.executor.spin_once(timeout_sec=0.05))

    def _event(self, seed: int, run_id: str, event: str, detail: dict[str, object]) -> None:
        msg = EpisodeEvent(episode=self._episodes, seed=seed, run_id=run_id, event=event, tick=self.link.last_tick)
        msg.detail_json = json.dumps({**detail, "graph_id": self.graph_id})
        publish(self.bus, self._events, msg)

    def _on_run(self, request: RunEpisode.Request, response: RunEpisode.Response) -> RunEpisode.Response:
        self._episodes += 1
        c = self.config
        f_max = float(request.f_max_n) if request.f_max_n > 0 else self.f_max_n
        run_id = str(request.run_id)
        response.run_id = run_id
        started = {"task": c.task, "gripper": c.gripper, "object_class": c.object_class, "flow": c.flow,
                   "disturbance": c.disturbance, "f_max_n": f_max, "recovery": self.recovery,
                   "allow_force_escalation": self.settings.allow_force_escalation}
        try:
            self.link.wait_for_sim(timeout_s=30.0)
            self._wait_for_listener(10.0)
            self._event(int(request.seed), run_id, "started", started)
            world = self.link.make_world(self.config)
            self.link.begin_episode()
            realtime = self.settings.clock == "realtime"
            if realtime:
                pause_gc()  # no collection pauses a tick of the wall clock
            try:
                result = run_episode(world, int(request.seed), f_max, self._hook(int(request.seed)), self.settings,
                                     on_tick=lambda cmd: self._publish_command(world, cmd), skill=self.skill)
            finally:
                timing = self.link.end_episode()
                if realtime:
                    timing["gc_collected_after"] = resume_gc()
        except (ForgeplusError, TimeoutError, RuntimeError) as err:
            response.ok, response.message = False, f"{type(err).__name__}: {err}"
            self._event(int(request.seed), run_id, "ended", {"error": response.message})
            self.get_logger().error(response.message)
            return response
        record = asdict(result)
        record.update({"run_id": run_id, "graph_id": self.graph_id, "f_max_n": f_max, "policy": self.policy,
                       "policy_note": self.policy_note,
                       "clock": self.settings.clock, "realtime": timing})
        self._event(int(request.seed), run_id, "ended", {"result": record})
        response.ok, response.message, response.result_json = True, "", json.dumps(record)
        self.get_logger().info(f"episode seed {request.seed}: {'task done' if result.completed else 'failed'}, "
                               f"{result.attempts} attempt(s), peak {result.peak_contact_n:.1f} N")
        return response


def close_control(node: ControlNode) -> None:
    node.link.close()
    node.io.destroy_node()


def main(argv: list[str] | None = None) -> int:
    return run_node(ControlNode, argv, refused=(ForgeplusError,), on_exit=close_control)  # type: ignore[arg-type]


if __name__ == "__main__":
    sys.exit(main())
