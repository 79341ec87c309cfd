"""The recovery selector as the fast loop's decision hook.

The episode state machine of forgeplus_control calls the hook with a
``DecisionRequest`` (the failure, the attempt, the read-only F_max and the raw window);
this encodes the signature, asks the selector, and hands back a ``RecoveryDecision``
whose record carries everything the slow layer said. Whatever it holds, the loop keeps
its own F_max: only a decision marked as a press_harder escalation, in an episode that
allows escalation, can change it.
"""
from __future__ import annotations

from typing import Protocol

from forgeplus_control.episode import DecisionRequest, RecoveryDecision, RecoveryHook

from .recovery import RecoveryOutcome, RecoveryRequest
from .signature import ForceSignature, SignalHistory, SignatureEncoder

__all__ = ["Selector", "encode_request", "selector_hook"]


class Selector(Protocol):
    name: str
    baseline: bool

    def select(self, request: RecoveryRequest) -> RecoveryOutcome: ...


def encode_request(request: DecisionRequest, encoder: SignatureEncoder, task: str) -> ForceSignature:
    """The signature of a decision request's raw window (the encoder guards against F_break)."""
    raw = request.raw
    history = SignalHistory(raw.ft_force_n, raw.height_above_target_m, raw.grip_tilt_deg, raw.ctrl_dt_s)
    return encoder.encode(history, {"task": task, "failure": request.failure})


def selector_hook(selector: Selector, task: str, k_max: int, encoder: SignatureEncoder | None = None) -> RecoveryHook:
    enc = SignatureEncoder() if encoder is None else encoder

    def hook(request: DecisionRequest) -> RecoveryDecision:
        signature = encode_request(request, enc, task)
        ask = RecoveryRequest(task, request.failure, request.attempt, k_max, request.f_max_n, signature,
                              tuple(request.previous))
        outcome = selector.select(ask)
        return RecoveryDecision(outcome.action, dict(outcome.params), source=outcome.backend,
                                escalate_f_max_n=outcome.escalate_f_max_n, record=outcome.as_dict())

    return hook
