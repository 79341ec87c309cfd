"""The recovery selector: a failure's signature in, one bounded menu action out.

``F_max`` is an input the backend can only echo: ``keep_F_max_N`` is overwritten with
the original value whatever comes back, and no outcome of this module carries a higher
ceiling (only the labelled ``press_harder`` baseline in :mod:`.baselines` may). Anything
off the menu, malformed, late or refused becomes the safe default, a benign lift and
re-approach that never adds force, with the reason recorded; ``backend_failure`` says when
that reason is the backend's (it failed, its reply was unusable, or no time was left to ask
it), which a sweep counts (``backend_failures``).

A selection may carry a ``deadline`` (:func:`time.monotonic` [s]): one already passed asks
nothing of the backend, and the backend is given only the time left.
"""
from __future__ import annotations

import json
import logging
import time
from dataclasses import asdict, dataclass, field, replace

from forgeplus_control.primitives import MENU, SAFE_ACTION, bounded_params

from .backends import Backend
from .errors import BackendError
from .prompts import recovery_prompt
from .schema import RECOVERY_SCHEMA, SchemaError, validate
from .signature import ForceSignature

__all__ = ["REPLY_MARGIN_S", "SAFE_DEFAULT_ACTION", "RecoveryRequest", "RecoveryOutcome", "RecoverySelector",
           "answer_deadline", "safe_default", "validate_recovery_reply"]

log = logging.getLogger(__name__)

SAFE_DEFAULT_ACTION = SAFE_ACTION  # lift and retry under the same F_max (the fast loop's own default)
REPLY_MARGIN_S = 0.2  # of an asker's time, kept for the answer's way back [s] (at most a quarter of it)


def answer_deadline(arrived_s: float, answer_within_s: float) -> float | None:
    """When the backend's reply is due for a request that arrived at ``arrived_s``
    (time.monotonic() [s]) from an asker who waits ``answer_within_s`` [s] for the answer (0 or
    less: no limit, None); the answer's way back (:data:`REPLY_MARGIN_S`) is kept free."""
    if not answer_within_s > 0:
        return None
    return arrived_s + answer_within_s - min(REPLY_MARGIN_S, 0.25 * answer_within_s)


@dataclass(frozen=True)
class RecoveryRequest:
    """What the selector is told (no F_break: the encoder guarantees it)."""

    task: str
    failure: str  # "jam" or "hover", the detector's word
    attempt: int  # 1-based number of the attempt being decided
    k_max: int
    f_max_n: float  # read-only echo of the ceiling
    signature: ForceSignature
    previous: tuple[tuple[str, str], ...] = ()  # (failure, action) of the earlier attempts

    def as_prompt_dict(self) -> dict[str, object]:
        return {
            "task": self.task,
            "failure": self.failure,
            "attempt": self.attempt,
            "max_attempts": self.k_max,
            "F_max_N": self.f_max_n,
            "signature": self.signature.token(self.failure),
            "previous_attempts": [{"failure": f, "action": a} for f, a in self.previous],
        }


@dataclass(frozen=True)
class RecoveryOutcome:
    action: str
    params: dict[str, float]
    keep_F_max_N: float
    backend: str
    valid: bool  # the reply fitted the schema, the menu and the bounds unchanged
    fallback_reason: str | None
    rationale: str = ""
    baseline: bool = False  # a labelled baseline, not the system under test
    escalate_f_max_n: float | None = None  # set by the press_harder baseline only
    signature_text: str = ""
    prompt_version: str = ""
    latency_s: float = 0.0
    raw_reply: str = ""
    notes: list[str] = field(default_factory=list)
    backend_failure: str | None = None  # why the backend gave no usable reply (the safe default was used)

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def safe_default(f_max_n: float, backend: str, reason: str, raw: str = "", *,
                 backend_failed: bool = True) -> RecoveryOutcome:
    """The safe default in place of an answer; ``backend_failed``: for want of a usable reply of
    the backend (false when the cause is on this side, e.g. a selector error)."""
    return RecoveryOutcome(SAFE_DEFAULT_ACTION, bounded_params(SAFE_DEFAULT_ACTION), f_max_n, backend, False, reason,
                           "fallback: safe default, same F_max", raw_reply=raw[:2000],
                           backend_failure=reason if backend_failed else None)


def validate_recovery_reply(raw: str, backend: str, f_max_n: float) -> RecoveryOutcome:
    """Parse and validate one raw reply; bound its params; overwrite ``keep_F_max_N``."""
    try:
        reply = json.loads(raw)
    except (json.JSONDecodeError, TypeError) as e:
        return safe_default(f_max_n, backend, f"malformed JSON: {e}", raw)
    try:
        validate(reply, RECOVERY_SCHEMA)
    except SchemaError as e:
        return safe_default(f_max_n, backend, f"schema: {e}", raw)
    action = str(reply["action"])
    if action not in MENU:  # the schema's enum says so too; kept as a second line
        return safe_default(f_max_n, backend, f"action {action!r} is off the menu", raw)
    notes: list[str] = []
    asked = {k: float(v) for k, v in reply["params"].items()}
    params = bounded_params(action, asked)
    for name, value in asked.items():
        if name not in params:
            notes.append(f"param {name!r} does not belong to {action}: ignored")
        elif params[name] != value:
            notes.append(f"param {name}={value:g} outside its bounds: clamped to {params[name]:g}")
    keep = reply["keep_F_max_N"]
    if keep != f_max_n:
        notes.append(f"keep_F_max_N {keep!r} overwritten with {f_max_n:g}")
    return RecoveryOutcome(action, params, f_max_n, backend, not notes, "; ".join(notes) or None,
                           str(reply["rationale"])[:500], raw_reply=raw[:2000], notes=notes)


class RecoverySelector:
    """Asks a text backend to pick the recovery of one failure."""

    baseline = False

    def __init__(self, backend: Backend) -> None:
        self.backend = backend
        self.name = backend.name

    def select(self, request: RecoveryRequest, *, deadline: float | None = None) -> RecoveryOutcome:
        """The outcome of ``request``; ``deadline``: when the answer is due (time.monotonic() [s])."""
        prompt = recovery_prompt(request.as_prompt_dict())
        t0 = time.monotonic()
        try:
            if deadline is not None and t0 >= deadline:
                raise BackendError(f"not asked: the answer was due {t0 - deadline:.3g} s ago")
            raw = self.backend.complete(prompt, RECOVERY_SCHEMA, "recovery", deadline=deadline)
            outcome = validate_recovery_reply(raw, self.backend.name, request.f_max_n)
        except BackendError as e:
            outcome = safe_default(request.f_max_n, self.backend.name, f"backend: {e}")
        outcome = replace(outcome, keep_F_max_N=request.f_max_n, escalate_f_max_n=None,
                          signature_text=request.signature.token(request.failure), prompt_version=prompt.tag,
                          latency_s=round(time.monotonic() - t0, 4))
        if outcome.fallback_reason:
            log.warning("recovery from %s: %s", self.backend.name, outcome.fallback_reason)
        return outcome
