"""Comparing episode records across runs: what identifies a run (a request's ``run_id``, a
graph's ``graph_id``: new each time) is left out, what was measured is kept."""
from __future__ import annotations

IDENTITY = frozenset({"run_id", "graph_id"})

__all__ = ["IDENTITY", "measured"]


def measured(value: object) -> object:
    """An episode record (or part of one, at any depth) without the keys of :data:`IDENTITY`."""
    if isinstance(value, dict):
        return {k: measured(v) for k, v in value.items() if k not in IDENTITY}
    if isinstance(value, list):
        return [measured(v) for v in value]
    return value
