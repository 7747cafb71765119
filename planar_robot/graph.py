"""Topics of the live ROS graph as they appear: which are wanted, their type and publishers.

Shared by the recorder and ``foxglove_server``: a wanted topic is taken once it has a publisher
(its offered QoS is known only then). ``subscriptions_for`` and ``node_of`` name the other end.
"""

from __future__ import annotations

from collections.abc import Callable, Container
from dataclasses import dataclass, field
import re
from typing import Any

from rclpy.node import Node
from rclpy.qos import QoSCompatibility, QoSProfile, qos_check_compatible
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden

from planar_robot.qos import as_discovered

Skip = Callable[[str, str], None]
"""``skip(topic, reason)``: told once per topic that is wanted but cannot be taken."""


@dataclass(frozen=True)
class TopicFilter:
    """Which topics (full names) are wanted, as rosbag2 selects them.

    ``exclude`` wins; then an exact name in ``names``; then ``regex`` (``re.search``, hidden
    topics too); with neither, every visible topic (hidden ones too with ``include_hidden``).
    """

    names: frozenset[str] = field(default_factory=frozenset)
    regex: re.Pattern[str] | None = None
    exclude: re.Pattern[str] | None = None
    include_hidden: bool = False

    def wanted(self, name: str) -> bool:
        """True iff topic ``name`` (a full name) is wanted."""
        if self.exclude is not None and self.exclude.search(name):
            return False
        if name in self.names:
            return True
        if self.regex is not None:
            return bool(self.regex.search(name))
        if self.names:
            return False
        return self.include_hidden or not topic_or_service_is_hidden(name)


@dataclass(frozen=True)
class TopicOffer:
    """A wanted topic with one type and at least one publisher."""

    name: str
    type: str
    """ROS 2 full type name, ``pkg/msg/Type``."""
    publishers: tuple[Any, ...]
    """``TopicEndpointInfo`` of each publisher."""

    @property
    def offered_qos(self) -> list[Any]:
        """The QoS profile each publisher offers."""
        return [info.qos_profile for info in self.publishers]


class TopicDiscovery:
    """Polls ``node``'s graph for wanted topics not taken yet; tells ``skip`` about the others."""

    def __init__(self, node: Node, topic_filter: TopicFilter, skip: Skip) -> None:
        self.node = node
        self.filter = topic_filter
        self._skip = skip
        self.skipped: set[str] = set()

    def skip(self, name: str, reason: str) -> None:
        """Never offer ``name`` again; tell ``skip`` why (once)."""
        if name not in self.skipped:
            self.skipped.add(name)
            self._skip(name, reason)

    def poll(self, taken: Container[str]) -> list[TopicOffer]:
        """Wanted topics not in ``taken`` nor skipped that have a publisher now."""
        found: list[TopicOffer] = []
        for name, types in self.node.get_topic_names_and_types():
            if name in taken or name in self.skipped or not self.filter.wanted(name):
                continue
            if len(types) != 1:
                self.skip(name, f'it has several types {types}')
                continue
            infos = self.node.get_publishers_info_by_topic(name)
            if infos:  # only subscribers so far: its QoS is unknown; try again later
                found.append(TopicOffer(name, types[0], tuple(infos)))
        return found

    def publishers(self, name: str) -> tuple[Any, ...]:
        """The publishers of ``name`` now (to follow a taken topic's publishers)."""
        return tuple(self.node.get_publishers_info_by_topic(name))


UNKNOWN_NODE_NAME = '_NODE_NAME_UNKNOWN_'
"""rmw_dds_common's node name of an endpoint until its participant's discovery info arrives."""
NOT_NAMED_YET = '(a node not named yet)'
"""How a log names an endpoint's node that discovery has not named yet."""


def full_name(name: str, namespace: str) -> str:
    """A node's fully qualified name: ``/namespace/name`` (``/name`` in the root namespace)."""
    return f'{namespace.rstrip("/")}/{name}'


def node_of(info: Any) -> str | None:
    """The full name (``/ns/name``) of a ``TopicEndpointInfo``'s node, None while unknown."""
    if info.node_name == UNKNOWN_NODE_NAME:
        return None
    return full_name(info.node_name, info.node_namespace)


def subscriptions_for(node: Node, topic: str, offered: QoSProfile) -> list[Any]:
    """The subscriptions (``TopicEndpointInfo``) of ``topic`` a publisher ``offered`` can match."""
    offered = as_discovered(offered)
    return [info for info in node.get_subscriptions_info_by_topic(topic)
            if qos_check_compatible(offered, info.qos_profile)[0] != QoSCompatibility.ERROR]
