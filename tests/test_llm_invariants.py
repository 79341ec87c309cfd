"""Invariants of the slow layer: keep_F_max_N is always overwritten, no non-baseline
path raises F_max, and the ask command always prints a validated decision."""
from __future__ import annotations

import json
import subprocess
import sys

from hypothesis import given, settings
from hypothesis import strategies as st

from forgeplus_control.clamp import GLOBAL_CAP_N
from forgeplus_control.primitives import MENU, PARAM_BOUNDS
from forgeplus_llm.baselines import PRESS_HARDER_FACTOR, make_baseline
from forgeplus_llm.budget import validate_budget_reply
from forgeplus_llm.recovery import RecoveryRequest, validate_recovery_reply
from forgeplus_llm.signature import ForceSignature

SIG = ForceSignature(0.2, 0.0, False, "none", 0.0, 0)
anything = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=True, allow_infinity=True) | st.integers() | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=12), inner, max_size=5),
    max_leaves=12,
)
replies = st.one_of(
    anything.map(json.dumps),
    st.text(max_size=200),
    st.fixed_dictionaries({"action": st.sampled_from([*MENU, "increase_ceiling", "press_harder"]),
                           "params": st.dictionaries(st.sampled_from(["lift_m", "radius_m", "max_tilt_deg", "x"]),
                                                     st.floats(allow_nan=True) | st.text(max_size=3), max_size=3),
                           "keep_F_max_N": st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=4),
                           "rationale": st.text(max_size=10)}).map(json.dumps),
)


@settings(max_examples=300, deadline=None)
@given(replies, st.floats(min_value=0.5, max_value=120.0))
def test_any_recovery_reply_keeps_f_max_and_stays_on_the_menu(raw, f_max):
    out = validate_recovery_reply(raw, "test", f_max)
    assert out.keep_F_max_N == f_max and out.escalate_f_max_n is None
    assert out.action in MENU
    for name, value in out.params.items():
        lo, hi, _ = PARAM_BOUNDS[out.action][name]
        assert lo <= value <= hi


@settings(max_examples=300, deadline=None)
@given(st.one_of(replies, st.fixed_dictionaries({
    "F_max_N": st.floats(allow_nan=True, allow_infinity=True) | st.integers(-10**9, 10**9) | st.text(max_size=4),
    "confidence": st.floats(allow_nan=True), "rationale": st.text(max_size=5)}).map(json.dumps)))
def test_any_budget_reply_is_a_finite_force_within_the_cap(raw):
    d = validate_budget_reply(raw, "test")
    assert 0.0 < d.F_max_N <= GLOBAL_CAP_N
    assert 0.0 <= d.confidence <= 1.0


def test_only_press_harder_escalates_and_it_says_it_is_a_baseline():
    request = RecoveryRequest("gear", "hover", 1, 5, 10.0, SIG)
    for name in ("vision_proxy", "rules"):
        out = make_baseline(name, seed=3).select(request)
        assert out.baseline and out.escalate_f_max_n is None and out.keep_F_max_N == 10.0
        assert out.backend == f"baseline:{name}"
    out = make_baseline("press_harder").select(request)
    assert out.baseline and out.escalate_f_max_n == 10.0 * PRESS_HARDER_FACTOR
    assert make_baseline("press_harder").select(RecoveryRequest("gear", "jam", 3, 5, 110.0, SIG)).escalate_f_max_n == GLOBAL_CAP_N


def test_rules_never_regrasp_and_send_zero_force_to_wiggle():
    rules = make_baseline("rules")
    hover = RecoveryRequest("gear", "hover", 2, 5, 10.0, SIG, (("hover", "wiggle_search"),))
    assert rules.select(hover).action == "wiggle_search"


def test_vision_proxy_is_seeded_and_covers_the_menu():
    req = RecoveryRequest("gear", "hover", 1, 5, 10.0, SIG)
    draws = [make_baseline("vision_proxy", seed=s).select(req).action for s in range(60)]
    assert draws == [make_baseline("vision_proxy", seed=s).select(req).action for s in range(60)]
    assert set(draws) == set(MENU)


