"""Waiting for DDS discovery to match readers and writers: one loop for every node."""
from __future__ import annotations

import time
from collections.abc import Callable

__all__ = ["wait_until"]


def wait_until(ready: Callable[[], bool], timeout_s: float, idle: Callable[[], None]) -> bool:
    """Poll ``ready`` until it holds or ``timeout_s`` [s] has passed, calling ``idle`` between
    polls (spin an executor once, or sleep: matches come on DDS's own threads); whether it held."""
    deadline = time.monotonic() + timeout_s
    while not ready():
        if time.monotonic() > deadline:
            return False
        idle()
    return True
