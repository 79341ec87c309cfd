"""Topics between nodes composed in one process, as intra-process communication.

rclcpp hands a message from a composed publisher to a composed subscriber without the
middleware; rclpy has no such path, so :class:`IntraProcessBus` is it for forgeplus's
composed process: a co-located subscriber gets the message (and its CDR bytes, what a
recorder writes) at once, and the message goes out on DDS only when a subscriber outside
the process is matched. The co-located subscribers therefore make no DDS subscription of
their own (else they would get everything twice).
"""
from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rclpy.publisher import Publisher
from rclpy.serialization import serialize_message

__all__ = ["LocalCallback", "IntraProcessBus", "publish"]

# (CDR bytes, the message or None when it was published as bytes) -> None
LocalCallback = Callable[[bytes, Any], None]


class IntraProcessBus:
    """``recheck_s``: how often a publisher's DDS matches are looked up again (a lookup
    costs more than the rest of a publish; a subscriber from outside that matches meanwhile
    gets the topic from the next lookup on, as DDS gives a late joiner no past samples)."""

    def __init__(self, recheck_s: float = 0.25) -> None:
        self._subscribers: dict[str, list[LocalCallback]] = defaultdict(list)
        self._recheck_s = recheck_s
        self._routes: dict[int, _Route] = {}  # by publisher

    def subscribe(self, topic: str, callback: LocalCallback) -> None:
        self._subscribers[topic].append(callback)

    def has_subscriber(self, topic: str) -> bool:
        return bool(self._subscribers.get(topic))

    def publish(self, publisher: Publisher, msg: Any) -> None:
        route = self._routes.get(id(publisher))
        if route is None:
            route = self._routes[id(publisher)] = _Route(publisher.topic_name)
        local = self._subscribers.get(route.topic)
        if local:
            raw = isinstance(msg, bytes)  # already CDR (forgeplus_sim.transport.cdr): no object to hand on
            data = msg if raw else serialize_message(msg)
            for callback in local:
                callback(data, None if raw else msg)
        now = time.monotonic()
        if now >= route.next_check_s:
            route.external = publisher.get_subscription_count() > 0  # matched outside this process
            route.next_check_s = now + self._recheck_s
        if route.external:
            publisher.publish(msg)


@dataclass
class _Route:
    topic: str
    external: bool = False
    next_check_s: float = 0.0


def publish(bus: IntraProcessBus | None, publisher: Publisher, msg: Any) -> None:
    """``msg`` (a message, or its CDR bytes) on ``publisher``'s topic: through ``bus`` if
    composed, else on DDS."""
    if bus is None:
        publisher.publish(msg)
    else:
        bus.publish(publisher, msg)
