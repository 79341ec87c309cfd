"""Exceptions of forgeplus_bringup."""
from __future__ import annotations

from forgeplus_sim.errors import ForgeplusError
from forgeplus_sim.transport.exit_codes import NO_SPACE_EXIT_CODE, NOT_PERMITTED_EXIT_CODE, STORAGE_EXIT_CODES

__all__ = ["BringupError", "EpisodeMismatch", "NodeDied", "SharedDomain"]

_MEANING: dict[int | None, str] = {NO_SPACE_EXIT_CODE: ": a write failed for space",
                                   NOT_PERMITTED_EXIT_CODE: ": a write failed for permission"}


class BringupError(ForgeplusError, ValueError):
    """A graph that cannot be configured or started as asked (the message says why)."""


class NodeDied(ForgeplusError, RuntimeError):
    """A node of the graph whose process is gone while the graph was in use: the
    infrastructure failed, not the policy. ``nodes`` maps each dead node to its exit code;
    ``storage``, those of them that stopped because a write failed for space or permission
    (exit code 74 or 77, :mod:`forgeplus_sim.transport.exit_codes`): not worth a restart."""

    def __init__(self, nodes: dict[str, int | None], log_dir: str, during: str) -> None:
        self.nodes = dict(nodes)
        self.log_dir = log_dir
        self.storage: dict[str, int] = {name: code for name, code in self.nodes.items()
                                        if code is not None and code in STORAGE_EXIT_CODES}
        codes = ", ".join(f"{name} (exit code {code}{_MEANING.get(code, '')})" for name, code in self.nodes.items())
        super().__init__(f"node(s) {codes} died {during}; logs in {log_dir}")


class EpisodeMismatch(ForgeplusError, RuntimeError):
    """An answer, a record or a verdict that is not the episode asked for (another run id, seed,
    graph or cell): never a result. The infrastructure failed (e.g. two graphs on one domain)."""


class SharedDomain(EpisodeMismatch):
    """Another graph publishes on this graph's DDS domain: what the graph recorded or answered
    may be the other's. ``topics``: the graph's topics with more than one publisher."""

    def __init__(self, domain_id: int, topics: dict[str, int], foreign: list[str]) -> None:
        self.domain_id, self.topics = domain_id, dict(topics)
        counts = ", ".join(f"{t} has {n} publishers" for t, n in self.topics.items())
        super().__init__(f"another graph is on ROS domain {domain_id} ({counts}; nodes there: "
                         f"{', '.join(foreign) or 'not yet discovered'}): the episode is not taken")
