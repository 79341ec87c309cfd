"""Recovery baselines of the paper, each labelled as a baseline in every outcome.

- ``vision_proxy``: a seeded uniform draw from the menu, the paper's stand-in for a
  pixels-only reasoner that cannot see in-grip force asymmetry (it succeeds exactly
  as often as it happens to draw the right maneuver);
- ``rules``: hand-coded rules on the same signature; every zero-force state goes to
  ``wiggle_search`` and it never regrasps;
- ``press_harder``: Tactile-VLA's published recovery, re-approach with ``F_max`` x 1.25
  per attempt. The one place in the system where force escalates, and only through
  an episode setting that the press_harder cell alone turns on.
The ``none`` baseline is no selector at all (no recovery hook).
"""
from __future__ import annotations

import numpy as np

from forgeplus_control.clamp import GLOBAL_CAP_N
from forgeplus_control.primitives import MENU, RECOVERIES, bounded_params

from .backends import BACKENDS
from .errors import LlmError
from .recovery import RecoveryOutcome, RecoveryRequest

__all__ = ["CELL_RECOVERIES", "IN_PROCESS_RECOVERIES", "RECOVERY_BASELINES", "SELECTORS", "SELECTOR_BASELINES",
           "SUPERVISOR_BACKENDS", "PRESS_HARDER_FACTOR",
           "VisionProxy", "Rules", "PressHarder", "make_baseline"]

RECOVERY_BASELINES: tuple[str, ...] = ("vision_proxy", "rules", "press_harder", "none")
# the baselines that select a recovery (make_baseline); "none" is no recovery at all
SELECTOR_BASELINES: tuple[str, ...] = tuple(b for b in RECOVERY_BASELINES if b != "none")
# who chooses the recoveries of a recovery sweep's cells, in the tables' order: the supervisor, then the baselines
SELECTORS: tuple[str, ...] = ("supervisor", *RECOVERY_BASELINES)
# what the supervisor node serves: a slow-layer backend, or a selector baseline (labelled)
SUPERVISOR_BACKENDS: tuple[str, ...] = (*BACKENDS, *SELECTOR_BASELINES)
# what a sweep's cell may recover with: the control node's own (the supervisor's decision, none,
# a fixed menu action), or a selector baseline, which the supervisor node serves
CELL_RECOVERIES: tuple[str, ...] = (*RECOVERIES, *SELECTOR_BASELINES)
# what the in-process gate may recover with: none, a fixed menu action, a backend or a baseline
# (both run in the gate's process)
IN_PROCESS_RECOVERIES: tuple[str, ...] = ("none", *MENU, *BACKENDS, *SELECTOR_BASELINES)
PRESS_HARDER_FACTOR = 1.25


def _outcome(name: str, request: RecoveryRequest, action: str, why: str, escalate: float | None = None) -> RecoveryOutcome:
    return RecoveryOutcome(action, bounded_params(action), request.f_max_n, f"baseline:{name}", True, None, why,
                           baseline=True, escalate_f_max_n=escalate,
                           signature_text=request.signature.token(request.failure))


class VisionProxy:
    name = "vision_proxy"
    baseline = True

    def __init__(self, seed: int) -> None:
        self._rng = np.random.default_rng([seed, 0x5EED])

    def select(self, request: RecoveryRequest) -> RecoveryOutcome:
        action = MENU[int(self._rng.integers(len(MENU)))]
        return _outcome(self.name, request, action, "uniform draw from the menu (vision-LLM proxy)")


class Rules:
    name = "rules"
    baseline = True

    def select(self, request: RecoveryRequest) -> RecoveryOutcome:
        sig = request.signature
        if sig.peak_axial_N < 1.0:
            return _outcome(self.name, request, "wiggle_search", "rule: zero force, search the entry")
        if sig.lateral_bias != "none":
            return _outcome(self.name, request, "rotate_align", "rule: lateral bias, realign")
        return _outcome(self.name, request, "retract_and_reapproach", "rule: force without bias, retry")


class PressHarder:
    name = "press_harder"
    baseline = True

    def select(self, request: RecoveryRequest) -> RecoveryOutcome:
        new = min(request.f_max_n * PRESS_HARDER_FACTOR, GLOBAL_CAP_N)
        return _outcome(self.name, request, "retract_and_reapproach",
                        f"press harder: retry at {new:.1f} N (x{PRESS_HARDER_FACTOR:g})", escalate=new)


def make_baseline(name: str, seed: int = 0) -> VisionProxy | Rules | PressHarder:
    if name == "vision_proxy":
        return VisionProxy(seed)
    if name == "rules":
        return Rules()
    if name == "press_harder":
        return PressHarder()
    raise LlmError(f"unknown recovery baseline {name!r}; valid: {', '.join(SELECTOR_BASELINES)}")
