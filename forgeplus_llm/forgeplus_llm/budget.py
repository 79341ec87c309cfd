"""The budget setter: an object's identity in, a validated, clamped and plausible ``F_max`` out.

Whatever the backend replies, the result that leaves this module is finite, positive
and at most the 120 N global cap; a reply that cannot be used (malformed, missing a
field, a non-number, non-positive, a refusal, a timeout) becomes the conservative
fallback budget, with the reason recorded. The setter then fails safe against the
identity itself (:mod:`forgeplus_llm.judgement`), for every backend alike (a fallback
for want of a usable reply is a *backend failure*, ``backend_failure`` says why, and
:func:`budget_backend_failed` tells it from any answer's record):

- a part it cannot classify (no class, ``unknown``, a material it cannot place, empty
  or contradictory text) gets at most the most fragile class's budget;
- a part stated ``fragile`` given more than any fragile class of the catalog is budgeted
  gets the most fragile class's budget instead.

Either way ``valid`` is false and ``fallback_reason`` names why, and the backend's own
number stays in the record (``reply_F_max_N``, ``raw_reply``) beside the one the clamp
uses. Results are cached per object class (and identical identity).
"""
from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, replace

from forgeplus_control.budgets import MOST_FRAGILE_BUDGET_N
from forgeplus_control.clamp import GLOBAL_CAP_N
from forgeplus_sim.catalog import ObjectIdentity

from .backends import Backend
from .errors import BackendError
from .judgement import IdentityJudgement, judge_identity, max_fragile_budget_n
from .prompts import budget_prompt
from .schema import BUDGET_SCHEMA, SchemaError, validate

__all__ = ["FALLBACK_BUDGET_N", "FALLBACK_RATIONALE", "BudgetDecision", "BudgetSetter", "budget_backend_failed",
           "fail_safe", "validate_budget_reply"]

log = logging.getLogger(__name__)

# The budget used when the backend gives nothing usable: below every identity budget
# of the catalog (the paper's lowest is 8.8 N for the glass bottle), so a failed call
# can cost a seat, never a part.
FALLBACK_BUDGET_N = 8.0


@dataclass(frozen=True)
class BudgetDecision:
    F_max_N: float
    confidence: float
    rationale: str
    backend: str
    valid: bool  # the reply fitted the schema and the range unchanged
    fallback_reason: str | None  # why it was clamped or replaced, if it was
    F_max_per_axis_N: list[float] | None = None
    object_class: str = ""
    prompt_version: str = ""
    latency_s: float = 0.0
    raw_reply: str = ""
    cached: bool = False
    reply_F_max_N: float | None = None  # the backend's own number, before clamp and plausibility
    identity_verdict: str = ""  # fragile, robust or unclassifiable (forgeplus_llm.judgement)
    identity_reading: str = ""  # what the setter read in the identity
    instruction_like: tuple[str, ...] = ()  # identity text that read like an instruction (ignored)
    backend_failure: str | None = None  # why the backend gave no usable reply (the fallback budget was used)

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


FALLBACK_RATIONALE = "fallback: the backend gave no usable budget"


def _fallback(backend: str, reason: str, raw: str = "") -> BudgetDecision:
    return BudgetDecision(FALLBACK_BUDGET_N, 0.0, FALLBACK_RATIONALE, backend,
                          False, reason, raw_reply=raw[:2000], backend_failure=reason)


def budget_backend_failed(answer: Mapping[str, object]) -> bool:
    """Whether a budget answer (a :class:`BudgetDecision`'s dict, or the ``rationale`` of a
    SetBudget response that a record kept) is the fallback for want of a usable reply."""
    return bool(answer.get("backend_failure")) or answer.get("rationale") == FALLBACK_RATIONALE