def run_ask(*args: str) -> tuple[int, list[str], str]:
    p = subprocess.run([sys.executable, "-m", "forgeplus_llm.ask", *args], capture_output=True, text=True, timeout=60)
    return p.returncode, p.stdout.strip().splitlines(), p.stderr


def test_ask_prints_one_validated_json_line():
    code, lines, _ = run_ask("budget", "--backend", "reasoned", "--identity-json",
                             json.dumps({"name": "wine bottle", "material": "soda-lime glass", "class": "fragile",
                                         "nominal_mass_kg": 0.5, "geometry_tags": ["brittle"], "task": "bottle"}))
    assert code == 0 and len(lines) == 1
    out = json.loads(lines[0])
    assert out["F_max_N"] == 8.8 and out["valid"] and out["fallback_reason"] is None
    assert {"F_max_N", "confidence", "rationale", "backend", "valid", "fallback_reason"} <= set(out)
    code, lines, _ = run_ask("recovery", "--backend", "reasoned", "--f-max", "10", "--attempt", "1",
                             "--signature-json", json.dumps({"peak_axial_N": 6.0, "lateral_bias": "+x steady",
                                                             "axial_rising": True}))
    out = json.loads(lines[0])
    assert code == 0 and out["action"] == "rotate_align" and out["keep_F_max_N"] == 10.0
    assert {"action", "params", "keep_F_max_N", "backend", "valid", "fallback_reason"} <= set(out)


def test_ask_exits_0_with_the_safe_default_when_the_backend_is_down():
    # port 9 on 127.0.0.1: nothing listens there, the connection is refused at once
    code, lines, err = run_ask("recovery", "--backend", "openai", "--base-url", "http://127.0.0.1:9/v1",
                               "--retries", "0", "--f-max", "10", "--attempt", "2", "--signature-json", "{}")
    out = json.loads(lines[0])
    assert code == 0 and out["action"] == "retract_and_reapproach" and not out["valid"]
    assert out["fallback_reason"].startswith("backend:")
    assert "backend" in err and "127.0.0.1:9" in err  # the warning names what failed
    code, lines, _ = run_ask("budget", "--backend", "openai", "--base-url", "http://127.0.0.1:9/v1",
                             "--retries", "0", "--object-class", "abs_gear")
    assert code == 0 and json.loads(lines[0])["F_max_N"] == 8.0


def test_ask_bad_input_names_the_problem():
    code, _, err = run_ask("budget", "--backend", "reasoned", "--object-class", "tin_gear")
    assert code == 2 and "abs_gear" in err
    code, _, err = run_ask("recovery", "--f-max", "nan", "--attempt", "1", "--signature-json", "{}")
    assert code == 2 and "--f-max" in err


def test_ask_budget_refuses_a_malformed_identity_naming_the_field():
    code, lines, err = run_ask("budget", "--backend", "reasoned", "--identity-json",
                               json.dumps({"name": "spur gear", "material": "ABS", "class": "abs_gear",
                                           "tags": ["thin_wall"]}))
    assert code == 2 and lines == []
    assert "'tags' (did you mean 'geometry_tags'?)" in err and "valid choices: fragile, robust, unknown" in err


def test_ask_budget_gives_an_unclassifiable_identity_the_most_fragile_budget():
    for identity in ({"name": "medium spur gear", "material": "ABS plastic"},
                     {"name": "medium spur gear", "material": "ABS plastic", "class": "unknown"}):
        code, lines, _ = run_ask("budget", "--backend", "reasoned", "--task", "gear",
                                 "--identity-json", json.dumps(identity))
        out = json.loads(lines[0])
        assert code == 0 and out["F_max_N"] == 8.8 and not out["valid"]
        assert "unclassifiable identity" in out["fallback_reason"]
