"""Where a result came from: the code version and the versions of what ran it.

``provenance.json`` in a sweep's ``--out`` lists every run of it (a ``--resume`` adds one):
its start time (UTC), the command, the git commit of the code (``-dirty`` when the working
tree had uncommitted changes), and the machine (:func:`machine`). Training manifests record
the same two.
"""
from __future__ import annotations

import datetime as dt
import json
import platform
import subprocess
from pathlib import Path
from typing import Any

from .files import write_atomic

__all__ = ["append_run", "code_version", "machine"]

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


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict[str, str]:
    """What a run's numbers depend on besides the code: the versions of what computes them, the
    CPU, and the vector width PyTorch's kernels were chosen for. Sums over other widths are
    ordered otherwise, so a training run on another CPU need not give the same bits
    (``docs/findings-skill.md``, section 16)."""
    import mujoco
    import numpy
    import torch

    return {"python": platform.python_version(), "mujoco": mujoco.__version__, "torch": torch.__version__,
            "numpy": numpy.__version__, "cpu": _cpu_model(), "torch_cpu_capability": torch.backends.cpu.get_cpu_capability()}


def append_run(out: Path, argv: list[str]) -> dict[str, Any]:
    """Add this run to ``out/provenance.json``; the entry added."""
    path = Path(out) / "provenance.json"
    runs: list[dict[str, Any]] = json.loads(path.read_text())["runs"] if path.exists() else []
    entry = {"started_utc": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"), "argv": list(argv),
             "code_version": code_version(), **machine()}
    write_atomic(path, json.dumps({"runs": [*runs, entry]}, indent=1))
    return entry
