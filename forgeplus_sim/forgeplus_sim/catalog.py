"""The object catalog: identities (never fragility) of every object class.

Each entry is checked against the identity schema (:mod:`forgeplus_sim.identity`) and
must state its task, its mass (also the simulated body's) and its class (fragile or
robust): the catalog is what the system knows for sure.
"""
from __future__ import annotations

from functools import cache
from importlib import resources

import yaml

from .errors import ConfigError, UnknownNameError
from .identity import IdentityError, ObjectIdentity, parse_identity

__all__ = ["ObjectIdentity", "load_catalog", "object_identity", "classes_for_task"]


@cache
def load_catalog() -> dict[str, ObjectIdentity]:
    """All object classes of the shipped catalog, by class name."""
    text = resources.files(__package__).joinpath("data/catalog.yaml").read_text()
    raw = yaml.safe_load(text)
    out: dict[str, ObjectIdentity] = {}
    for key, entry in raw["objects"].items():
        try:
            identity = parse_identity(entry, object_class=str(key))
        except IdentityError as err:
            raise ConfigError(f"catalog entry {key!r} is malformed: {err}") from err
        if not identity.task or identity.fragility_class not in ("fragile", "robust") or identity.nominal_mass_kg is None:
            raise ConfigError(f"catalog entry {key!r} must state its task, its nominal mass and a class "
                              "(fragile or robust)")
        out[key] = identity
    return out


def object_identity(object_class: str) -> ObjectIdentity:
    """The identity of ``object_class``; raises :class:`UnknownNameError` listing the classes."""
    catalog = load_catalog()
    if object_class not in catalog:
        raise UnknownNameError("object class", object_class, sorted(catalog))
    return catalog[object_class]


def classes_for_task(task: str) -> tuple[str, ...]:
    """Object classes of one task, sorted."""
    return tuple(sorted(k for k, v in load_catalog().items() if v.task == task))
