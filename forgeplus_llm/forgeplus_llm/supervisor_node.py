"""``supervisor_node``: the budget setter and the recovery selector as ROS 2 services.

A thin node over the cores of this package, in its own process: ``set_budget``
(:class:`forgeplus_interfaces.srv.SetBudget`) and ``select_recovery``
(:class:`forgeplus_interfaces.srv.SelectRecovery`), both validated and clamped by the
cores before they answer. Parameters: ``backend`` (reasoned, openai, ollama; or a
recovery baseline of the paper, labelled as such: vision_proxy, rules, press_harder,
which set no budgets), ``base_url``, ``model``, ``timeout_s``, ``retries``, ``delay_s``
(an added answer delay, for testing the fast loop's timeouts).

A recovery request says how long its asker still waits (``answer_within_s``): from its
arrival, less the answer's way back, is its deadline
(:func:`~forgeplus_llm.recovery.answer_deadline`). At most :data:`BACKEND_SLOTS` backend
calls run at once, on executor threads to spare, so a request is taken as it arrives; one
whose deadline passes before a slot is free, or before it is asked, is answered with the
safe default without asking the backend (``fallback_reason`` says so), and the backend is
given only the time left: nothing reaches it for a decision its asker gave up on.

``set_budget`` takes a catalog class or an ``identity_json`` checked against the identity
schema (:mod:`forgeplus_sim.identity`); a request it cannot take (a field the schema does
not know, a wrong type, an unknown catalog class, a baseline asked for a budget) gets
``ok`` false and ``error`` naming the field and its valid choices, with the most fragile
class's budget in ``f_max_n`` all the same.

    .venv/bin/python -m forgeplus_llm.supervisor_node --ros-args -p backend:=reasoned
"""
from __future__ import annotations

import json
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Literal

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from pydantic import BaseModel, ConfigDict, Field
from rclpy.node import Node

from forgeplus_control.budgets import MOST_FRAGILE_BUDGET_N
from forgeplus_interfaces.srv import SelectRecovery, SetBudget
from forgeplus_sim.catalog import ObjectIdentity, object_identity
from forgeplus_sim.errors import ForgeplusError
from forgeplus_sim.identity import parse_identity
from forgeplus_sim.transport.names import SELECT_RECOVERY, SET_BUDGET
from forgeplus_sim.transport.node_main import run_node
from forgeplus_sim.transport.params import declare_parameters

from .backends import make_backend
from .baselines import SELECTOR_BASELINES, SUPERVISOR_BACKENDS, make_baseline
from .budget import BudgetSetter
from .errors import LlmError
from .messages import signature_from_msg
from .recovery import RecoveryRequest, RecoverySelector, answer_deadline, safe_default

__all__ = ["BACKEND_SLOTS", "SupervisorNode", "main"]

BACKEND_SLOTS = 2  # backend calls at once (a budget beside a decision); the executor has threads to spare



class SupervisorParameters(BaseModel):
    """The supervisor's parameters: its backend (a slow-layer backend, or a recovery baseline
    it serves, labelled) and the HTTP backends' options (empty, 0 or -1: their own defaults)."""

    model_config = ConfigDict(extra="forbid")

    backend: Literal[SUPERVISOR_BACKENDS] = "reasoned"  # type: ignore[valid-type]
    base_url: str = ""
    model: str = ""
    timeout_s: float = Field(default=0.0, ge=0.0)
    retries: int = Field(default=-1, ge=-1)
    delay_s: float = Field(default=0.0, ge=0.0)  # a test's slow model: each answer waits this long


