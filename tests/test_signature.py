"""The signature encoder on synthetic traces of each failure face, its F_break guard,
and the reasoned backend's routing from the signature alone."""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from forgeplus_llm import InvariantViolation, RecoveryRequest, RecoverySelector, SignalHistory, SignatureEncoder
from forgeplus_llm.backends import make_backend
from forgeplus_llm.signature import ForceSignature

N = 120  # ticks: 1 s at 120 Hz


def trace(fx=0.0, fy=0.0, fz=0.0, descent_mm=0.0, tilt=None, noise=0.05, seed=0) -> SignalHistory:
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, N)
    f = np.stack([np.broadcast_to(fx, N), np.broadcast_to(fy, N), np.broadcast_to(fz, N)], axis=1).astype(float)
    f = f + rng.normal(0.0, noise, (N, 3))
    h = 0.010 - descent_mm / 1000.0 * t
    tilt_deg = np.zeros(N) if tilt is None else np.asarray(tilt, dtype=float)
    return SignalHistory(f, h, tilt_deg)


ENC = SignatureEncoder()


def test_wedge_rising_axial_no_descent_no_bias():
    sig = ENC.encode(trace(fz=np.linspace(3.0, 9.0, N)))
    assert sig.axial_rising and sig.lateral_bias == "none"
    assert sig.peak_axial_N == pytest.approx(9.0, abs=0.3)
    assert abs(sig.net_insert_mm) < 0.1
    assert sig.contact_persist_ms == pytest.approx(1000.0, abs=10.0)
    assert sig.slip_events == 0


def test_rim_jam_has_a_steady_lateral_bias():
    sig = ENC.encode(trace(fx=2.5, fz=6.0))
    assert sig.lateral_bias == "+x steady"
    assert not sig.axial_rising


def test_intermittent_bias_and_negative_axis():
    fy = np.where(np.arange(N) % 3 == 0, 0.5, -3.0)
    assert ENC.encode(trace(fy=fy, fz=4.0)).lateral_bias == "-y intermittent"


def test_clean_grind_descends():
    sig = ENC.encode(trace(fz=4.0, descent_mm=3.0))
    assert sig.net_insert_mm == pytest.approx(3.0, abs=0.05)
    assert sig.contact_persist_ms > 900


def test_contactless_hover_is_zero_force_zero_progress():
    sig = ENC.encode(trace())
    assert sig.peak_axial_N < 0.5 and sig.contact_persist_ms == 0.0
    assert abs(sig.net_insert_mm) < 0.05 and sig.lateral_bias == "none"


def test_slip_is_a_tilt_jump():
    tilt = np.r_[np.full(40, 0.3), np.full(N - 40, 8.5)]
    assert ENC.encode(trace(fz=2.0, tilt=tilt)).slip_events == 1


def test_token_is_one_line_with_every_field():
    token = ENC.encode(trace(fx=2.5, fz=6.0)).token("jam")
    assert "\n" not in token and token.startswith("JAM ")
    for key in ("peak_axial=", "net_insert=", "axial=", "lateral=+x_steady", "contact_persist=", "slip_events="):
        assert key in token


def test_the_token_reads_back():
    sig = ENC.encode(trace(fx=-2.5, fz=np.linspace(3.0, 9.0, N), descent_mm=0.4))
    assert ForceSignature.from_token(sig.token("jam")) == ForceSignature(
        round(sig.peak_axial_N, 1), round(sig.net_insert_mm, 1), sig.axial_rising, sig.lateral_bias,
        round(sig.contact_persist_ms), sig.slip_events)


def test_bad_history_is_refused_with_a_reason():
    h = trace()
    with pytest.raises(Exception, match="rows disagree"):
        ENC.encode(dataclasses.replace(h, grip_tilt_deg=np.zeros(3)))


@pytest.mark.parametrize("context", [
    {"F_break_N": 30.0},
    {"episode": {"f_break": 30.0}},
    {"notes": [{"breaking_force_n": 30.0}]},
])
def test_f_break_in_the_context_is_refused(context):
    with pytest.raises(InvariantViolation, match="F_break"):
        ENC.encode(trace(), context)


