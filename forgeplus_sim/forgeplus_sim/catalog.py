"""The object catalog: identities (never fragility) of every object class."""
from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from importlib import resources

import yaml

from .errors import ConfigError, UnknownNameError

__all__ = ["ObjectIdentity", "load_catalog", "object_identity", "classes_for_task"]


@dataclass(frozen=True)
class ObjectIdentity:
    """What an object is, as text the slow layer may read: no breaking force here."""

    object_class: str
    task: str
    name: str
    material: str
    fragility_class: str  # "fragile" or "robust": the catalog's word, not a number
    nominal_mass_kg: float
    geometry_tags: tuple[str, ...]

    @classmethod
    def from_dict(cls, raw: dict[str, object], *, task: str = "gear", object_class: str = "") -> ObjectIdentity:
        """An identity from :meth:`as_dict`'s keys (missing ones read as empty; ``task`` and
        ``object_class`` as given, the class falling back to the name)."""
        tags = raw.get("geometry_tags", [])
        return cls(
            object_class=str(raw.get("object_class", object_class or raw.get("name", "unnamed"))),
            task=str(raw.get("task", task)),
            name=str(raw.get("name", "")),
            material=str(raw.get("material", "")),
            fragility_class=str(raw.get("class", "")),
            nominal_mass_kg=float(raw.get("nominal_mass_kg", 0.0) or 0.0),  # type: ignore[arg-type]
            geometry_tags=tuple(str(t) for t in tags) if isinstance(tags, list) else (str(tags),),
        )

    def as_dict(self) -> dict[str, object]:
        return {
            "object_class": self.object_class,
            "task": self.task,
            "name": self.name,
            "material": self.material,
            "class": self.fragility_class,
            "nominal_mass_kg": self.nominal_mass_kg,
            "geometry_tags": list(self.geometry_tags),
        }


@cache
def load_catalog() -> dict[str, ObjectIdentity]:
    """All object classes of the shipped catalog, by class name."""
    text = resources.files(__package__).joinpath("data/catalog.yaml").read_text()
    raw = yaml.safe_load(text)
    out: dict[str, ObjectIdentity] = {}
    for key, entry in raw["objects"].items():
        try:
            out[key] = ObjectIdentity(
                object_class=key,
                task=str(entry["task"]),
                name=str(entry["name"]),
                material=str(entry["material"]),
                fragility_class=str(entry["class"]),
                nominal_mass_kg=float(entry["nominal_mass_kg"]),
                geometry_tags=tuple(str(t) for t in entry["geometry_tags"]),
            )
        except (KeyError, TypeError, ValueError) as err:
            raise ConfigError(f"catalog entry {key!r} is malformed: {err}") from err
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
