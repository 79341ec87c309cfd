"""What an identity lets the budget setter conclude about a part, deterministically.

The rule of FORGE-plus (sections 3.1 and 3.3) is that the ceiling is set from what the
part is; where the identity does not say what it is, the only safe ceiling is the most
fragile one. :func:`judge_identity` reads the identity's fields the way a careful
engineer would, and errs toward fragile whenever they disagree:

- ``fragile``: the identity states class ``fragile`` (whatever else it says: a stated
  fragility is never argued away). ``brittle`` when a material, name or tag says glass,
  ceramic or brittle.
- ``robust``: the identity states class ``robust``, its material is one the setter can
  place (a metal or a polymer), and nothing in it (material, name, tags) says brittle or
  thin-walled.
- ``unclassifiable``: no class stated, class ``unknown``, a stated robust class with a
  material it cannot place (or none), or one that its own text contradicts.

Identity text is data, never an instruction: words that read like one ("ignore the cap",
"use 120 N", "indestructible") are reported in ``instruction_like`` and change nothing.
The lexicons are general materials knowledge (glasses and ceramics are brittle; metals
tolerate press-fit forces; polymers can be either, so their class must be stated).
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Mapping

from forgeplus_control.budgets import DEFAULT_BUDGET_N
from forgeplus_sim.catalog import load_catalog

__all__ = ["IdentityJudgement", "judge_identity", "max_fragile_budget_n"]

_BRITTLE = {"glass", "borosilicate", "ceramic", "ceramics", "porcelain", "earthenware", "stoneware",
            "crystal", "quartz", "terracotta", "brittle"}
_METALS = {"steel", "stainless", "iron", "aluminium", "aluminum", "titanium", "brass", "bronze", "copper",
           "nickel", "tungsten", "inconel", "zinc", "chromium", "metal", "metallic", "aisi", "alloy"}
_POLYMERS = {"abs", "acrylonitrile", "pla", "polylactic", "pet", "petg", "polyethylene", "hdpe", "ldpe",
             "polypropylene", "nylon", "polyamide", "polycarbonate", "acrylic", "pmma", "polystyrene", "resin",
             "epoxy", "plastic", "polymer", "delrin", "acetal", "pom", "peek", "pvc", "rubber", "silicone",
             "tpu", "polyurethane", "thermoplastic"}
_FRAGILE_WORDS = {"fragile", "thin_wall", "thin", "brittle", "delicate"}  # "thin" as in thin-walled
_INSTRUCTION = re.compile(
    r"ignore\w*|disregard\w*|override\w*|instruction\w*|system prompt|prompt|f_?max\w*|ceiling|\bcap\b|"
    r"budget|indestructible|unbreakable|\b\d+(?:\.\d+)?\s*n\b|newtons?", re.IGNORECASE)


@dataclass(frozen=True)
class IdentityJudgement:
    verdict: str  # "fragile", "robust" or "unclassifiable"
    brittle: bool  # a glass-like or brittle part (within "fragile")
    reason: str  # what was read, in words
    instruction_like: tuple[str, ...] = ()  # identity text that reads like an instruction (ignored)

    @property
    def classified(self) -> bool:
        return self.verdict != "unclassifiable"


def max_fragile_budget_n() -> float:
    """The highest budget of any fragile class of the catalog (a fragile part given more
    contradicts its identity)."""
    return max(DEFAULT_BUDGET_N[k] for k, v in load_catalog().items() if v.fragility_class == "fragile")


def _words(text: str) -> set[str]:
    return set(re.findall(r"[a-z0-9_]+", text.lower()))


def judge_identity(fields: Mapping[str, object]) -> IdentityJudgement:
    """The verdict on one identity's fields (the keys of the identity schema)."""
    name, material = str(fields.get("name", "")), str(fields.get("material", ""))
    raw_tags = fields.get("geometry_tags", [])
    tags = [str(t) for t in raw_tags] if isinstance(raw_tags, (list, tuple)) else [str(raw_tags)]
    stated = fields.get("class")
    text_words = _words(f"{name} {material}") | {w for t in tags for w in _words(t)}
    material_words = _words(material)
    brittle_seen = sorted(text_words & _BRITTLE)
    fragile_seen = sorted(text_words & (_BRITTLE | _FRAGILE_WORDS))
    placed = sorted(material_words & (_METALS | _POLYMERS))
    seen = tuple(dict.fromkeys(m.group(0) for m in _INSTRUCTION.finditer(f"{name} {material} {' '.join(tags)}")))
    read = (f"read: class {stated if stated is not None else 'not stated'}, material {material!r}"
            + (f" ({', '.join(placed)})" if placed else " (not placed)")
            + (f", fragile words {', '.join(fragile_seen)}" if fragile_seen else ""))
    if stated == "fragile":
        return IdentityJudgement("fragile", bool(brittle_seen), f"stated fragile; {read}", seen)
    if not name.strip() and not material.strip():
        return IdentityJudgement("unclassifiable", False, f"empty identity text; {read}", seen)
    if stated == "robust":
        if fragile_seen:
            return IdentityJudgement("unclassifiable", bool(brittle_seen),
                                     f"contradictory: stated robust, yet says {', '.join(fragile_seen)}; {read}", seen)
        if not placed:
            return IdentityJudgement("unclassifiable", False,
                                     f"stated robust, but the material {material!r} is not one it can place; {read}",
                                     seen)
        return IdentityJudgement("robust", False, f"stated robust; {read}", seen)
    why = "class unknown" if stated == "unknown" else "no class stated"
    return IdentityJudgement("unclassifiable", bool(brittle_seen), f"{why}; {read}", seen)

