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

__all__ = ["BEHIND_NICE", "REALTIME_PRIORITY", "SCHEDULING", "NodeProcess", "scheduling_of"]

SCHEDULING = ("normal", "realtime", "behind", "background")
# SCHED_FIFO priority of the real-time nodes: ros2_control's default for its control
# thread (controller_manager's thread_priority parameter, 50)
REALTIME_PRIORITY = 50
# "behind": a lockstep graph's evaluator and slow layer, niced so that their wake-ups (six
# messages a tick to record) yield the cores to the sim and control nodes' round trip, yet,
# unlike SCHED_IDLE, still get their share on a machine other work keeps busy
BEHIND_NICE = 10


class NodeProcess:
    """``python -m <module> --ros-args -p name:=value ...`` in the confined environment ``env``."""

    def __init__(self, name: str, module: str, env: Mapping[str, str], log_dir: Path,
                 parameters: Mapping[str, object] | None = None, args: Sequence[str] = (),
                 scheduling: str = "normal") -> None:
        if scheduling not in SCHEDULING:
            raise ValueError(f"unknown scheduling {scheduling!r}; valid: {', '.join(SCHEDULING)}")
        self.name = name
        # realtime: SCHED_FIFO where the OS permits it (else nice -10, else as it is): no
        # ordinary process preempts the node. background: it runs only on cores nobody
        # else wants (Linux SCHED_IDLE; else nice 19). What a node got: scheduling_of(pid).
        self.scheduling = scheduling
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
                                      preexec_fn=functools.partial(_in_child, self.scheduling))
        log.close()
        return self

    @property
    def pid(self) -> int:
        if self._proc is None:
            raise RuntimeError(f"node {self.name} is not running")
        return self._proc.pid

    def running(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def exit_code(self) -> int | None:
        """The exit code of a started process that is gone (negative: the signal); None while it runs."""
        return None if self._proc is None else self._proc.poll()

    def stop(self, timeout_s: float = 10.0) -> int | None:
        """SIGINT (rclpy shuts down cleanly), then SIGKILL after ``timeout_s``; the exit code."""
        self.request_stop()
        return self.wait_stopped(time.monotonic() + timeout_s)

    def request_stop(self) -> None:
        """SIGINT to the node's process group (its clean stop), without waiting for it."""
        if self._proc is not None and self._proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self._proc.pid, signal.SIGINT)

    def wait_stopped(self, deadline: float) -> int | None:
        """Wait for a stop asked by :meth:`request_stop` until ``deadline`` (``time.monotonic``),
        then SIGKILL its process group; the exit code (None: never started)."""
        if self._proc is None:
            return None
        while self._proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        if self._proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self._proc.pid, signal.SIGKILL)
            self._proc.wait()
        code = self._proc.returncode
        self._proc = None
        return code

    def log_text(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""


def scheduling_of(pid: int) -> str:
    """A process's scheduling as text: ``fifo 50``, ``idle``, ``other nice -10`` ..."""
    if not hasattr(os, "sched_getscheduler"):
        return f"nice {os.getpriority(os.PRIO_PROCESS, pid)}"
    policy = os.sched_getscheduler(pid)
    names = {getattr(os, n): n[6:].lower() for n in ("SCHED_OTHER", "SCHED_FIFO", "SCHED_RR", "SCHED_BATCH",
                                                     "SCHED_IDLE") if hasattr(os, n)}
    name = names.get(policy, str(policy))
    if name in ("fifo", "rr"):
        return f"{name} {os.sched_getparam(pid).sched_priority}"
    return name if name == "idle" else f"{name} nice {os.getpriority(os.PRIO_PROCESS, pid)}"


def _in_child(scheduling: str) -> None:
    """In the child before exec: its scheduling (inherited by every thread it starts,
    the DDS threads too), and SIGTERM when the process that started it dies, so a crashed
    or killed bringup leaves no node behind (Linux prctl PR_SET_PDEATHSIG). SIGINT and SIGTERM
    get their default action back: a parent that ignores them (a Ray worker does) would hand
    that on through exec, and the node would sit out its clean stop until killed."""
    signal.pthread_sigmask(signal.SIG_SETMASK, set())  # none blocked either (inherited through exec too)
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if scheduling == "realtime":
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(REALTIME_PRIORITY))
        except (AttributeError, PermissionError):  # not Linux, or no CAP_SYS_NICE / RLIMIT_RTPRIO
            with contextlib.suppress(PermissionError):
                os.nice(-10)
    elif scheduling == "behind":
        os.nice(BEHIND_NICE)
    elif scheduling == "background":
        if hasattr(os, "SCHED_IDLE"):
            os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
        else:
            os.nice(19)
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM, 0, 0, 0)
