"""One node of the graph as a child process, with its own log file and a clean stop."""
from __future__ import annotations

import contextlib
import functools
import os
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

__all__ = ["NodeProcess"]


class NodeProcess:
    """``python -m <module> --ros-args -p name:=value ...`` in the confined environment ``env``."""

    def __init__(self, name: str, module: str, env: Mapping[str, str], log_dir: Path,
                 parameters: Mapping[str, object] | None = None, args: Sequence[str] = (),
                 background: bool = False) -> None:
        self.name = name
        # a background node runs only on cores nobody else wants (Linux SCHED_IDLE; else nice 19)
        self.background = background
        self.module = module
        self.env = dict(env)
        self.log_path = Path(log_dir) / f"{name}.log"
        self.parameters = dict(parameters or {})
        self.args = list(args)
        self._proc: subprocess.Popen[bytes] | None = None

    def command(self) -> list[str]:
        ros_args: list[str] = ["--ros-args"]  # the nodes name themselves (a process may hold several)
        for key, value in self.parameters.items():
            text = str(value).lower() if isinstance(value, bool) else str(value)
            text = text or "''"  # an empty string in the YAML that rcl parses parameters with
            ros_args += ["-p", f"{key}:={text}"]
        return [sys.executable, "-m", self.module, *self.args, *ros_args]

    def start(self) -> NodeProcess:
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        log = open(self.log_path, "ab")  # noqa: SIM115 - the child owns it until it exits
        self._proc = subprocess.Popen(self.command(), env=self.env, stdout=log, stderr=subprocess.STDOUT,
                                      stdin=subprocess.DEVNULL, start_new_session=True,
                                      preexec_fn=functools.partial(_in_child, self.background))
        log.close()
        return self

    @property
    def pid(self) -> int:
        if self._proc is None:
            raise RuntimeError(f"node {self.name} is not running")
        return self._proc.pid

    def running(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def stop(self, timeout_s: float = 10.0) -> int | None:
        """SIGINT (rclpy shuts down cleanly), then SIGKILL after ``timeout_s``; the exit code."""
        if self._proc is None:
            return None
        if self._proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self._proc.pid, signal.SIGINT)
            deadline = time.monotonic() + timeout_s
            while self._proc.poll() is None and time.monotonic() < deadline:
                time.sleep(0.05)
            if self._proc.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self._proc.pid, signal.SIGKILL)
                self._proc.wait()
        code = self._proc.returncode
        self._proc = None
        return code

    def log_text(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""


def _in_child(background: bool) -> None:
    """In the child before exec: its scheduling, and SIGTERM when the process that started
    it dies, so a crashed or killed bringup leaves no node behind (Linux prctl
    PR_SET_PDEATHSIG)."""
    if background:
        if hasattr(os, "SCHED_IDLE"):
            os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
        else:
            os.nice(19)
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM, 0, 0, 0)
