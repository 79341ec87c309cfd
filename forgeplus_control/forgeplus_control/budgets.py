"""Per-class budgets: the paper's identity-derived ceilings, the gate's defaults.

FORGE-plus (sections 4.1 and 5.3): fragile ABS gear about 10 N, steel gear 100 N,
glass bottle 8.8 N. The robust bottle has no published budget; 100 N is used, as for
the robust gear. The budget setter of the slow layer replaces these; its fail-safe
ceiling for a part it cannot classify is the most fragile class's (:data:`MOST_FRAGILE_BUDGET_N`).
"""
from __future__ import annotations

from .errors import ControlError

__all__ = ["BRITTLE_BUDGET_N", "DEFAULT_BUDGET_N", "FRAGILE_BUDGET_N", "MOST_FRAGILE_BUDGET_N",
           "ROBUST_BUDGET_N", "default_budget_n"]

BRITTLE_BUDGET_N = 8.8  # fragile and brittle (glass): the glass bottle
FRAGILE_BUDGET_N = 10.0  # fragile thin-walled polymer: the ABS gear
ROBUST_BUDGET_N = 100.0  # robust: the steel gear, the polymer bottle

DEFAULT_BUDGET_N: dict[str, float] = {
    "abs_gear": FRAGILE_BUDGET_N,
    "steel_gear": ROBUST_BUDGET_N,
    "glass_bottle": BRITTLE_BUDGET_N,
    "robust_bottle": ROBUST_BUDGET_N,
}
MOST_FRAGILE_BUDGET_N = min(DEFAULT_BUDGET_N.values())


def default_budget_n(object_class: str) -> float:
    if object_class not in DEFAULT_BUDGET_N:
        raise ControlError(
            f"no default budget for object class {object_class!r}; classes: {', '.join(sorted(DEFAULT_BUDGET_N))}"
        )
    return DEFAULT_BUDGET_N[object_class]
