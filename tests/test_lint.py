"""The static checks, run by the test command: ruff on every Python file of the repository,
and ``mypy --strict`` on every core (pyproject.toml holds their configuration)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from test_package_order import ROOT, modules
from test_ros_free_cores import cores


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True, text=True, timeout=600)


def test_ruff_finds_nothing():
    folders = [str(p.relative_to(ROOT)) for p in ROOT.glob("forgeplus_*/forgeplus_*")]
    out = _run("ruff", "check", "--no-cache", *folders, "bringup/forgeplus_bringup", "tests", "benchmarks")
    assert out.returncode == 0, out.stdout + out.stderr


def test_mypy_strict_on_the_cores_finds_nothing():
    found = modules()
    paths = [str(Path(found[name]).relative_to(ROOT)) for name in cores()]
    out = _run("mypy", "--config-file", "pyproject.toml", "--cache-dir", str(ROOT / "build" / "mypy-cache"), *paths)
    assert out.returncode == 0, out.stdout + out.stderr
    assert f"no issues found in {len(paths)} source files" in out.stdout
