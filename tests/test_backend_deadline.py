"""Backend time that fits: a call with a deadline against a real HTTP server on 127.0.0.1
(one that never answers, one that fails at once, one that is slow) returns by its deadline and
sends nothing after it; the selector and the budget setter ask nothing once it has passed; and
what a record calls a backend failure."""
from __future__ import annotations

import json
import logging
import time

import pytest
from chat_server import ChatServer, Scripted

from forgeplus_eval.metrics import backend_failures
from forgeplus_llm import SAFE_DEFAULT_ACTION, BudgetSetter, RecoveryRequest, RecoverySelector
from forgeplus_llm.backends import make_backend
from forgeplus_llm.backends.http import MIN_ATTEMPT_S, HttpSettings
from forgeplus_llm.budget import FALLBACK_RATIONALE, budget_backend_failed
from forgeplus_llm.errors import BackendError
from forgeplus_llm.prompts import recovery_prompt
from forgeplus_llm.recovery import REPLY_MARGIN_S, answer_deadline
from forgeplus_llm.schema import RECOVERY_SCHEMA
from forgeplus_llm.signature import ForceSignature
from forgeplus_sim.catalog import object_identity

SIG = ForceSignature(6.0, 0.1, True, "+x steady", 500.0, 0)
REQUEST = RecoveryRequest("gear", "jam", 1, 5, 10.0, SIG)
GOOD = json.dumps({"action": "rotate_align", "params": {"max_tilt_deg": 3.0}, "keep_F_max_N": 10.0, "rationale": "rim"})
LATE_S = 0.2  # what a loaded machine may add to a deadline (a timer's wake-up, a thread switch) [s]
NEVER = Scripted(GOOD, delay_s=60.0)  # a model that never answers in a test's time


@pytest.fixture
def server():
    with ChatServer() as s:
        yield s


def _call(server: ChatServer, within_s: float, **options: object) -> tuple[float, float, str]:
    """One recovery completion due ``within_s`` from now: the deadline, the time taken, the error."""
    backend = make_backend("openai", base_url=server.base_url, **options)
    deadline = time.monotonic() + within_s
    t0 = time.monotonic()
    with pytest.raises(BackendError) as err:
        backend.complete(recovery_prompt(REQUEST.as_prompt_dict()), RECOVERY_SCHEMA, "recovery", deadline=deadline)
    return deadline, time.monotonic() - t0, str(err.value)


def test_the_whole_configured_time_is_timeout_by_attempts_and_backoff():
    assert HttpSettings().total_s == 10.0 * 2 + 0.25  # the default: longer than a 10 s decision timeout
    assert HttpSettings(timeout_s=1.0, retries=3).total_s == 4.0 + 0.25 + 0.5 + 1.0


def test_a_server_that_never_answers_costs_the_deadline_and_one_request(server, caplog):
    server.script[:] = [NEVER]
    with caplog.at_level(logging.WARNING, logger="forgeplus_llm.backends.http"):
        deadline, took_s, error = _call(server, 0.8, timeout_s=10.0, retries=2)
    assert 0.8 - 0.05 <= took_s <= 0.8 + LATE_S
    assert len(server.requests) == 1 and server.requests[0]["t"] < deadline  # no retry: no time was left for one
    assert "no reply within" in error and "after 1 attempt(s) (of 3, the deadline cut the rest)" in error
    assert "= 30.75 s does not fit the 0.8 s left before the deadline" in caplog.text


def test_the_fit_warning_is_said_once_per_backend(server, caplog):
    server.script[:] = [Scripted(status=500)]
    backend = make_backend("openai", base_url=server.base_url, timeout_s=5.0, retries=1)
    prompt = recovery_prompt(REQUEST.as_prompt_dict())
    with caplog.at_level(logging.WARNING, logger="forgeplus_llm.backends.http"):
        for _ in range(3):
            with pytest.raises(BackendError):
                backend.complete(prompt, RECOVERY_SCHEMA, "recovery", deadline=time.monotonic() + 1.0)
        with pytest.raises(BackendError):  # no deadline: the configured policy, nothing to fit
            backend.complete(prompt, RECOVERY_SCHEMA, "recovery")
    assert caplog.text.count("does not fit") == 1


