"""JSON schemas of the two LLM replies, and their validation, which we always apply ourselves.

Servers enforce schemas unevenly (llama.cpp ignores number bounds; some servers ignore
the schema entirely), so every reply is parsed and checked here with ``jsonschema``
whatever the server promised, strictly: types, required fields, no extra keys, enums,
number ranges and lengths. A reply outside its schema is no reply: the budget setter and
the recovery selector fall back to their safe defaults and record why. What the schema
cannot say (a per-axis ceiling above the reply's own ``F_max_N``, a parameter that belongs
to another action, a recovery's ``keep_F_max_N``) they bound and overwrite themselves.
"""
from __future__ import annotations

import math
from typing import Any

import jsonschema

from forgeplus_control.clamp import GLOBAL_CAP_N
from forgeplus_control.primitives import MENU, PARAM_BOUNDS

from .errors import LlmError

__all__ = ["BUDGET_SCHEMA", "RECOVERY_SCHEMA", "SchemaError", "validate"]

# Bounds the reply's length for servers that build a grammar from the schema (a small
# model otherwise rambles into the token limit); the reasoned backend's longest is 194.
RATIONALE_MAX_CHARS = 300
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


class SchemaError(LlmError, ValueError):
    """A reply that does not fit its schema; the message says where and why."""


_VALIDATORS = {id(schema): jsonschema.Draft202012Validator(schema) for schema in (BUDGET_SCHEMA, RECOVERY_SCHEMA)}


def validate(value: object, schema: dict[str, Any], path: str = "reply") -> None:
    """Raise :class:`SchemaError` unless ``value`` fits ``schema`` (JSON Schema 2020-12, all of
    it: types, required and unexpected fields, enums, number ranges, lengths); numbers must
    also be finite (JSON has no NaN, Python's parser lets it through)."""
    validator = _VALIDATORS.get(id(schema)) or jsonschema.Draft202012Validator(schema)
    error = jsonschema.exceptions.best_match(validator.iter_errors(value))
    if error is not None:
        where = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in error.absolute_path)
        raise SchemaError(f"{path}{where}: {_explain(error)}")
    bad = _non_finite(value)
    if bad is not None:
        raise SchemaError(f"{path}{bad} must be finite")


def _explain(failed: jsonschema.ValidationError) -> str:
    error: Any = failed  # its attributes are typed as possibly unset; a raised error has them all
    if error.validator == "required":
        missing = [name for name in error.validator_value if name not in error.instance]
        return f"lacks the field {missing[0]!r}"
    if error.validator == "additionalProperties":
        allowed = error.schema.get("properties", {})
        extra = [name for name in error.instance if name not in allowed]
        return f"has an unexpected field {extra[0]!r}; fields: {', '.join(allowed)}"
    if error.validator == "enum":
        return f"{error.instance!r} is not one of: {', '.join(map(str, error.validator_value))}"
    if error.validator == "type" and error.validator_value == "number":
        return f"must be a number, got {error.instance!r}"
    return str(error.message)


def _non_finite(value: object, where: str = "") -> str | None:
    """Where the first NaN or infinity in ``value`` is, if any."""
    if isinstance(value, float) and not math.isfinite(value):
        return where
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, inner in items:
        found = _non_finite(inner, f"{where}[{key}]" if isinstance(key, int) else f"{where}.{key}")
        if found is not None:
            return found
    return None
