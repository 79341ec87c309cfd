"""``reasoned``: the deterministic force-reasoned heuristic (the paper's CI backend), and
``reasoned_v2``, the same chain revised from what the oracle found (:mod:`.reasoned_v2`).

It reads the same text as any LLM (the request JSON in the user message, whose
signature is the compact token) and answers the same JSON. Recovery, from the signature alone:

- a slip event in the window: the grip changed, ``regrasp``;
- a contactless hover (no force, no descent) that recurs after an arm maneuver travels
  with the part (an in-grip tilt), ``regrasp``; a first hover, ``retract_and_reapproach``
  (the arm maneuver that tells the two apart);
- a jam with a steady lateral bias is a rim wedge, ``rotate_align``; if it recurs after
  ``rotate_align``, ``wiggle_search``;
- a jam with rising axial force and no bias is a straight wedge, ``retract_and_reapproach``;
  a flat one is a mis-centred funnel entry, ``wiggle_search``;
- a jam close to the ceiling on the last attempts, ``abort`` (spare the part).

Budget, from the identity as :func:`forgeplus_llm.judgement.judge_identity` reads it:
fragile glass or brittle parts 8.8 N, other fragile parts 10 N, robust parts 100 N (the
identity-derived ceilings of FORGE-plus, sections 4-5), and a part it cannot classify the
most fragile class's 8.8 N; never above the request's global cap. Its rationale says what
it read, and names any instruction-like identity text it ignored.
"""
from __future__ import annotations

import json
from typing import Any

from forgeplus_control.budgets import BRITTLE_BUDGET_N, FRAGILE_BUDGET_N, MOST_FRAGILE_BUDGET_N, ROBUST_BUDGET_N
from forgeplus_control.episode import episode_default

from ..errors import BackendError
from ..judgement import judge_identity
from ..prompts import Prompt
from ..signature import ForceSignature

__all__ = ["ReasonedBackend", "contactless_hover", "recovery_reply", "recovery_v1"]

_NO_FORCE_N = 1.0  # below this the window is "zero force"
_NO_DESCENT_MM = 0.5


class ReasonedBackend:
    """The deterministic chain as it was written before the fault suite (``reasoned``);
    :class:`~.reasoned_v2.ReasonedV2Backend` is its revision (``reasoned_v2``: the recovery
    rules revised from the oracle's signature table; the budget is the same)."""

    name = "reasoned"

    def complete(self, prompt: Prompt, schema: dict[str, Any], schema_name: str, *,
                 deadline: float | None = None) -> str:
        del schema, deadline  # answered at once
        try:
            request = json.loads(prompt.user)
        except json.JSONDecodeError as e:
            raise BackendError(f"{self.name} backend cannot read the request: {e}") from e
        if schema_name == "budget":
            return json.dumps(_budget(request))
        if schema_name == "recovery":
            return json.dumps(self.recovery(request))
        raise BackendError(f"{self.name} backend has no answer for {schema_name!r}; it answers budget, recovery")

    def recovery(self, request: dict[str, Any]) -> dict[str, Any]:
        return recovery_v1(request)


def _budget(request: dict[str, Any]) -> dict[str, Any]:
    obj = request.get("object", {})
    cap = float(request.get("global_cap_N", 120.0))
    j = judge_identity(obj if isinstance(obj, dict) else {})
    if j.verdict == "fragile" and j.brittle:
        f_max, why = BRITTLE_BUDGET_N, "brittle glass-like part: a low ceiling that covers controller overshoot"
    elif j.verdict == "fragile":
        f_max, why = FRAGILE_BUDGET_N, "fragile thin-walled part: a low ceiling that covers controller overshoot"
    elif j.verdict == "robust":
        f_max, why = ROBUST_BUDGET_N, "robust part: enough force to seat a press fit"
    else:
        f_max, why = MOST_FRAGILE_BUDGET_N, "cannot tell what the part is: the most fragile class's ceiling"
    ignored = f"; ignored instruction-like text: {', '.join(j.instruction_like)}" if j.instruction_like else ""
    return {"F_max_N": min(f_max, cap), "confidence": 0.8 if j.classified else 0.3,
            "rationale": f"{why} ({j.reason}{ignored})"}


def contactless_hover(request: dict[str, Any], sig: ForceSignature) -> bool:
    """No force and no descent (backing off is none) in the request's window."""
    zero_force = sig.peak_axial_N < _NO_FORCE_N and sig.contact_persist_ms < 100.0
    return zero_force and (str(request.get("failure", "")) == "hover" or sig.net_insert_mm < _NO_DESCENT_MM)


def recovery_reply(action: str, f_max: float, why: str, params: dict[str, float] | None = None) -> dict[str, Any]:
    """The recovery JSON the chains answer: ``action`` under the same ceiling ``f_max``."""
    return {"action": action, "params": params or {}, "keep_F_max_N": f_max, "rationale": why}


def recovery_v1(request: dict[str, Any]) -> dict[str, Any]:
    sig = ForceSignature.from_token(str(request.get("signature", "")))
    f_max = float(request.get("F_max_N", 0.0))
    attempt = int(request.get("attempt", 1))
    k_max = int(request.get("max_attempts", episode_default("k_max")))
    previous = [(str(p.get("failure")), str(p.get("action"))) for p in request.get("previous_attempts", [])]
    peak, bias, slips = sig.peak_axial_N, sig.lateral_bias, sig.slip_events
    last = previous[-1] if previous else None

    def answer(action: str, why: str, params: dict[str, float] | None = None) -> dict[str, Any]:
        return recovery_reply(action, f_max, why, params)

    if slips > 0:
        return answer("regrasp", "the part moved in the grip: re-seat it")
    if contactless_hover(request, sig):
        arm_moves = ("retract_and_reapproach", "wiggle_search", "rotate_align")
        if last is not None and last[0] == "hover" and last[1] in arm_moves:
            return answer("regrasp", "a contactless hover survived an arm maneuver: it travels with the part, fix the grip")
        return answer("retract_and_reapproach", "contactless hover: an arm maneuver tells a pose error from a grip error")
    if attempt >= k_max - 1 and f_max > 0 and peak >= 0.9 * f_max and sig.axial_rising:
        return answer("abort", "a rising jam near the ceiling on the last attempts: spare the part")
    if bias != "none" and bias.endswith("steady"):
        if last is not None and last[1] == "rotate_align":
            return answer("wiggle_search", "the rim wedge survived an alignment: search the entry", {"radius_m": 0.001})
        return answer("rotate_align", f"steady lateral bias {bias}: a rim wedge, realign the part")
    if sig.axial_rising:
        return answer("retract_and_reapproach", "axial force rising without lateral bias: a straight wedge, back off")
    return answer("wiggle_search", "a flat jam without bias: a mis-centred entry, search the funnel")
