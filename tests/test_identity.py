"""The identity schema: one strict owner of what an identity may say, with errors that name
the field and its valid choices."""
from __future__ import annotations

import json

import pytest

from forgeplus_sim import IdentityError, load_catalog, parse_identity
from forgeplus_sim.identity import FRAGILITY_CLASSES, IDENTITY_FIELDS

GEAR = {"name": "medium spur gear", "material": "ABS plastic", "class": "fragile", "nominal_mass_kg": 0.024,
        "geometry_tags": ["thin_wall", "press_fit"]}


def test_a_full_identity_round_trips_through_as_dict():
    ident = parse_identity(GEAR, task="gear", object_class="abs_gear")
    assert ident.fragility_class == "fragile" and ident.class_stated and ident.nominal_mass_kg == 0.024
    again = parse_identity(json.loads(json.dumps(ident.as_dict())))
    assert again == ident


def test_class_and_mass_are_optional_and_an_absent_class_reads_unknown():
    ident = parse_identity({"name": "gear", "material": "ABS"})
    assert ident.fragility_class == "unknown" and not ident.class_stated and ident.nominal_mass_kg is None
    assert "class" not in ident.as_dict() and "nominal_mass_kg" not in ident.as_dict()
    assert ident.object_class == "unnamed"


def test_the_issue_case_names_both_fields_and_the_valid_choices():
    raw = {"name": "spur gear", "material": "ABS", "class": "abs_gear", "tags": ["thin_wall"]}
    with pytest.raises(IdentityError, match=r"unknown field\(s\) 'tags' \(did you mean 'geometry_tags'\?\)") as err:
        parse_identity(raw)
    message = str(err.value)
    assert "'class' is 'abs_gear'; valid choices: fragile, robust, unknown" in message
    assert f"valid fields: {', '.join(IDENTITY_FIELDS)}" in message


@pytest.mark.parametrize("raw, match", [
    ({"name": "g", "material": "ABS", "nominal_mass_kg": "0.02"}, r"'nominal_mass_kg' must be of type number"),
    ({"name": "g", "material": "ABS", "nominal_mass_kg": True}, r"'nominal_mass_kg' must be of type number"),
    ({"name": "g", "material": "ABS", "nominal_mass_kg": -1}, r"'nominal_mass_kg' must be a mass in \(0, 50\] kg"),
    ({"name": "g", "material": "ABS", "nominal_mass_kg": float("nan")}, r"finite mass"),
    ({"name": "g", "material": "ABS", "geometry_tags": "thin_wall"}, r"'geometry_tags' must be of type array"),
    ({"name": "g", "material": "ABS", "geometry_tags": [1]}, r"'geometry_tags.0' must be of type string"),
    ({"name": "g"}, r"lacks a required field: 'material'"),
    ({"name": "g", "material": "ABS", "class": None}, r"'class' is None; valid choices"),
    ({"name": "x" * 201, "material": "ABS"}, r"'name' is longer than 200 characters"),
    ([GEAR], r"must be a JSON object"),
])
def test_malformed_identities_name_the_field(raw, match):
    with pytest.raises(IdentityError, match=match):
        parse_identity(raw)


def test_a_stated_task_or_class_must_agree_with_the_request():
    with pytest.raises(IdentityError, match=r"'task' is 'bottle' but the request says 'gear'"):
        parse_identity({**GEAR, "task": "bottle"}, task="gear")
    assert parse_identity({**GEAR, "task": "gear"}, task="gear").task == "gear"


def test_every_catalog_entry_fits_the_schema_with_a_definite_class():
    for key, ident in load_catalog().items():
        assert ident.object_class == key and ident.fragility_class in FRAGILITY_CLASSES[:2]
        assert parse_identity(ident.as_dict()) == ident
