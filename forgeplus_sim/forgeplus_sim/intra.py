"""Topics between nodes composed in one process, as intra-process communication.

rclcpp hands a message from a composed publisher to a composed subscriber without the
middleware; rclpy has no such path, so :class:`IntraProcessBus` is it for forgeplus's
composed process: a co-located subscriber gets the message (and its CDR bytes, what a
recorder writes) at once, and the message goes out on DDS only when a subscriber outside
the process is matched. The co-located subscribers therefore make no DDS subscription of
their own (else they would get everything twice).
"""
from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable
from typing import Any

from rclpy.publisher import Publisher
from rclpy.serialization import serialize_message

__all__ = ["LocalCallback", "IntraProcessBus", "publish"]

# (CDR bytes, the message) -> None
LocalCallback = Callable[[bytes, Any], None]


class IntraProcessBus:
    def __init__(self) -> None:
        self._subscribers: dict[str, list[LocalCallback]] = defaultdict(list)

    def subscribe(self, topic: str, callback: LocalCallback) -> None:
        self._subscribers[topic].append(callback)

    def has_subscriber(self, topic: str) -> bool:
        return bool(self._subscribers.get(topic))

    def publish(self, publisher: Publisher, msg: Any) -> None:
        local = self._subscribers.get(publisher.topic_name)
        if local:
            data = serialize_message(msg)
            for callback in local:
                callback(data, msg)
        if publisher.get_subscription_count() > 0:  # matched outside this process
            publisher.publish(msg)


def publish(bus: IntraProcessBus | None, publisher: Publisher, msg: Any) -> None:
    """``msg`` on ``publisher``'s topic: through ``bus`` if composed, else on DDS."""
    if bus is None:
        publisher.publish(msg)
    else:
        bus.publish(publisher, msg)
