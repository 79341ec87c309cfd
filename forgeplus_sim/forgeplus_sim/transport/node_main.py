"""The life cycle every forgeplus node shares: init, build, spin until SIGINT/SIGTERM, shut down.

What a node asks of the loop beyond rclpy's, it declares by the protocols it implements:
:class:`HighRate` (the sim's lockstep requests, the evaluator's per-tick topics) is spun with
:class:`~forgeplus_sim.transport.lean_spin.LeanSpin` over its high-rate subscriptions, the
executor doing the rest of its work between passes; :class:`OwnLoop` as well (the sim's
real-time clock) runs its own loop on them; :class:`Composes` (a composed process) has its
member nodes spun on the same executor.
"""
from __future__ import annotations

import contextlib
import cProfile
import faulthandler
import gc
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from .exit_codes import REFUSED_EXIT_CODE, find_storage_error, storage_exit_code, storage_line
from .lean_spin import LeanSpin

__all__ = ["Composes", "HighRate", "OwnLoop", "pause_gc", "resume_gc", "run_node"]


@runtime_checkable
class HighRate(Protocol):
    """A node whose subscriptions in ``high_rate_subscriptions`` are spun with LeanSpin, taking
    what is ready for up to ``high_rate_batch_s`` [s] a pass (0: one pass)."""

    high_rate_subscriptions: list[Any]
    high_rate_batch_s: float


@runtime_checkable
class OwnLoop(Protocol):
    """A high-rate node that runs its own loop on the executor and the LeanSpin."""

    def run(self, executor: Executor, lean: LeanSpin) -> None: ...


@runtime_checkable
class Composes(Protocol):
    """A process of several nodes: its ``members`` are spun on its executor."""

    members: list[Node]


def pause_gc() -> None:
    """No garbage collection from now on (a real-time episode: a full collection of a node
    took 30-45 ms on this machine, four or five ticks; reference counting still frees
    everything that is not in a cycle)."""
    gc.disable()


def resume_gc() -> int:
    """Collect what the paused stretch left (cycles), freeze the survivors, and collect
    automatically again; how many objects were collected."""
    gc.enable()
    collected = gc.collect()
    gc.freeze()
    return collected


def run_node(build: Callable[[], Node], argv: list[str] | None = None, *, refused: tuple[type[Exception], ...] = (),
             executor: Callable[[], Executor] = SingleThreadedExecutor,
             on_exit: Callable[[Node], None] | None = None) -> int:
    """Run the node ``build`` makes; 2 (with the reason on stderr) if it raises one of ``refused``.

    A write that fails for space or permission, anywhere in the node's life (its start, a
    callback, its ``on_exit``), ends it with 74 or 77 and one line on stderr naming the file
    instead of a traceback (:mod:`.exit_codes`): the graph's driver tells a full disk from a crash.
    With ``FORGEPLUS_PROFILE_DIR`` set, the node's loop runs under cProfile and its
    statistics go to ``<dir>/<node name>.prof`` when it stops (``python -m pstats``). A
    fatal signal (a crash in native code) prints every thread's Python stack to stderr,
    the node's log."""
    try:
        return _run_node(build, argv, refused, executor, on_exit)
    except Exception as err:
        failed = find_storage_error(err)
        if failed is None or failed.errno is None:
            raise
        with contextlib.suppress(OSError):  # the log may be on the full disk too; unbuffered: nothing left to flush
            os.write(2, (storage_line(failed) + "\n").encode())
        rclpy.try_shutdown()
        return storage_exit_code(failed.errno)


def _run_node(build: Callable[[], Node], argv: list[str] | None, refused: tuple[type[Exception], ...],
              executor: Callable[[], Executor], on_exit: Callable[[Node], None] | None) -> int:
    faulthandler.enable()
    rclpy.init(args=argv if argv is not None else sys.argv)
    try:
        node = build()
    except refused as err:
        print(f"error: {err}", file=sys.stderr)
        rclpy.try_shutdown()
        return REFUSED_EXIT_CODE
    gc.freeze()  # what start-up built is never collected: no long collections mid-episode
    ex = executor()
    ex.add_node(node)
    members: list[Node] = list(node.members) if isinstance(node, Composes) else []
    for member in members:
        ex.add_node(member)
    # a high-rate node with no such subscription (intra-process delivery) is spun by the executor alone
    lean = LeanSpin(node, node.high_rate_subscriptions) if isinstance(node, HighRate) and node.high_rate_subscriptions \
        else None
    profile_dir = os.environ.get("FORGEPLUS_PROFILE_DIR")
    profiler = cProfile.Profile() if profile_dir else None
    if profiler is not None:
        profiler.enable()
    try:
        if lean is not None and isinstance(node, OwnLoop):
            node.run(ex, lean)
        elif lean is not None and isinstance(node, HighRate):
            lean.spin(ex, float(node.high_rate_batch_s))
        else:
            ex.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        # rclpy's SIGINT handler shut the context down between the executor's check of it
        # and its next wait set: the same stop, reported another way (seen on a loaded host)
        if node.context.ok():
            raise
    finally:
        if profiler is not None:
            profiler.disable()
            Path(str(profile_dir)).mkdir(parents=True, exist_ok=True)
            profiler.dump_stats(str(Path(str(profile_dir)) / f"{node.get_name()}.prof"))
        if on_exit is not None:
            on_exit(node)
        if lean is not None:
            lean.destroy()
        ex.shutdown()
        for member in members:
            member.destroy_node()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
