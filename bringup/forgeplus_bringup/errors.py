"""Exceptions of forgeplus_bringup."""
from __future__ import annotations

from forgeplus_sim.errors import ForgeplusError

__all__ = ["BringupError", "NodeDied"]


class BringupError(ForgeplusError, ValueError):
    """A graph that cannot be configured or started as asked (the message says why)."""


class NodeDied(ForgeplusError, RuntimeError):
    """A node of the graph whose process is gone while the graph was in use: the
    infrastructure failed, not the policy. ``nodes`` maps each dead node to its exit code."""

    def __init__(self, nodes: dict[str, int | None], log_dir: str, during: str) -> None:
        self.nodes = dict(nodes)
        codes = ", ".join(f"{name} (exit code {code})" for name, code in self.nodes.items())
        super().__init__(f"node(s) {codes} died {during}; logs in {log_dir}")
