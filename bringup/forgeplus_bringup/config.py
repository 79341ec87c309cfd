"""A graph's configuration: a pydantic model whose every field is checked when it is made
(unknown keys, types, ranges, the valid choices, the task's disturbances and classes), and
its YAML form; errors name the field, the value and what it may be."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import ConfigDict, Field, ValidationError, model_validator

from forgeplus_control.clamp import GLOBAL_CAP_N
from forgeplus_control.episode import EpisodeSettings
from forgeplus_control.primitives import RECOVERIES
from forgeplus_llm.baselines import SUPERVISOR_BACKENDS
from forgeplus_sim.catalog import classes_for_task
from forgeplus_sim.config import DISTURBANCES
from forgeplus_sim.transport.params import CellParameters, validation_errors

from .errors import BringupError

__all__ = ["GraphConfig", "load_config"]


class GraphConfig(CellParameters, EpisodeSettings):
    """A graph's configuration: the cell (its nodes' own cell parameters), how its episodes run
    (:class:`forgeplus_control.episode.EpisodeSettings`, declared there alone), the policy, the
    slow layer, the run. Every field is checked when it is made (unknown fields, types, ranges,
    the valid choices), and an error names the field, the value and what it may be."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False)

    policy: str = "learned"  # the registered checkpoint of the cell; expert; or a checkpoint path
    recovery: Literal[RECOVERIES] = "supervisor"  # type: ignore[valid-type]  # the control node's
    backend: Literal[SUPERVISOR_BACKENDS] = "reasoned"  # type: ignore[valid-type]
    backend_options: dict[str, Any] = Field(default_factory=dict)  # base_url, model, timeout_s, retries
    f_max: float = Field(default=0.0, ge=0.0, le=GLOBAL_CAP_N)  # 0: the class budget
    out_dir: str = "results/graph"  # bags and episodes.jsonl
    log_dir: str = ""  # per-node logs; empty: <out_dir>/logs
    domain_id: int = Field(default=-1, ge=-1, le=232)  # -1: one of its own
    compose: bool = False  # sim, control and evaluator in one process (the supervisor apart)
    realtime_latency_ticks: int = Field(default=1, ge=0)  # real time: how old a command may be (forgeplus_sim.realtime)

    @model_validator(mode="after")
    def _consistent(self) -> GraphConfig:
        if self.disturbance not in DISTURBANCES[self.task]:
            raise ValueError(f"disturbance {self.disturbance!r} is not one of {', '.join(DISTURBANCES[self.task])} "
                             f"for the {self.task}")
        classes = classes_for_task(self.task)
        if self.object_class and self.object_class not in classes:
            raise ValueError(f"object_class {self.object_class!r} is not one of {', '.join(classes)} for the {self.task}")
        if self.compose and self.clock == "realtime":
            raise ValueError("the real-time clock runs on the split graph (compose: false): composed, the "
                             "control node steps the shared world itself")
        return self


def load_config(path: Path) -> GraphConfig:
    raw = yaml.safe_load(Path(path).read_text()) or {}
    if not isinstance(raw, dict):
        raise BringupError(f"{path}: a graph configuration is a mapping")
    try:
        return GraphConfig(**raw)
    except ValidationError as err:
        raise BringupError(f"{path}: {validation_errors(err, GraphConfig, 'key')}") from err
