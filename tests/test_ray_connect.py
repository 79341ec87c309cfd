"""Where a driver joining a Ray cluster takes its token from, and the problems it names
before asking the cluster anything (:mod:`forgeplus_eval.ray_connect`); the cluster itself
is in ``tests/test_sweep_ray_cluster.py``."""
from __future__ import annotations

import os
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from forgeplus_eval.ray_connect import auth_mode, cluster_problem, token_source


def _home(tmp_path: Path, token: str | None) -> Path:
    if token is not None:
        (tmp_path / ".ray").mkdir(parents=True)
        (tmp_path / ".ray" / "auth_token").write_text(token)
    return tmp_path


def test_the_token_is_taken_in_rays_order(tmp_path: Path):
    home = _home(tmp_path, "from-the-file")
    path = tmp_path / "elsewhere"
    path.write_text("from-the-path")
    assert token_source({"RAY_AUTH_TOKEN": "t", "RAY_AUTH_TOKEN_PATH": str(path)}, home) == "RAY_AUTH_TOKEN"
    assert token_source({"RAY_AUTH_TOKEN": " ", "RAY_AUTH_TOKEN_PATH": str(path)}, home) == f"RAY_AUTH_TOKEN_PATH={path}"
    assert token_source({}, home) == str(home / ".ray" / "auth_token")
    assert token_source({}, _home(tmp_path / "empty", "")) == ""  # an empty file holds no token
    assert token_source({}, tmp_path / "nobody") == ""


def test_token_mode_when_a_token_is_found_unless_the_mode_is_named(tmp_path: Path):
    with_token, without = _home(tmp_path / "a", "t"), _home(tmp_path / "b", None)
    assert auth_mode({}, with_token) == "token"
    assert auth_mode({"RAY_AUTH_TOKEN": "t"}, without) == "token"
    assert auth_mode({}, without) == "disabled"
    assert auth_mode({"RAY_AUTH_MODE": "disabled"}, with_token) == "disabled"
    assert auth_mode({"RAY_AUTH_MODE": "TOKEN"}, without) == "token"


def test_an_address_that_is_no_address_or_does_not_answer_is_named():
    assert "--ray takes 'local' or the HOST:PORT" in cluster_problem("headnode")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # bound, not listening: refused
        said = cluster_problem(f"127.0.0.1:{port}", timeout_s=2.0)
    assert said.startswith(f"no Ray cluster answers at 127.0.0.1:{port} (Connection refused)")
    assert f"ray start --head --port {port}" in said


@pytest.fixture
def listening() -> Iterator[str]:
    """An address something answers at (not a Ray head: the problems below come first)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        yield f"127.0.0.1:{s.getsockname()[1]}"


@pytest.mark.parametrize("env, said", [
    ({"RAY_AUTH_MODE": "token"}, "RAY_AUTH_MODE=token and this driver has no token: set RAY_AUTH_TOKEN"),
    ({"RAY_AUTH_TOKEN_PATH": "/nonexistent/token"}, "RAY_AUTH_TOKEN_PATH names /nonexistent/token, which cannot be read"),
])
def test_a_token_ray_would_abort_for_is_named(listening: str, tmp_path: Path, env: dict[str, str], said: str):
    probe = "import sys; from forgeplus_eval.ray_connect import cluster_problem; print(cluster_problem(sys.argv[1]))"
    clean = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")} | {"HOME": str(tmp_path)}
    run = subprocess.run([sys.executable, "-c", probe, listening], env=clean | env, capture_output=True, text=True,
                         timeout=60)
    assert run.stdout.startswith(said), run.stdout + run.stderr
    assert "ray" not in run.stderr.lower()  # said before Ray was asked anything
