"""The recovery selector: a failure's signature in, one bounded menu action out.

``F_max`` is an input the backend can only echo: ``keep_F_max_N`` is overwritten with
the original value whatever comes back, and no outcome of this module carries a higher
ceiling (only the labelled ``press_harder`` baseline in :mod:`.baselines` may). Anything
off the menu, malformed, late or refused becomes the safe default, a benign lift and
re-approach that never adds force, with the reason recorded.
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

__all__ = ["SAFE_DEFAULT_ACTION", "RecoveryRequest", "RecoveryOutcome", "RecoverySelector", "validate_recovery_reply"]

log = logging.getLogger(__name__)

SAFE_DEFAULT_ACTION = SAFE_ACTION  # lift and retry under the same F_max (the fast loop's own default)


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

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def safe_default(f_max_n: float, backend: str, reason: str, raw: str = "") -> RecoveryOutcome:
    return RecoveryOutcome(SAFE_DEFAULT_ACTION, bounded_params(SAFE_DEFAULT_ACTION), f_max_n, backend, False, reason,
                           "fallback: safe default, same F_max", raw_reply=raw[:2000])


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

    def select(self, request: RecoveryRequest) -> RecoveryOutcome:
        prompt = recovery_prompt(request.as_prompt_dict())
        t0 = time.monotonic()
        try:
            raw = self.backend.complete(prompt, RECOVERY_SCHEMA, "recovery")
            outcome = validate_recovery_reply(raw, self.backend.name, request.f_max_n)
        except BackendError as e:
            outcome = safe_default(request.f_max_n, self.backend.name, f"backend: {e}")
        outcome = replace(outcome, keep_F_max_N=request.f_max_n, escalate_f_max_n=None,
                          signature_text=request.signature.token(request.failure), prompt_version=prompt.tag,
                          latency_s=round(time.monotonic() - t0, 4))
        if outcome.fallback_reason:
            log.warning("recovery from %s: %s", self.backend.name, outcome.fallback_reason)
        return outcome
