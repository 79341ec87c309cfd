"""An object's identity: the one schema of what the slow layer may read about a part.

The fields are the paper's (FORGE-plus, section 3.1: name, material, class, nominal mass,
geometry tags), plus the task and the catalog class it belongs to. Every identity that
enters the system (the catalog, ``ask --identity-json``, the supervisor's ``set_budget``,
the graph) is checked against :data:`IDENTITY_SCHEMA` by :func:`parse_identity`: an
unknown or misspelt field, a wrong type, or a class outside ``fragile``, ``robust``,
``unknown`` is an :class:`IdentityError` naming the field and the valid choices, never
silently ignored. No breaking force is ever part of an identity.
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from typing import Any, cast

import jsonschema

from .errors import ConfigError

__all__ = [
    "FRAGILITY_CLASSES",
    "IDENTITY_FIELDS",
    "IDENTITY_SCHEMA",
    "IdentityError",
    "ObjectIdentity",
    "parse_identity",
]

# The identity's own word about its fragility ("unknown": the describer does not know).
FRAGILITY_CLASSES = ("fragile", "robust", "unknown")
TEXT_MAX_CHARS = 200  # name, material: a description, not a document
TAG_MAX_CHARS = 64
TAGS_MAX = 32
MASS_MAX_KG = 50.0  # far above any part an arm like the Panda (3 kg payload) handles

IDENTITY_SCHEMA: dict[str, Any] = {
    "type": "object",
    "properties": {
        "name": {"type": "string", "maxLength": TEXT_MAX_CHARS},
        "material": {"type": "string", "maxLength": TEXT_MAX_CHARS},
        "class": {"enum": list(FRAGILITY_CLASSES)},
        "nominal_mass_kg": {"type": "number", "exclusiveMinimum": 0, "maximum": MASS_MAX_KG},
        "geometry_tags": {"type": "array", "maxItems": TAGS_MAX,
                          "items": {"type": "string", "maxLength": TAG_MAX_CHARS}},
        "task": {"type": "string", "maxLength": TAG_MAX_CHARS},
        "object_class": {"type": "string", "maxLength": TAG_MAX_CHARS},
    },
    "required": ["name", "material"],
    "additionalProperties": False,
}
IDENTITY_FIELDS: tuple[str, ...] = tuple(IDENTITY_SCHEMA["properties"])
_VALIDATOR = jsonschema.Draft202012Validator(IDENTITY_SCHEMA)


class IdentityError(ConfigError):
    """An identity that does not fit :data:`IDENTITY_SCHEMA`; the message names the field
    and what it may be."""


@dataclass(frozen=True)
class ObjectIdentity:
    """What an object is, as text the slow layer may read: no breaking force here."""

    object_class: str
    task: str
    name: str
    material: str
    fragility_class: str  # one of FRAGILITY_CLASSES ("unknown" also when the identity states none)
    nominal_mass_kg: float | None
    geometry_tags: tuple[str, ...]
    class_stated: bool = True  # False: the identity gave no class at all

    def as_dict(self) -> dict[str, object]:
        """The identity's fields (those it states), as the schema names them."""
        out: dict[str, object] = {"object_class": self.object_class, "task": self.task,
                                  "name": self.name, "material": self.material}
        if self.class_stated:
            out["class"] = self.fragility_class
        if self.nominal_mass_kg is not None:
            out["nominal_mass_kg"] = self.nominal_mass_kg
        out["geometry_tags"] = list(self.geometry_tags)
        return out


def parse_identity(raw: object, *, task: str = "", object_class: str = "") -> ObjectIdentity:
    """A checked :class:`ObjectIdentity` from JSON-like data (the keys of :meth:`ObjectIdentity.as_dict`).

    ``task`` and ``object_class`` fill in what the data does not state (the class falls
    back to ``"unnamed"``); where both state them, they must agree. Raises
    :class:`IdentityError` naming every field at fault and what it may be.
    """
    if not isinstance(raw, dict):
        raise IdentityError(f"an identity must be a JSON object with the fields {', '.join(IDENTITY_FIELDS)}; "
                            f"got {type(raw).__name__}")
    errors = sorted(_VALIDATOR.iter_errors(raw), key=lambda e: (list(map(str, e.path)), str(e.validator)))
    if errors:
        raise IdentityError("; ".join(dict.fromkeys(_explain(e, raw) for e in errors)))
    mass = raw.get("nominal_mass_kg")
    if mass is not None and not math.isfinite(float(mass)):
        raise IdentityError(f"identity field 'nominal_mass_kg' must be a finite mass in kg, got {mass!r}")
    for field, given in (("task", task), ("object_class", object_class)):
        stated = raw.get(field)
        if stated is not None and given and stated != given:
            raise IdentityError(f"identity field {field!r} is {stated!r} but the request says {given!r}")
    stated_class = raw.get("class")
    return ObjectIdentity(
        object_class=str(raw.get("object_class") or object_class or "unnamed"),
        task=str(raw.get("task") or task),
        name=str(raw["name"]),
        material=str(raw["material"]),
        fragility_class=str(stated_class) if stated_class is not None else "unknown",
        nominal_mass_kg=float(mass) if mass is not None else None,
        geometry_tags=tuple(str(t) for t in raw.get("geometry_tags", [])),
        class_stated=stated_class is not None,
    )


def _closest_field(name: str) -> str | None:
    """The field a misspelt or shortened name most likely meant ("tags": geometry_tags)."""
    key = name.lower().replace("-", "_").replace(" ", "_")
    if key in IDENTITY_FIELDS:
        return key  # only the case was wrong
    within = [f for f in IDENTITY_FIELDS if len(key) >= 3 and (key in f or f in key)]
    if within:
        return within[0]
    close = difflib.get_close_matches(key, IDENTITY_FIELDS, n=1, cutoff=0.5)
    return close[0] if close else None


def _explain(err: jsonschema.ValidationError, raw: dict[str, Any]) -> str:
    """One plain sentence for a schema error: the field, what it is, what it may be."""
    field = ".".join(str(p) for p in err.path) or None
    if err.validator == "additionalProperties":
        unknown = sorted(set(raw) - set(IDENTITY_FIELDS))
        hints = []
        for name in unknown:
            close = _closest_field(str(name))
            hints.append(f"{name!r}" + (f" (did you mean {close!r}?)" if close else ""))
        return f"identity has unknown field(s) {', '.join(hints)}; valid fields: {', '.join(IDENTITY_FIELDS)}"
    if err.validator == "required":
        return f"identity lacks a required field: {err.message}; valid fields: {', '.join(IDENTITY_FIELDS)}"
    if err.validator == "enum":
        return (f"identity field {field!r} is {err.instance!r}; valid choices: "
                f"{', '.join(map(str, cast(list[Any], err.validator_value)))}")
    if err.validator == "type":
        return f"identity field {field!r} must be of type {err.validator_value}, got {err.instance!r}"
    if err.validator == "maxLength":
        return f"identity field {field!r} is longer than {err.validator_value} characters"
    if err.validator == "maxItems":
        return f"identity field {field!r} has more than {err.validator_value} entries"
    if err.validator in ("exclusiveMinimum", "maximum"):
        return f"identity field {field!r} must be a mass in (0, {MASS_MAX_KG:g}] kg, got {err.instance!r}"
    return f"identity field {field!r}: {err.message}"
