"""A node's parameters as a typed model: every field of a pydantic model declared as a ROS
parameter (its default the field's), and what the node was started with checked against
the model; an error names the parameter, its value and what it may be."""
from __future__ import annotations

from typing import Literal, TypeVar

from pydantic import BaseModel, ConfigDict, ValidationError
from rclpy.node import Node

from ..config import FLOWS, GRIPPERS, TASKS
from ..errors import SimError

__all__ = ["CellParameters", "ParameterError", "declare_parameters", "validation_errors"]


class CellParameters(BaseModel):
    """The cell a node serves, as the sim and control nodes both take it."""

    model_config = ConfigDict(extra="forbid")

    task: Literal[TASKS] = "gear"  # type: ignore[valid-type]
    gripper: Literal[GRIPPERS] = "franka_hand"  # type: ignore[valid-type]
    object_class: str = ""  # empty: the task's fragile class
    flow: Literal[FLOWS] = "pinned"  # type: ignore[valid-type]
    disturbance: str = "none"  # of the task's (checked by the world's configuration)

Model = TypeVar("Model", bound=BaseModel)


class ParameterError(SimError, ValueError):
    """A node started with a parameter its model refuses."""


def declare_parameters(node: Node, model: type[Model]) -> Model:
    """``model``'s fields as ``node``'s parameters, validated."""
    values = {name: node.declare_parameter(name, field.default).value for name, field in model.model_fields.items()}
    try:
        return model(**values)
    except ValidationError as err:
        raise ParameterError(f"{node.get_name()}: {validation_errors(err, model, 'parameter', 'parameter ')}") from err


def validation_errors(err: ValidationError, model: type[BaseModel], kind: str, prefix: str = "") -> str:
    """A pydantic error of ``model`` as one line per problem: an unknown ``kind`` (key,
    parameter) with the valid ones, or the field (after ``prefix``), what is wrong with it and
    the value it was given, or what is wrong with the whole."""
    out = []
    for e in err.errors():
        name = ".".join(map(str, e["loc"]))
        if e["type"] == "extra_forbidden":
            out.append(f"unknown {kind} {name!r}; valid {kind}s: {', '.join(model.model_fields)}")
        elif not name:  # the model as a whole (a model validator)
            out.append(str(e["msg"]).removeprefix("Value error, "))
        else:
            out.append(f"{prefix}{name}: {str(e['msg']).removeprefix('Value error, ')} (got {e.get('input')!r})")
    return "; ".join(out)
