"""Waiting on a few high-rate subscriptions without the executor's cost per spin.

rclpy's executor rebuilds its wait set over every entity of its nodes (parameter
services, timers, clients...) at every ``spin_once``: about 0.2 ms of Python here, paid
once per message. The lockstep round trip and the evaluator's per-tick topics would pay
it several times a control tick. :class:`LeanSpin` keeps one wait set over the given
subscriptions only, takes every message that is ready in one pass, and lets the
executor do the rest of the node's work (services, timers) between passes.

It uses rclpy's wait-set binding, as ``rclpy.wait_for_message`` does; the subscriptions
stay the node's own, so the executor may take a message too (the same callback runs, with
the message info if it takes two arguments, as the executor calls it).
"""
from __future__ import annotations

import time
from typing import Any

from rclpy.executors import Executor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerGuardCondition
from rclpy.subscription import Subscription

__all__ = ["LeanSpin"]


class LeanSpin:
    """One wait set over ``subscriptions`` of ``node`` (and the SIGINT guard)."""

    def __init__(self, node: Node, subscriptions: list[Subscription], housekeeping_s: float = 0.02) -> None:
        self.node = node
        self.subscriptions = list(subscriptions)
        self.housekeeping_s = housekeeping_s
        self._sigint = SignalHandlerGuardCondition(node.context)
        self._wait_set = _rclpy.WaitSet(len(self.subscriptions), 1, 0, 0, 0, 0, node.context.handle)
        self._last_housekeeping = time.monotonic()

    def take_ready(self) -> int:
        """Take and handle every message ready now; how many were handled."""
        handled = 0
        for sub in self.subscriptions:
            with_info = sub._callback_type == Subscription.CallbackType.WithMessageInfo
            while (taken := self._take(sub)) is not None:
                if with_info:
                    sub.callback(*taken)
                else:
                    sub.callback(taken[0])
                handled += 1
        return handled

    @staticmethod
    def _take(sub: Subscription) -> tuple[Any, dict[str, int]] | None:
        """(message, message info) or None; the info as the executor gives it."""
        with sub.handle:
            return sub.handle.take_message(sub.msg_type, sub.raw)

    def wait(self, timeout_s: float) -> bool:
        """Block until one of the subscriptions has data (True), SIGINT or the timeout (False)."""
        ws = self._wait_set
        ws.clear_entities()
        for sub in self.subscriptions:
            ws.add_subscription(sub.handle)
        ws.add_guard_condition(self._sigint.handle)
        ws.wait(int(timeout_s * 1e9))
        return bool(ws.get_ready_entities("subscription"))

    def spin_once(self, executor: Executor, timeout_s: float = 0.05) -> int:
        """One pass: the ready messages (waiting up to ``timeout_s`` for one), and the
        executor's other work when it is due or nothing came."""
        handled = self.take_ready()
        if not handled and self.wait(timeout_s):
            handled = self.take_ready()
        self.housekeep(executor, force=not handled)
        return handled

    def housekeep(self, executor: Executor, force: bool = False) -> None:
        """The executor's other work (services, timers), when due or ``force``."""
        now = time.monotonic()
        if force or now - self._last_housekeeping > self.housekeeping_s:
            executor.spin_once(timeout_sec=0.0)
            self._last_housekeeping = now

    def spin(self, executor: Executor, batch_s: float = 0.0) -> None:
        """Until the context shuts down (SIGINT or SIGTERM). ``batch_s``: after a pass that
        handled messages, let more gather this long before the next (a recorder: one
        wake-up for many messages instead of one each, leaving the cores to the loop)."""
        while self.node.context.ok():
            if self.spin_once(executor) and batch_s > 0.0:
                time.sleep(batch_s)

    def destroy(self) -> None:
        self._sigint.destroy()
