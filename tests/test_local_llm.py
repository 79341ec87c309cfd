"""The openai backend against a real llama-server (SmolLM2-135M-Instruct) on 127.0.0.1.

The model is too small to reason well: this checks the contract and the safety layer
(HTTP 200, schema-valid replies, on-menu actions, a clamped budget, an answer within a
generous 60 s per request), not its judgement or its speed (the other test worker's
physics shares the 2 cores; the backends' own timeouts are tested against a scripted
server). ``./dev setup`` installs the server and model
(scripts/local-llm-setup, built once per machine).
"""
from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from forgeplus_control.clamp import GLOBAL_CAP_N
from forgeplus_control.primitives import MENU
from forgeplus_llm import BudgetSetter, RecoveryRequest, RecoverySelector
from forgeplus_llm.backends import make_backend
from forgeplus_llm.judgement import max_fragile_budget_n
from forgeplus_llm.local_server import LocalServer, free_port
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
        if identity.fragility_class == "fragile":  # whatever the small model said
            assert d.F_max_N <= max_fragile_budget_n(), (d.reply_F_max_N, d.fallback_reason)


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


def _alive(pid: int) -> bool:
    """Running (a zombie waiting for its reaper counts as gone)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _gone_within(pid: int, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if not _alive(pid):
            return True
        time.sleep(0.1)
    return False


@pytest.mark.parametrize("how", ["SIGTERM", "SIGINT", "SIGKILL", "parent dies"])
def test_no_llama_server_outlives_the_wrapper(how, tmp_path):
    wrapper = [sys.executable, "-m", "forgeplus_llm.local_server", "--port", str(free_port()), "--threads", "1"]
    if how == "parent dies":  # the wrapper's parent is killed; the wrapper must stop its child and exit
        launcher = ("import subprocess, sys, time\n"
                    f"p = subprocess.Popen({wrapper!r})\n"
                    "print('wrapper', p.pid, flush=True)\n"
                    "time.sleep(600)\n")
        top = subprocess.Popen([sys.executable, "-c", launcher], stdout=subprocess.PIPE, text=True)
    else:
        top = subprocess.Popen(wrapper, stdout=subprocess.PIPE, text=True)
    try:
        lines = iter(top.stdout.readline, "")
        wrapper_pid = top.pid
        for line in lines:
            if line.startswith("wrapper "):
                wrapper_pid = int(line.split()[1])
            if "llama-server (" in line:
                server_pid = int(re.search(r"pid (\d+)", line).group(1))
                break
        else:
            pytest.fail("the wrapper never said the server was up")
        assert _alive(server_pid) and _alive(wrapper_pid)
        os.kill(top.pid, {"SIGTERM": signal.SIGTERM, "SIGINT": signal.SIGINT}.get(how, signal.SIGKILL))
        assert _gone_within(server_pid, 20.0), f"llama-server {server_pid} outlived the wrapper ({how})"
        assert _gone_within(wrapper_pid, 20.0), f"the wrapper {wrapper_pid} did not exit ({how})"
        if how in ("SIGTERM", "SIGINT"):
            assert top.wait(timeout=10) == 0
    finally:
        for pid in (top.pid,):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        top.wait(timeout=10)