def test_retries_of_a_failing_server_stop_where_the_deadline_leaves_no_time(server):
    server.script[:] = [Scripted(status=503)]
    # attempts at 0 s and 0.25 s (the first backoff); the third would start at 0.75 s, after the deadline
    deadline, took_s, error = _call(server, 0.6, timeout_s=5.0, retries=5)
    assert [r["t"] < deadline - MIN_ATTEMPT_S for r in server.requests] == [True, True]
    assert took_s < 0.6 and "HTTP 503 after 2 attempt(s) (of 6" in error


def test_a_slow_server_is_given_only_the_time_left(server):
    server.script[:] = [Scripted(GOOD, delay_s=0.7)]
    # attempt 1 times out at 0.5 s; attempt 2 starts at 0.75 s with 0.45 s left; no third
    deadline, took_s, error = _call(server, 1.2, timeout_s=0.5, retries=3)
    assert len(server.requests) == 2 and all(r["t"] < deadline for r in server.requests)
    assert 1.2 - 0.05 <= took_s <= 1.2 + LATE_S and "no reply within 0.4" in error


def test_a_reply_in_time_is_the_answer(server):
    server.script[:] = [Scripted(GOOD, delay_s=0.2)]
    backend = make_backend("openai", base_url=server.base_url, timeout_s=10.0, retries=1)
    out = RecoverySelector(backend).select(REQUEST, deadline=time.monotonic() + 2.0)
    assert out.valid and out.action == "rotate_align" and out.backend_failure is None


def test_past_its_deadline_the_selector_and_the_budget_setter_ask_nothing(server):
    server.script[:] = [Scripted(GOOD)]
    backend = make_backend("openai", base_url=server.base_url)
    out = RecoverySelector(backend).select(REQUEST, deadline=time.monotonic() - 0.01)
    assert out.action == SAFE_DEFAULT_ACTION and out.keep_F_max_N == 10.0 and not out.valid
    assert "not asked: the answer was due" in (out.fallback_reason or "") and out.backend_failure == out.fallback_reason
    d = BudgetSetter(backend).decide(object_identity("abs_gear"), deadline=time.monotonic() - 0.01)
    assert d.rationale == FALLBACK_RATIONALE and "not asked" in (d.backend_failure or "")
    assert server.requests == []


def test_the_answer_deadline_keeps_the_way_back_free():
    assert answer_deadline(100.0, 0.0) is None  # no limit
    assert answer_deadline(100.0, 2.0) == pytest.approx(100.0 + 2.0 - REPLY_MARGIN_S)
    assert answer_deadline(100.0, 0.4) == pytest.approx(100.3)  # at most a quarter of a short wait


def test_what_a_record_calls_a_backend_failure(server):
    server.script[:] = [Scripted(status=500)]
    failed = RecoverySelector(make_backend("openai", base_url=server.base_url, retries=0)).select(REQUEST)
    clamped = json.dumps({"action": "rotate_align", "params": {"max_tilt_deg": 99.0}, "keep_F_max_N": 50.0,
                          "rationale": "x"})
    server.script[:] = [Scripted(clamped)]
    usable = RecoverySelector(make_backend("openai", base_url=server.base_url)).select(REQUEST)
    assert failed.backend_failure and not usable.valid and usable.backend_failure is None  # clamped, still its reply
    decisions = [{"source": "openai", "slow_layer": failed.as_dict()},
                 {"source": "openai", "slow_layer": usable.as_dict()},
                 {"source": "timeout", "slow_layer": {"fallback_reason": "no decision within 2 s"}},
                 {"source": "encoder", "slow_layer": {"fallback_reason": "encoder: F_break in the window"}},
                 {"source": "hook", "slow_layer": {}}]
    assert backend_failures(decisions) == 2
    budget = BudgetSetter(make_backend("openai", base_url=server.base_url, retries=0))
    server.script[:] = [Scripted("{not json")]
    bad = budget.decide(object_identity("abs_gear")).as_dict()
    good = BudgetSetter(make_backend("reasoned")).decide(object_identity("abs_gear")).as_dict()
    assert budget_backend_failed(bad) and not budget_backend_failed(good)
    kept = {k: bad[k] for k in ("F_max_N", "valid", "backend", "fallback_reason", "rationale")}  # what a sweep keeps
    assert budget_backend_failed(kept)
