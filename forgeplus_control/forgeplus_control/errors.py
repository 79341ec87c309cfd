"""Exceptions of forgeplus_control."""
from __future__ import annotations

from forgeplus_sim.errors import ForgeplusError

__all__ = ["ControlError", "PolicyError"]


class ControlError(ForgeplusError):
    """Root of every error raised by forgeplus_control."""


class PolicyError(ControlError):
    """A policy that cannot be loaded or used."""