def test_f_break_in_a_history_object_is_refused():
    @dataclasses.dataclass(frozen=True)
    class LeakyHistory(SignalHistory):
        f_break_n: float = 0.0

    h = trace()
    leaky = LeakyHistory(h.ft_force_n, h.height_above_target_m, h.grip_tilt_deg, h.ctrl_dt_s, 31.0)
    with pytest.raises(InvariantViolation, match=r"F_break reached the signature encoder \(.*f_break_n\)"):
        ENC.encode(leaky)


def ask(sig: ForceSignature, failure: str, attempt: int = 1, previous=(), backend: str = "reasoned") -> str:
    selector = RecoverySelector(make_backend(backend))
    out = selector.select(RecoveryRequest("gear", failure, attempt, 5, 10.0, sig, tuple(previous)))
    assert out.valid and out.keep_F_max_N == 10.0
    return out.action


def test_reasoned_routes_each_face():
    hover = ENC.encode(trace())
    assert ask(hover, "hover") == "retract_and_reapproach"  # first: an arm maneuver tells them apart
    assert ask(hover, "hover", 2, [("hover", "retract_and_reapproach")]) == "regrasp"  # recurring: the grip
    assert ask(ENC.encode(trace(fx=2.5, fz=6.0)), "jam") == "rotate_align"  # rim wedge
    assert ask(ENC.encode(trace(fx=2.5, fz=6.0)), "jam", 2, [("jam", "rotate_align")]) == "wiggle_search"
    assert ask(ENC.encode(trace(fz=np.linspace(3, 6, N))), "jam") == "retract_and_reapproach"  # straight wedge
    assert ask(ENC.encode(trace(fz=4.0)), "jam") == "wiggle_search"  # flat, centred: search
    tilt = np.r_[np.full(40, 0.3), np.full(N - 40, 8.5)]
    assert ask(ENC.encode(trace(fz=2.0, tilt=tilt)), "jam") == "regrasp"  # slip


def test_reasoned_v2_regrasps_at_the_first_hover_and_otherwise_answers_as_the_first_chain():
    """The revised chain (section 4 of the recovery findings): a contactless hover is answered
    with regrasp at once, then rotate_align if it survives; every other face as ``reasoned``."""
    hover = ENC.encode(trace())
    assert ask(hover, "hover", backend="reasoned_v2") == "regrasp"
    assert ask(hover, "hover", 2, [("hover", "regrasp")], backend="reasoned_v2") == "rotate_align"
    assert ask(hover, "hover", 3, [("hover", "regrasp"), ("hover", "rotate_align")], backend="reasoned_v2") == "regrasp"
    tilt = np.r_[np.full(40, 0.3), np.full(N - 40, 8.5)]
    for sig, failure, previous in ((ENC.encode(trace(fx=2.5, fz=6.0)), "jam", ()),
                                   (ENC.encode(trace(fx=2.5, fz=6.0)), "jam", (("jam", "rotate_align"),)),
                                   (ENC.encode(trace(fz=np.linspace(3, 6, N))), "jam", ()),
                                   (ENC.encode(trace(fz=4.0)), "jam", ()),
                                   (ENC.encode(trace(fz=2.0, tilt=tilt)), "jam", ())):
        assert ask(sig, failure, 1 + len(previous), previous, backend="reasoned_v2") == ask(sig, failure, 1 + len(previous),
                                                                                          previous)
    assert make_backend("reasoned_v2").name == "reasoned_v2" and make_backend("reasoned").name == "reasoned"


def test_reasoned_reads_text_only():
    backend = make_backend("reasoned")
    from forgeplus_llm.prompts import recovery_prompt
    from forgeplus_llm.schema import RECOVERY_SCHEMA

    request = {"signature": "HOVER peak_axial=0.1N net_insert=0.0mm axial=flat lateral=none contact_persist=0ms "
                            "slip_events=0", "F_max_N": 10.0, "attempt": 2,
               "previous_attempts": [{"failure": "hover", "action": "wiggle_search"}]}
    reply = json.loads(backend.complete(recovery_prompt(request), RECOVERY_SCHEMA, "recovery"))
    assert reply["action"] == "regrasp"
