"""What a sweep runs, as one typed value: the command line fills it, a preset's group is one.

:class:`SweepRequest` holds the cells (budget setters x selectors x grippers x classes x
faults), their episodes and first seed, the policy, the slow layer, and how the shards run.
Counts, seeds and times are checked when it is made; the names of the cells (which must fit
the task) when the sweep starts. Its :meth:`~SweepRequest.record` is the ``config`` of the
sweep's ``sweep.json`` (what ``--resume`` compares), and :meth:`~SweepRequest.command` the
command line that asks for the same sweep.
"""
from __future__ import annotations

import os
import shlex
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from forgeplus_control.episode import episode_default

__all__ = ["CELL_OPTIONS", "LIST_OPTIONS", "SweepRequest"]

# the options that say which cells a sweep runs (a preset's groups set them)
CELL_OPTIONS = ("task", "gripper", "object_class", "disturbance", "recovery", "budget", "episodes", "flow", "step_cap_s")
LIST_OPTIONS = ("gripper", "object_class", "disturbance", "recovery", "budget")  # the cells' axes: several values


class SweepRequest(BaseModel):
    """One sweep. Defaults are the command line's."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    # the preset whose group this is (None: a sweep of its own); recorded, not acted on
    preset: str | None = None
    scale: str = "standard"
    # the cells
    task: str = "gear"
    gripper: tuple[str, ...] = ("franka_hand",)
    object_class: tuple[str, ...] = ("abs_gear",)
    disturbance: tuple[str, ...] = ("slip",)
    recovery: tuple[str, ...] = ("supervisor",)
    budget: tuple[str, ...] = ("supervisor",)
    episodes: int = Field(default=4, ge=1)  # per cell
    seed: int = Field(default=0, ge=0)  # episode i of a cell has seed + i
    flow: str = "pinned"
    step_cap_s: float = Field(default=episode_default("step_cap_s"), gt=0.0)
    quick: bool = False  # the cells are the small sweep of ./dev main
    # the policy and the slow layer
    policy: str = "learned"
    backend: str = "reasoned"
    base_url: str | None = None
    model: str | None = None
    decision_timeout_s: float = Field(default=episode_default("decision_timeout_s"), gt=0.0)
    llm_timeout_s: float | None = Field(default=None, gt=0.0)
    # how it ends
    strict_backend: bool = False
    oracle: bool = False
    out: Path = Path("results/sweep")
    # how the shards run (the episodes are the same whichever)
    graph: Literal["composed", "split"] = "composed"
    workers: int = Field(default_factory=lambda: os.cpu_count() or 1, ge=1)
    ray: str | None = None
    ray_node_ip: str = "127.0.0.1"
    shard_size: int = Field(default=0, ge=0)
    retries: int = Field(default=2, ge=0)
    restarts: int = Field(default=2, ge=0)
    resume: bool = False
    overwrite: bool = False

    def record(self) -> dict[str, Any]:
        """The request as ``sweep.json`` records it (lists and strings, the options' names)."""
        return self.model_dump(mode="json")

    def command(self) -> list[str]:
        """The sweep's command-line words that ask for this request (its options that differ
        from their defaults)."""
        words: list[str] = []
        defaults = SweepRequest()
        for name in type(self).model_fields:
            value, default = getattr(self, name), getattr(defaults, name)
            if value == default:
                continue
            flag = "--" + name.replace("_", "-")
            if isinstance(value, bool):
                words.append(flag)
            elif isinstance(value, tuple):
                words += [flag, *map(str, value)]
            else:
                words += [flag, f"{value:g}" if isinstance(value, float) else str(value)]
        return words

    def shell(self) -> str:
        return shlex.join(self.command())
