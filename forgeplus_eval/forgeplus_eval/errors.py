"""Exceptions of forgeplus_eval."""
from __future__ import annotations

from forgeplus_sim.errors import ForgeplusError

__all__ = ["EvalError"]


class EvalError(ForgeplusError):
    """Root of every error raised by forgeplus_eval."""
