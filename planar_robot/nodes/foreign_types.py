"""Publishers of another type on a node's input topic: one warning each, from the graph.

DDS never matches two types, so a ``Twist`` teleop on ``diffdrive_sim``'s ``TwistStamped``
``cmd_vel`` reaches nothing and no side hears of it (the hot path has no incompatible-type
handler: ``common.NO_SUBSCRIPTION_EVENTS``); the graph shows the publisher with its node.
"""

from __future__ import annotations

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from planar_robot.graph import node_of

PERIOD = 1.0
"""Seconds of wall time between two looks at the graph."""


class ForeignTypeWatch:
    """Warns once per (node, type) publishing on ``topic`` another type than ``expected``.

    ``topic`` is the resolved name, ``expected`` the full type name; ``hint`` ends the warning.
    A steady timer: a paused simulated clock does not stop it.
    """

    def __init__(self, node: Node, topic: str, expected: str, hint: str) -> None:
        self._node = node
        self.topic = topic
        self.expected = expected
        self._hint = hint
        self.warned: set[tuple[str, str]] = set()
        node.create_timer(PERIOD, self.check, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def check(self) -> None:
        """Look at the topic's publishers now; warn about each new foreign (node, type)."""
        for info in self._node.get_publishers_info_by_topic(self.topic):
            if info.topic_type == self.expected:
                continue
            name = node_of(info)
            if name is None:  # not named by discovery yet: the next look warns with its name
                continue
            if (name, info.topic_type) in self.warned:
                continue
            self.warned.add((name, info.topic_type))
            self._node.get_logger().warning(
                f'{name} publishes {info.topic_type} on {self.topic}, which this node takes '
                f'as {self.expected}: none of its messages arrive; {self._hint}')
