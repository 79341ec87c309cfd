"""Exceptions of forgeplus_bringup."""
from __future__ import annotations

from forgeplus_sim.errors import ForgeplusError

__all__ = ["BringupError"]


class BringupError(ForgeplusError, ValueError):
    """A graph that cannot be configured or started as asked (the message says why)."""
