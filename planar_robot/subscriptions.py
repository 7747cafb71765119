"""Taking what a subscription has already received, without an executor cycle per message."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rclpy.node import Node
from rclpy.subscription import Subscription


def take_queued(sub: Subscription) -> tuple[Any, Any] | None:
    """The next message ``sub`` has already received, ``(message, info)``, or None.

    Not public API: rclpy's own take (as ``Executor._take_subscription``), through the handle;
    an executor cycle per message costs a hundred times more (docs/performance.md). Delete it
    if rclpy gains a public take.
    """
    with sub.handle:
        return sub.handle.take_message(sub.msg_type, sub.raw)


def draining_subscription(node: Node, msg_type: Any, topic: str,
                          callback: Callable[[Any], None], qos: Any, *, limit: int,
                          **kwargs: Any) -> Subscription:
    """``node.create_subscription`` whose callback then takes up to ``limit`` queued messages.

    A backlog is cleared at the cost of the callbacks, not an executor cycle each (which lets
    it grow once a stream outpaces the executor); ``limit`` bounds how long the timers wait.
    """
    sub: Subscription | None = None

    def on_message(msg: Any) -> None:
        callback(msg)
        for _ in range(limit):
            item = take_queued(sub)
            if item is None:
                return
            callback(item[0])

    sub = node.create_subscription(msg_type, topic, on_message, qos, **kwargs)
    return sub
