"""Exceptions of forgeplus_train."""
from __future__ import annotations

from forgeplus_sim.errors import ForgeplusError

__all__ = ["TrainError"]


class TrainError(ForgeplusError):
    """Root of every error raised by forgeplus_train (a plan or a checkpoint it cannot train on)."""
