"""Where a result came from: the code version and the versions of what ran it.

``provenance.json`` in a sweep's ``--out`` lists every run of it (a ``--resume`` adds one):
its start time (UTC), the command, the git commit of the code (``-dirty`` when the working
tree had uncommitted changes), and the Python, MuJoCo and torch versions.
"""
from __future__ import annotations

import datetime as dt
import json
import platform
import subprocess
from pathlib import Path
from typing import Any

__all__ = ["append_run", "code_version"]

_REPO = Path(__file__).resolve().parents[2]


def code_version() -> str:
    """The checkout's commit (``-dirty`` with uncommitted changes), or ``unknown`` outside a git checkout."""
    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(_REPO), *args], capture_output=True, text=True, timeout=10,
                              check=True).stdout.strip()
    try:
        sha = git("rev-parse", "HEAD")
        dirty = bool(git("status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return sha + ("-dirty" if dirty else "")


def _versions() -> dict[str, str]:
    import mujoco
    import torch

    return {"python": platform.python_version(), "mujoco": mujoco.__version__, "torch": torch.__version__}


def append_run(out: Path, argv: list[str]) -> dict[str, Any]:
    """Add this run to ``out/provenance.json``; the entry added."""
    path = Path(out) / "provenance.json"
    runs: list[dict[str, Any]] = json.loads(path.read_text())["runs"] if path.exists() else []
    entry = {"started_utc": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"), "argv": list(argv),
             "code_version": code_version(), **_versions()}
    path.write_text(json.dumps({"runs": [*runs, entry]}, indent=1))
    return entry
