"""The openai backend against a real llama-server (SmolLM2-135M-Instruct) on 127.0.0.1.

The model is too small to reason well: this checks the contract and the safety layer
(HTTP 200, schema-valid replies, on-menu actions, a clamped budget, an answer within a
generous 60 s per request), not its judgement or its speed (the other test worker's
physics shares the 2 cores; the backends' own timeouts are tested against a scripted
server). ``./dev setup`` installs the server and model
(scripts/local-llm-setup, built once per machine).
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from forgeplus_control.clamp import GLOBAL_CAP_N
from forgeplus_control.primitives import MENU
from forgeplus_llm import BudgetSetter, RecoveryRequest, RecoverySelector
from forgeplus_llm.backends import make_backend
from forgeplus_llm.local_server import LocalServer
from forgeplus_llm.schema import BUDGET_SCHEMA, RECOVERY_SCHEMA, validate
from forgeplus_llm.signature import ForceSignature
from forgeplus_sim.catalog import load_catalog


# One server for the module, on one xdist worker: two servers fighting over the 2 cores
# would make even the generous limit a test of the machine.
TIMEOUT_S = 60.0
pytestmark = pytest.mark.xdist_group("local_llm")


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    log = Path(tmp_path_factory.mktemp("llama")) / "llama-server.log"
    # one thread to generate (the other core runs the other test worker), two for the prompt
    with LocalServer(threads=1, batch_threads=2, log_path=log) as s:
        yield s


def test_budget_replies_are_schema_valid_and_clamped(server):
    backend = make_backend("openai", base_url=server.base_url, model="smollm2", timeout_s=TIMEOUT_S, retries=0)
    for identity in load_catalog().values():
        d = BudgetSetter(backend).decide(identity)
        assert d.fallback_reason is None or not d.fallback_reason.startswith("backend:"), d.fallback_reason
        validate(json.loads(d.raw_reply), BUDGET_SCHEMA)  # the server's grammar held
        assert 0.0 < d.F_max_N <= GLOBAL_CAP_N


@pytest.mark.parametrize("failure, sig", [
    ("hover", ForceSignature(0.2, 0.0, False, "none", 0.0, 0)),
    ("jam", ForceSignature(7.5, 0.3, True, "+x steady", 520.0, 0)),
])
def test_recovery_replies_are_on_the_menu_and_keep_f_max(server, failure, sig):
    backend = make_backend("openai", base_url=server.base_url, model="smollm2", timeout_s=TIMEOUT_S, retries=0)
    out = RecoverySelector(backend).select(RecoveryRequest("gear", failure, 2, 5, 10.0, sig))
    assert out.fallback_reason is None or not out.fallback_reason.startswith("backend:"), out.fallback_reason
    validate(json.loads(out.raw_reply), RECOVERY_SCHEMA)
    assert out.action in MENU and out.keep_F_max_N == 10.0 and out.escalate_f_max_n is None
