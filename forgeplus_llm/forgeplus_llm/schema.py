"""JSON schemas of the two LLM replies, and the validator we always apply ourselves.

Servers enforce schemas unevenly (llama.cpp ignores number bounds; some servers ignore
the schema entirely), so every reply is parsed and checked here whatever the server
promised. The validator covers the subset these schemas use: objects with required
and optional properties, no extra keys, numbers, strings, enums, fixed-length arrays.
Number bounds and string lengths are not checked here: the budget setter and the
recovery selector range-check and clamp the values themselves.
"""
from __future__ import annotations

import math
from typing import Any

from forgeplus_control.clamp import GLOBAL_CAP_N
from forgeplus_control.primitives import MENU, PARAM_BOUNDS

__all__ = ["BUDGET_SCHEMA", "RECOVERY_SCHEMA", "SchemaError", "validate"]

# Bounds the reply's length for servers that build a grammar from the schema (a small
# model otherwise rambles into the token limit); we truncate longer ones, not reject.
RATIONALE_MAX_CHARS = 100
_PARAM_NAMES = sorted({p for bounds in PARAM_BOUNDS.values() for p in bounds})

BUDGET_SCHEMA: dict[str, Any] = {
    "type": "object",
    "properties": {
        "F_max_N": {"type": "number", "exclusiveMinimum": 0, "maximum": GLOBAL_CAP_N},
        "F_max_per_axis_N": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3},
        "confidence": {"type": "number", "minimum": 0, "maximum": 1},
        "rationale": {"type": "string", "maxLength": RATIONALE_MAX_CHARS},
    },
    "required": ["F_max_N", "confidence", "rationale"],
    "additionalProperties": False,
}

RECOVERY_SCHEMA: dict[str, Any] = {
    "type": "object",
    "properties": {
        "action": {"type": "string", "enum": list(MENU)},
        "params": {
            "type": "object",
            "properties": {name: {"type": "number"} for name in _PARAM_NAMES},
            "additionalProperties": False,
        },
        "keep_F_max_N": {"type": "number"},
        "rationale": {"type": "string", "maxLength": RATIONALE_MAX_CHARS},
    },
    "required": ["action", "params", "keep_F_max_N", "rationale"],
    "additionalProperties": False,
}


class SchemaError(ValueError):
    """A reply that does not fit its schema; the message says where and why."""


def validate(value: object, schema: dict[str, Any], path: str = "reply") -> None:
    """Raise :class:`SchemaError` unless ``value`` fits ``schema``."""
    kind = schema.get("type")
    if kind == "object":
        if not isinstance(value, dict):
            raise SchemaError(f"{path} must be an object, got {type(value).__name__}")
        props: dict[str, Any] = schema.get("properties", {})
        for name in schema.get("required", []):
            if name not in value:
                raise SchemaError(f"{path} lacks the field {name!r}")
        for name, inner in value.items():
            if name in props:
                validate(inner, props[name], f"{path}.{name}")
            elif schema.get("additionalProperties", True) is False:
                raise SchemaError(f"{path} has an unexpected field {name!r}; fields: {', '.join(props)}")
    elif kind == "number":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SchemaError(f"{path} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise SchemaError(f"{path} must be finite, got {value!r}")
    elif kind == "string":
        if not isinstance(value, str):
            raise SchemaError(f"{path} must be a string, got {value!r}")
    elif kind == "array":
        if not isinstance(value, list):
            raise SchemaError(f"{path} must be an array, got {value!r}")
        if not schema.get("minItems", 0) <= len(value) <= schema.get("maxItems", len(value)):
            raise SchemaError(f"{path} must have {schema.get('minItems')} items, got {len(value)}")
        for i, inner in enumerate(value):
            validate(inner, schema["items"], f"{path}[{i}]")
    if "enum" in schema and value not in schema["enum"]:
        raise SchemaError(f"{path} is {value!r}, not one of: {', '.join(map(str, schema['enum']))}")
