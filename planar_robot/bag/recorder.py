"""Record topics of a live graph into a ``BagWriter``: raw subscriptions, discovery polling.

Messages stay CDR bytes (``raw=True``). Log time is the DDS reception time (as rosbag2),
publish time the source time. The loop: ``wait_for_data`` blocks in ``executor.spin_once``
until a message comes (waking every ``IDLE_WAKE_S``); while messages flow, it sleeps
``batch_window()`` and ``drain_all()`` takes every queued one (``subscriptions.take_queued``),
one wake-up per batch instead of an executor cycle per message (docs/performance.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
import re
import time
from typing import Any

from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rosgraph_msgs.msg import Clock as ClockMsg

from planar_robot._typing import TIME_MAX_NS
from planar_robot.bag import ros_qos
from planar_robot.bag.writer import BagWriter
from planar_robot.graph import TopicDiscovery, TopicFilter
from planar_robot.msgtypes import UnknownTypeError, import_message_class
from planar_robot.qos import subscription_qos
from planar_robot.sim_time import SimTimeline, header_stamp_ns
from planar_robot.subscriptions import take_queued

Log = Callable[[str], None]
CLOCK_READER = QoSProfile(depth=10_000, reliability=ReliabilityPolicy.BEST_EFFORT)
"""``/clock`` for the log times (best effort matches every publisher)."""
TIMELINE_KEEP_NS = 10 * 1_000_000_000
"""Wall time of /clock history kept to map late-taken messages (10 s)."""
IDLE_WAKE_S = 0.5
"""Longest blocking wait for data: how often an idle recorder wakes (discovery, signals)."""
BATCH_MAX_S = 0.1
"""Longest time a batch builds up while messages flow (a killed recorder loses it too)."""
QUEUE_MARGIN = 4
"""A batch window holds at most 1/QUEUE_MARGIN of the subscription queue depth at the rate seen."""
BATCH_MESSAGES = 256
"""A batch window holds about this many messages at the rate seen (the DDS threads need CPU)."""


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
    use_sim_time: bool = False
    """Log times from ``/clock``: the sim time at each DDS receive time (or the first one's)."""


@dataclass
class _Topic:
    name: str
    type: str
    subscription: Subscription | None = None


class Recorder:
    """Subscribes to matching topics as they appear and writes every message to ``writer``."""

    def __init__(self, node: Node, writer: BagWriter, options: RecordOptions,
                 log: Log | None = None, warn: Log | None = None) -> None:
        self.node = node
        self.writer = writer
        self.options = options
        self.log = log or (lambda msg: node.get_logger().info(msg))
        self.warn = warn or (lambda msg: node.get_logger().warning(msg))
        self.discovery = TopicDiscovery(node, TopicFilter(
            names=frozenset(node.resolve_topic_name(t) for t in options.topics),
            regex=re.compile(options.regex) if options.regex is not None else None,
            exclude=re.compile(options.exclude) if options.exclude else None,
            include_hidden=options.include_hidden),
            skip=lambda name, reason: self.warn(f'not recording {name}: {reason}'))
        self.topics: dict[str, _Topic] = {}
        self._next_discovery = 0.0
        self.received = 0
        self._rate = 0.0  # messages per second the last batch came at
        self._last_drain = time.monotonic()
        self.timeline: SimTimeline | None = None
        self._clock_sub: Subscription | None = None
        self._early: list[tuple[_Topic, bytes, dict[str, Any]]] = []  # before the first /clock
        if options.use_sim_time:
            self.timeline = SimTimeline()
            self._clock_sub = node.create_subscription(
                ClockMsg, '/clock', self._on_clock, CLOCK_READER, raw=True)

    # -- discovery ---------------------------------------------------------------------------
    def discover(self) -> int:
        """Subscribe to every wanted topic that has a publisher now; return how many were new."""
        return sum(self._subscribe(offer.name, offer.type, list(offer.publishers))
                   for offer in self.discovery.poll(self.topics))

    def _subscribe(self, name: str, msgtype: str, infos: list[Any]) -> bool:
        cls = import_message_class(msgtype)
        if cls is None:
            self.discovery.skip(name, f'type {msgtype} cannot be imported in this Python')
            return False
        offers = [info.qos_profile for info in infos]
        offered = [ros_qos.offered_qos(q) for q in offers]
        hashes = {str(info.topic_type_hash) for info in infos}
        type_hash = hashes.pop() if len(hashes) == 1 else ''
        type_hash = type_hash if type_hash.startswith('RIHS01_') else ''
        try:
            self.writer.add_topic(name, msgtype, offered, type_hash=type_hash)
        except UnknownTypeError as exc:
            self.discovery.skip(name, f'no message definition: {exc}')
            return False
        topic = _Topic(name, msgtype)
        qos = subscription_qos(offers, self.options.depth)
        topic.subscription = self.node.create_subscription(
            cls, name, lambda raw, info, t=topic: self._on_message(t, raw, info), qos, raw=True)
        self.topics[name] = topic
        self.log(f'recording {name} [{msgtype}]')
        return True

    # -- messages ----------------------------------------------------------------------------
    def _on_clock(self, raw: bytes, info: dict[str, Any]) -> None:
        assert self.timeline is not None
        try:
            sim_ns = header_stamp_ns(raw)
        except ValueError as exc:
            self.warn(f'/clock: {exc}')
            return
        first = not len(self.timeline)
        self.timeline.add(info.get('received_timestamp') or time.time_ns(), sim_ns)
        if first and self._early:
            early, self._early = self._early, []
            for topic, msg, msg_info in early:
                self._write(topic, msg, msg_info)

    def _write(self, topic: _Topic, raw: bytes, info: dict[str, Any]) -> None:
        log_time = info.get('received_timestamp') or time.time_ns()
        if self.timeline is not None:
            sim = self.timeline.sim_at(log_time)
            if sim is None:
                sim = self.timeline.sim_at(TIME_MAX_NS)  # came before the first /clock
                if sim is None:
                    self._early.append((topic, raw, info))
                    return
            self.timeline.forget(log_time - TIMELINE_KEEP_NS)
            log_time = sim
        publish_time = info.get('source_timestamp') or log_time
        self.writer.write(topic.name, log_time, raw, publish_time_ns=publish_time)
        self.received += 1

    def _on_message(self, topic: _Topic, raw: bytes, info: dict[str, Any]) -> None:
        """The executor's callback (the public path): the message that woke the recorder."""
        self._drain_clock()
        self._write(topic, raw, info)

    def _drain_clock(self) -> None:
        """Take every /clock message already received (use_sim_time), to map the next ones."""
        if self._clock_sub is not None:
            while (item := take_queued(self._clock_sub)) is not None:
                self._on_clock(*item)

    def _drain(self, topic: _Topic) -> int:
        sub = topic.subscription
        if sub is None:
            return 0
        taken = 0
        while (item := take_queued(sub)) is not None:
            self._write(topic, item[0], item[1])
            taken += 1
        return taken

    def drain_all(self) -> int:
        """Write every message already received by any subscription; return how many."""
        now = time.monotonic()
        self._drain_clock()  # the clock first: the messages are mapped with it
        taken = sum(self._drain(t) for t in self.topics.values())
        if taken:
            self._rate = taken / max(now - self._last_drain, 1e-3)
        self._last_drain = now
        return taken

    def wait_for_data(self, executor: Executor, timeout: float | None = None) -> bool:
        """Block until a message comes (by default ``IDLE_WAKE_S`` at most); True if written."""
        before = self.received
        if timeout is None:
            timeout = min(IDLE_WAKE_S, self.options.discovery_period)
        executor.spin_once(timeout_sec=timeout)
        self._last_drain = time.monotonic()
        return self.received != before

    def batch_window(self) -> float:
        """Seconds to let the next batch build: ``BATCH_MAX_S``, less at high rates.

        At most ``BATCH_MESSAGES`` and ``1 / QUEUE_MARGIN`` of the queue depth (an overflow loses).
        """
        if self._rate <= 0:
            return BATCH_MAX_S
        most = min(BATCH_MESSAGES, self.options.depth / QUEUE_MARGIN)
        return min(BATCH_MAX_S, most / self._rate)

    def tick(self) -> None:
        """Periodic work: discovery polling and the writer's chunk age bound."""
        now = time.monotonic()
        if now >= self._next_discovery:
            self._next_discovery = now + self.options.discovery_period
            self.discover()
        self.writer.tick()

    def close(self) -> None:
        """Destroy the subscriptions."""
        if self._early:
            self.warn(f'{len(self._early)} messages came but no /clock: not recorded')
        for topic in self.topics.values():
            if topic.subscription is not None:
                self.node.destroy_subscription(topic.subscription)
                topic.subscription = None
