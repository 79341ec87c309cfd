"""Errors of the slow layer."""
from __future__ import annotations

from forgeplus_sim.errors import ForgeplusError

__all__ = ["LlmError", "BackendError", "InvariantViolation"]


class LlmError(ForgeplusError):
    """Bad input to the slow layer (unknown backend, malformed request)."""


class BackendError(LlmError):
    """A backend could not produce a reply (HTTP error, timeout, refusal, bad JSON).

    Never escapes the budget setter or the recovery selector: they turn it into a safe
    default and record ``fallback_reason``.
    """


class InvariantViolation(AssertionError):
    """A design invariant was broken (e.g. F_break reached the encoder). Always raised,
    also under ``python -O``."""