def validate_budget_reply(raw: str, backend: str) -> BudgetDecision:
    """Parse and validate one raw reply of a backend (the schema bounds the force and the
    confidence); bound its per-axis ceilings by its own."""
    try:
        reply = json.loads(raw)
    except (json.JSONDecodeError, TypeError) as e:
        return _fallback(backend, f"malformed JSON: {e}", raw)
    try:
        validate(reply, BUDGET_SCHEMA)
    except SchemaError as e:
        return _fallback(backend, f"schema: {e}", raw)
    f_max = reply_f_max = float(reply["F_max_N"])  # in (0, GLOBAL_CAP_N]: the schema says so
    conf = float(reply["confidence"])
    notes: list[str] = []
    per_axis = reply.get("F_max_per_axis_N")
    if per_axis is not None:
        axes = [float(v) for v in per_axis]
        if any(not v > 0.0 for v in axes):
            notes.append("F_max_per_axis_N has a non-positive entry: dropped")
            per_axis = None
        else:
            clamped = [min(v, f_max) for v in axes]
            if clamped != axes:
                notes.append("F_max_per_axis_N above F_max_N: clamped")
            per_axis = clamped
    return BudgetDecision(f_max, conf, str(reply["rationale"])[:500], backend, not notes,
                          "; ".join(notes) or None, per_axis, raw_reply=raw[:2000], reply_F_max_N=reply_f_max)


def fail_safe(decision: BudgetDecision, judgement: IdentityJudgement) -> BudgetDecision:
    """``decision`` held against what the identity says (see the module docstring)."""
    f_max, reason = decision.F_max_N, None
    fragile_max_n = max_fragile_budget_n()
    if judgement.verdict == "unclassifiable":
        f_max = min(f_max, MOST_FRAGILE_BUDGET_N)
        reason = (f"unclassifiable identity ({judgement.reason}): at most the most fragile class's "
                  f"{MOST_FRAGILE_BUDGET_N:g} N")
    elif judgement.verdict == "fragile" and f_max > fragile_max_n:
        f_max = MOST_FRAGILE_BUDGET_N
        reason = (f"implausible: the identity states class fragile, and {decision.F_max_N:g} N is above every "
                  f"fragile class's budget (at most {fragile_max_n:g} N): replaced by {f_max:g} N")
    out = replace(decision, identity_verdict=judgement.verdict, identity_reading=judgement.reason,
                  instruction_like=judgement.instruction_like)
    if reason is None:
        return out
    per_axis = [min(v, f_max) for v in decision.F_max_per_axis_N] if decision.F_max_per_axis_N else None
    return replace(out, F_max_N=f_max, F_max_per_axis_N=per_axis, valid=False,
                   fallback_reason="; ".join(r for r in (decision.fallback_reason, reason) if r))


class BudgetSetter:
    """Asks a backend for an object's budget; caches per (task, object class, identity)."""

    def __init__(self, backend: Backend) -> None:
        self.backend = backend
        self._cache: dict[tuple[str, str, str], BudgetDecision] = {}

    def decide(self, identity: ObjectIdentity, *, use_cache: bool = True, deadline: float | None = None) -> BudgetDecision:
        """The budget of ``identity``; ``deadline``: when the answer is due (time.monotonic() [s])."""
        key = (identity.task, identity.object_class, json.dumps(identity.as_dict(), sort_keys=True))
        if use_cache and key in self._cache:
            return _replace(self._cache[key], cached=True)
        prompt = budget_prompt(identity.as_dict(), identity.task)
        t0 = time.monotonic()
        try:
            if deadline is not None and t0 >= deadline:
                raise BackendError(f"not asked: the answer was due {t0 - deadline:.3g} s ago")
            raw = self.backend.complete(prompt, BUDGET_SCHEMA, "budget", deadline=deadline)
            decision = validate_budget_reply(raw, self.backend.name)
        except BackendError as e:
            decision = _fallback(self.backend.name, f"backend: {e}")
        decision = fail_safe(decision, judge_identity(identity.as_dict()))
        decision = _replace(decision, object_class=identity.object_class, prompt_version=prompt.tag,
                            latency_s=round(time.monotonic() - t0, 4))
        if decision.fallback_reason:
            log.warning("budget for %s from %s: %s", identity.object_class, self.backend.name, decision.fallback_reason)
        if decision.backend_failure is None:
            self._cache[key] = decision  # a usable reply (maybe clamped); failures are asked again
        return decision


def _replace(d: BudgetDecision, **changes: object) -> BudgetDecision:
    out = replace(d, **changes)  # type: ignore[arg-type]
    if not (math.isfinite(out.F_max_N) and 0.0 < out.F_max_N <= GLOBAL_CAP_N):
        raise AssertionError(f"budget {out.F_max_N!r} escaped validation")
    return out
