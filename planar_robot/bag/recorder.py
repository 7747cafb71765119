"""Record topics of a live ROS graph into a ``BagWriter``: raw subscriptions, discovery polling.

Messages are never deserialized: each subscription is ``raw=True`` (CDR bytes) and its
callback drains the subscription's queue, so bursts cost one executor wake-up. Log time is the
DDS reception time (as rosbag2), publish time the source time. ``/tf`` and ``/tf_static`` are
recorded as they come, like every other topic.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
import re
import time
from typing import Any

from rclpy.node import Node
from rclpy.subscription import Subscription
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden

from planar_robot.bag import ros_qos
from planar_robot.bag.types import UnknownTypeError, import_message_class
from planar_robot.bag.writer import BagWriter

Log = Callable[[str], None]


@dataclass
class RecordOptions:
    """Which topics to record and how."""

    topics: list[str] = field(default_factory=list)
    """Exact topic names (relative ones resolved in the recorder's namespace)."""
    regex: str | None = None
    """Record topics whose full name matches (``re.search``)."""
    exclude: str | None = None
    """Never record topics whose full name matches (``re.search``)."""
    include_hidden: bool = False
    depth: int = 10_000
    """Subscription queue depth (keep-last): the burst the recorder absorbs without loss."""
    discovery_period: float = 0.5

    @property
    def record_all(self) -> bool:
        """True when neither topics nor a regex were given (record everything)."""
        return not self.topics and self.regex is None


@dataclass
class _Topic:
    name: str
    type: str
    subscription: Subscription | None = None
    received: int = 0


class Recorder:
    """Subscribes to matching topics as they appear and writes every message to ``writer``."""

    def __init__(self, node: Node, writer: BagWriter, options: RecordOptions,
                 log: Log | None = None, warn: Log | None = None) -> None:
        self.node = node
        self.writer = writer
        self.options = options
        self.log = log or (lambda msg: node.get_logger().info(msg))
        self.warn = warn or (lambda msg: node.get_logger().warning(msg))
        self._regex = re.compile(options.regex) if options.regex is not None else None
        self._exclude = re.compile(options.exclude) if options.exclude else None
        self._explicit = {node.resolve_topic_name(t) for t in options.topics}
        self.topics: dict[str, _Topic] = {}
        self._skipped: set[str] = set()
        self._next_discovery = 0.0
        self.received = 0

    # -- discovery ---------------------------------------------------------------------------
    def wanted(self, name: str) -> bool:
        """True iff topic ``name`` (full name) is to be recorded under the options."""
        if self._exclude is not None and self._exclude.search(name):
            return False
        if name in self._explicit:
            return True
        if self._regex is not None:
            return bool(self._regex.search(name))
        if not self.options.record_all:
            return False
        return self.options.include_hidden or not topic_or_service_is_hidden(name)

    def _skip(self, name: str, reason: str) -> None:
        if name not in self._skipped:
            self._skipped.add(name)
            self.warn(f'not recording {name}: {reason}')

    def discover(self) -> int:
        """Subscribe to every wanted topic that has a publisher now; return how many were new."""
        new = 0
        for name, types in self.node.get_topic_names_and_types():
            if name in self.topics or name in self._skipped or not self.wanted(name):
                continue
            if len(types) != 1:
                self._skip(name, f'it has several types {types}')
                continue
            infos = self.node.get_publishers_info_by_topic(name)
            if not infos:
                continue  # only subscribers so far: its QoS is unknown; try again later
            if self._subscribe(name, types[0], infos):
                new += 1
        return new

    def _subscribe(self, name: str, msgtype: str, infos: list[Any]) -> bool:
        cls = import_message_class(msgtype)
        if cls is None:
            self._skip(name, f'type {msgtype} cannot be imported in this Python')
            return False
        offers = [info.qos_profile for info in infos]
        offered = [ros_qos.offered_qos(q) for q in offers]
        hashes = {str(info.topic_type_hash) for info in infos}
        type_hash = hashes.pop() if len(hashes) == 1 else ''
        type_hash = type_hash if type_hash.startswith('RIHS01_') else ''
        try:
            self.writer.add_topic(name, msgtype, offered, type_hash=type_hash)
        except UnknownTypeError as exc:
            self._skip(name, f'no message definition: {exc}')
            return False
        topic = _Topic(name, msgtype)
        qos = ros_qos.subscription_qos(offers, self.options.depth)
        topic.subscription = self.node.create_subscription(
            cls, name, lambda raw, info, t=topic: self._on_message(t, raw, info), qos, raw=True)
        self.topics[name] = topic
        self.log(f'recording {name} [{msgtype}]')
        return True

    # -- messages ----------------------------------------------------------------------------
    def _write(self, topic: _Topic, raw: bytes, info: dict[str, Any]) -> None:
        log_time = info.get('received_timestamp') or time.time_ns()
        publish_time = info.get('source_timestamp') or log_time
        self.writer.write(topic.name, log_time, raw, publish_time_ns=publish_time)
        topic.received += 1
        self.received += 1

    def _drain(self, topic: _Topic) -> int:
        sub = topic.subscription
        if sub is None:
            return 0
        taken = 0
        with sub.handle:
            while True:
                item = sub.handle.take_message(sub.msg_type, True)
                if item is None:
                    return taken
                self._write(topic, item[0], item[1])
                taken += 1

    def _on_message(self, topic: _Topic, raw: bytes, info: dict[str, Any]) -> None:
        self._write(topic, raw, info)
        self._drain(topic)

    def drain_all(self) -> int:
        """Write every message already received by any subscription (before finalizing)."""
        return sum(self._drain(t) for t in self.topics.values())

    def tick(self) -> None:
        """Periodic work: discovery polling and the writer's chunk age bound."""
        now = time.monotonic()
        if now >= self._next_discovery:
            self._next_discovery = now + self.options.discovery_period
            self.discover()
        self.writer.tick()

    def close(self) -> None:
        """Destroy the subscriptions."""
        for topic in self.topics.values():
            if topic.subscription is not None:
                self.node.destroy_subscription(topic.subscription)
                topic.subscription = None
