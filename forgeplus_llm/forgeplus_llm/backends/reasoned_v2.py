"""``reasoned_v2``: the reasoned chain's recovery, revised from what the signature showed the
oracle (issue 25; ``docs/findings-recovery.md`` section 4).

The oracle (:mod:`forgeplus_eval.oracle`) ran every menu action from every first decision
point of the fault suite with the first chain (``reasoned``, seeds 7200-7203) and tabled, by a
coarse class of the recorded signature, which actions ended seated without a break. Only what
a signature class shows was used here, never the fault family it came from: a selector sees
the signature and the attempts so far, nothing else.

One rule changed. From a contactless hover (no force, no descent) ``regrasp`` worked at 16 of
the 28 hover points, ``rotate_align`` at 8, ``retract_and_reapproach`` at none (the oracle's
table over the 136 first decision points branched of the suite's 400 gear episodes; the rule
was written when the first 10 had been, and the rest held it). The first chain answers a first
hover with ``retract_and_reapproach`` (an arm maneuver meant to tell a pose error from a grip
error) and regrasps only when the hover recurs; the maneuver never cured a hover, so it spends
an attempt and a detection window to learn nothing. ``reasoned_v2`` regrasps at the first
hover; if the hover survives a regrasp it levels the part (``rotate_align``), then falls back
to the first chain's order.

Everything else is the first chain's. A slip event means regrasp. From a jam whose axial force
rises without lateral bias, ``retract_and_reapproach`` worked at 20 of 63 points and
``wiggle_search`` at 22: no action stands out, and the signature does not tell those jams
apart (aim errors, low grasps and burrs all fall in that class), so the first chain's rules
are kept there, as are its rim-wedge and abort rules. Both versions were then run on seeds
the revision did not see (``docs/findings-recovery.md`` section 4).
"""
from __future__ import annotations

from typing import Any

from ..signature import ForceSignature
from .reasoned import ReasonedBackend, contactless_hover, recovery_reply, recovery_v1

__all__ = ["ReasonedV2Backend", "recovery_v2"]

class ReasonedV2Backend(ReasonedBackend):
    """``reasoned_v2``: the first chain with its hover rule revised (this module's docstring)."""

    name = "reasoned_v2"

    def recovery(self, request: dict[str, Any]) -> dict[str, Any]:
        return recovery_v2(request)


def recovery_v2(request: dict[str, Any]) -> dict[str, Any]:
    """The recovery reply to ``request`` (the recovery prompt's JSON), from its signature alone."""
    sig = ForceSignature.from_token(str(request.get("signature", "")))
    f_max = float(request.get("F_max_N", 0.0))
    previous = [(str(p.get("failure")), str(p.get("action"))) for p in request.get("previous_attempts", [])]
    if sig.slip_events == 0 and contactless_hover(request, sig):
        after = [a for f, a in previous if f == "hover"]
        if "regrasp" not in after:
            return recovery_reply("regrasp", f_max, "a contactless hover: the part cannot start down the bore as "
                                                    "held; re-seat it in the grip")
        if "rotate_align" not in after:
            return recovery_reply("rotate_align", f_max, "the hover survived a regrasp: level the part by the wrist")
    return recovery_v1(request)