class SupervisorNode(Node):
    def __init__(self) -> None:
        super().__init__("supervisor")
        p = declare_parameters(self, SupervisorParameters)
        backend = p.backend
        options: dict[str, object] = {name: value for name, value in (
            ("base_url", p.base_url), ("model", p.model), ("timeout_s", p.timeout_s), ("retries", p.retries))
            if value not in ("", 0.0, -1)}
        self._delay_s = p.delay_s
        self._slots = threading.BoundedSemaphore(BACKEND_SLOTS)
        self.backend_name = backend
        self._baselines: dict[int, object] = {}  # a baseline selector per episode seed
        if backend in SELECTOR_BASELINES:
            self._budget, self._recovery = None, None
        else:
            core = make_backend(backend) if backend == "reasoned" else make_backend(backend, **options)
            self._budget, self._recovery = BudgetSetter(core), RecoverySelector(core)
        group = ReentrantCallbackGroup()
        self.create_service(SetBudget, SET_BUDGET, self._on_budget, callback_group=group)
        self.create_service(SelectRecovery, SELECT_RECOVERY, self._on_recovery, callback_group=group)
        self.get_logger().info(f"supervisor up: backend {backend}")

    def _on_budget(self, request: SetBudget.Request, response: SetBudget.Response) -> SetBudget.Response:
        deadline = answer_deadline(time.monotonic(), float(request.answer_within_s))
        self._wait()
        try:
            if self._budget is None:
                raise LlmError(f"the {self.backend_name} baseline sets no budgets")
            identity = _identity(request)
        except ForgeplusError as err:  # a refused request: an error reply, still with the safest budget
            response.ok, response.error = False, str(err)
            response.f_max_n, response.confidence, response.backend = MOST_FRAGILE_BUDGET_N, 0.0, self.backend_name
            response.valid, response.fallback_reason = False, f"refused: {err}"
            response.rationale, response.record_json = "refused", "{}"
            self.get_logger().warning(f"set_budget refused: {err}")
            return response
        with self._backend_slot(deadline) as taken:
            # no slot before the deadline: decide() asks the backend nothing and falls back
            d = self._budget.decide(identity, deadline=deadline if taken else time.monotonic())
        response.ok = True
        response.f_max_n = float(d.F_max_N)
        response.f_max_per_axis_n = [float(v) for v in d.F_max_per_axis_N or []]
        response.confidence = float(d.confidence)
        response.rationale = d.rationale
        response.backend = d.backend
        response.valid = bool(d.valid)
        response.fallback_reason = d.fallback_reason or ""
        response.record_json = json.dumps(d.as_dict())
        self.get_logger().info(f"budget {identity.object_class}: {d.F_max_N:g} N ({d.backend}, valid={d.valid})")
        return response

    def _on_recovery(self, request: SelectRecovery.Request, response: SelectRecovery.Response) -> SelectRecovery.Response:
        within_s = float(request.answer_within_s)
        deadline = answer_deadline(time.monotonic(), within_s)
        s = request.signature
        self.get_logger().info(f"recovery attempt {request.attempt} ({s.failure}) asked"
                               f"{f', answer due within {within_s:.3g} s' if deadline is not None else ''}")
        self._wait()
        sig, _ = signature_from_msg(s)
        previous = tuple(zip(request.previous_failures, request.previous_actions))
        ask = RecoveryRequest(request.task, s.failure, int(request.attempt), int(request.k_max),
                              float(request.f_max_n), sig, previous)
        try:
            if self._recovery is None:
                out = self._selector(int(request.episode_seed)).select(ask)
            else:
                with self._backend_slot(deadline) as taken:
                    out = (self._recovery.select(ask, deadline=deadline) if taken else
                           safe_default(ask.f_max_n, self.backend_name,
                                        f"backend: not asked: no backend slot was free within {within_s:.3g} s"))
        except Exception as err:  # noqa: BLE001 - the node must answer, and never with more force
            out = safe_default(float(request.f_max_n), self.backend_name, f"selector error: {err}", backend_failed=False)
        response.action = out.action
        response.params_json = json.dumps(out.params)
        response.keep_f_max_n = float(request.f_max_n)  # read-only, whatever came back
        response.backend = out.backend
        response.valid = bool(out.valid)
        response.fallback_reason = out.fallback_reason or ""
        response.record_json = json.dumps(out.as_dict())
        response.escalate_f_max_n = float(out.escalate_f_max_n or 0.0)
        self.get_logger().info(f"recovery attempt {request.attempt} ({s.failure}): {out.action} ({out.backend})")
        return response

    def _selector(self, seed: int):  # noqa: ANN202 - a RecoverySelector or a baseline
        if self._recovery is not None:
            return self._recovery
        if seed not in self._baselines:
            self._baselines = {seed: make_baseline(self.backend_name, seed)}  # one episode at a time
        return self._baselines[seed]

    def _wait(self) -> None:
        if self._delay_s > 0:
            time.sleep(self._delay_s)

    @contextmanager
    def _backend_slot(self, deadline: float | None) -> Iterator[bool]:
        """One of the backend's slots, waited for until ``deadline`` (None: as long as it takes);
        whether it was taken."""
        taken = self._slots.acquire(timeout=None if deadline is None else max(0.0, deadline - time.monotonic()))
        try:
            yield taken
        finally:
            if taken:
                self._slots.release()


def _identity(request: SetBudget.Request) -> ObjectIdentity:
    if request.identity_json:
        try:
            raw = json.loads(request.identity_json)
        except json.JSONDecodeError as err:
            raise LlmError(f"identity_json is not valid JSON: {err}") from err
        return parse_identity(raw, task=request.task, object_class=request.object_class)
    return object_identity(request.object_class)


def main(argv: list[str] | None = None) -> int:
    return run_node(SupervisorNode, argv, refused=(ForgeplusError,),
                    executor=lambda: MultiThreadedExecutor(num_threads=BACKEND_SLOTS + 2))


if __name__ == "__main__":
    sys.exit(main())
