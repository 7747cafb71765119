"""Publish a bag's messages back onto the graph with their recorded timing (log time).

Serialized bytes are published as they are, with the QoS their recorded publishers offered;
with a clock, ``/clock`` carries the bag time at a fixed rate.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
import queue
import sys
import threading
import time

from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from planar_robot._typing import sec_nanosec
from planar_robot.bag import metadata as meta
from planar_robot.bag import ros_qos
from planar_robot.bag.metadata import TopicInfo
from planar_robot.bag.reader import BagMessage, BagReader
from planar_robot.graph import NOT_NAMED_YET, node_of, subscriptions_for
from planar_robot.msgtypes import import_message_class

Log = Callable[[str], None]
CLOCK_TOPIC = '/clock'
SPIN_NS = 300_000
"""The last stretch before a message's time is busy-waited (sleep is coarser than that)."""
SLICE_S = 0.05
"""The longest single sleep, so a stop request is seen quickly."""
MATCH_TIMEOUT_S = 4.0
"""Default bound of the wait for the graph's subscriptions to match (past Fast DDS's 3 s)."""
SETTLE_S = 0.1
"""How long the matched graph must stay unchanged before playing starts (see wait_for_matches)."""
POLL_S = 0.005
ACK_TIMEOUT_S = 2.0
"""Default bound of the wait, after the last message, for the reliable subscribers' acks."""


@dataclass
class PlayOptions:
    """How to play: speed, looping, where to start, which topics, renames, a clock."""

    rate: float = 1.0
    loop: bool = False
    start_offset: float = 0.0
    """Seconds after the bag's first message to start at."""
    topics: list[str] | None = None
    remap: dict[str, str] = field(default_factory=dict)
    clock: bool = False
    clock_rate: float = 40.0
    """Hz of /clock messages (as rosbag2's ``--clock`` default)."""
    record_timing: bool = False
    """Keep each message's lateness vs its schedule (ns) in ``PlayStats.lateness_ns``."""

    def __post_init__(self) -> None:
        """Validate (``ValueError`` names the bad option)."""
        if not self.rate > 0:
            raise ValueError(f'--rate must be > 0, not {self.rate}')
        if self.start_offset < 0:
            raise ValueError(f'--start-offset must be >= 0, not {self.start_offset}')
        if self.clock and not self.clock_rate > 0:
            raise ValueError(f'--clock rate must be > 0 Hz, not {self.clock_rate}')


@dataclass
class PlayStats:
    """What one play did."""

    published: int = 0
    per_topic: dict[str, int] = field(default_factory=dict)
    clock_messages: int = 0
    lateness_ns: list[int] = field(default_factory=list)
    stopped: bool = False


@dataclass
class MatchReport:
    """What ``Player.wait_for_matches`` found: per played topic, subscriptions shown/matched."""

    shown: dict[str, int] = field(default_factory=dict)
    """Topic -> subscriptions with a compatible QoS the graph shows."""
    matched: dict[str, int] = field(default_factory=dict)
    """Topic -> subscriptions the topic's publisher has matched."""
    waited_s: float = 0.0
    ready: bool = False
    """True when the condition was met (not the timeout, not a stop)."""

    @property
    def pending(self) -> list[str]:
        """Topics with a subscription the graph shows and the publisher has not matched."""
        return sorted(t for t, n in self.shown.items() if self.matched.get(t, 0) < n)


def _wait_until(target_ns: int, stop: Callable[[], bool]) -> bool:
    """Sleep, then busy-wait the last ``SPIN_NS``, until ``target_ns``; False on ``stop()``."""
    while True:
        remaining = target_ns - time.perf_counter_ns()
        if remaining <= 0:
            return True
        if stop():
            return False
        if remaining > SPIN_NS:
            time.sleep(min((remaining - SPIN_NS) / 1e9, SLICE_S))


class Player:
    """Publishers for a bag's playable topics and the timed publishing loop."""

    def __init__(self, node: Node, bag: BagReader, options: PlayOptions,
                 log: Log | None = None, warn: Log | None = None) -> None:
        self.node = node
        self.bag = bag
        self.options = options
        self.log = log or (lambda msg: node.get_logger().info(msg))
        self.warn = warn or (lambda msg: node.get_logger().warning(msg))
        self.publishers: dict[str, Publisher] = {}
        self.skipped: dict[str, str] = {}
        self._clock_pub: Publisher | None = None
        self._clock_cls: type | None = None
        topics = self.options.topics
        wanted = None if topics is None else {self.node.resolve_topic_name(t) for t in topics}
        for name, topic in sorted(self.bag.topics.items()):
            if wanted is not None and name not in wanted:
                continue
            self._add(name, topic)
        if wanted is not None:
            for name in sorted(wanted - set(self.bag.topics)):
                self.warn(f'topic {name} is not in the bag')
        if options.clock:
            from rosgraph_msgs.msg import Clock

            self._clock_cls = Clock
            self._clock_pub = self.node.create_publisher(
                Clock, CLOCK_TOPIC, QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))

    def _add(self, name: str, topic: TopicInfo) -> None:
        if topic.serialization_format != 'cdr':
            self._skip(name, f'its encoding is {topic.serialization_format!r}, not cdr')
            return
        cls = import_message_class(topic.type)
        if cls is None:
            self._skip(name, f'type {topic.type} cannot be imported in this Python')
            return
        qos = ros_qos.replay_qos(topic.offered_qos)
        remap = self.options.remap
        target = remap.get(name, remap.get(name.lstrip('/'), name))
        self.publishers[name] = self.node.create_publisher(cls, target, qos)
        latched = qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
        renamed = f' as {target}' if target != name else ''
        self.log(f'playing {name}{renamed} [{topic.type}]'
                 + (' (transient local)' if latched else ''))

    def _skip(self, name: str, reason: str) -> None:
        self.skipped[name] = reason
        self.warn(f'skipping {name}: {reason}')

    def _all_publishers(self) -> list[Publisher]:
        pubs = list(self.publishers.values())
        return pubs + [self._clock_pub] if self._clock_pub is not None else pubs

    def _graph_view(self) -> MatchReport:
        """Per played topic: the compatible subscriptions the graph shows, and those matched."""
        view = MatchReport()
        for pub in self._all_publishers():
            name = pub.topic_name
            view.shown[name] = len(subscriptions_for(self.node, name, pub.qos_profile))
            view.matched[name] = pub.get_subscription_count()
        return view

    def wait_for_matches(self, timeout: float = MATCH_TIMEOUT_S,
                         stop: Callable[[], bool] = lambda: False,
                         every_topic: bool = False) -> MatchReport:
        """Wait up to ``timeout`` s until each publisher matched what the graph shows; report.

        So that a subscriber already running gets the first message too. Ready: the graph shows
        a subscription of a played topic, every compatible one is matched, and this held for
        ``SETTLE_S`` (a best-effort reader matches the new writer back a little later).
        ``every_topic``: also every publisher has a match (``--wait-for-subscribers``).
        """
        start = time.monotonic()
        deadline = start + timeout
        last: tuple[dict[str, int], dict[str, int]] | None = None
        since = start
        while True:
            view = self._graph_view()
            now = time.monotonic()
            view.waited_s = now - start
            key = (view.shown, view.matched)
            if key != last:
                last, since = key, now
            played = [pub.topic_name for pub in self.publishers.values()]  # not /clock
            met = not view.pending and (
                all(view.matched[t] for t in played) if every_topic
                else any(view.shown.values()))
            if met and now - since >= SETTLE_S:
                view.ready = True
                return view
            if now >= deadline or stop():
                return view
            time.sleep(POLL_S)

    def wait_for_acks(self, timeout: float = ACK_TIMEOUT_S) -> dict[str, list[str]]:
        """Wait up to ``timeout`` s until every reliable subscriber has acknowledged all.

        Returns the topics not acknowledged in time, each with the reliable subscribers the
        graph shows on it (DDS does not say which one is behind).
        """
        from rclpy.duration import Duration

        deadline = time.monotonic() + timeout
        late: dict[str, list[str]] = {}
        for name, pub in self.publishers.items():
            left = max(0.0, deadline - time.monotonic())
            if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                late[name] = list(dict.fromkeys(  # each node once
                    node_of(info) or NOT_NAMED_YET
                    for info in self.node.get_subscriptions_info_by_topic(pub.topic_name)
                    if info.qos_profile.reliability == ReliabilityPolicy.RELIABLE))
        return late

    def close(self) -> None:
        """Destroy the publishers (the node stays the caller's)."""
        for pub in self._all_publishers():
            self.node.destroy_publisher(pub)
        self.publishers.clear()
        self._clock_pub = None

    def _publish_clock(self, bag_ns: int, stats: PlayStats) -> None:
        assert self._clock_pub is not None and self._clock_cls is not None
        msg = self._clock_cls()
        msg.clock.sec, msg.clock.nanosec = sec_nanosec(bag_ns)
        self._clock_pub.publish(msg)
        stats.clock_messages += 1

    def play(self, stop: Callable[[], bool] = lambda: False) -> PlayStats:
        """Play the bag (repeatedly with ``loop``) until done or ``stop()``; return stats."""
        stats = PlayStats()
        while True:
            published = stats.published
            self._play_once(stats, stop)
            if (stats.stopped or not self.options.loop or not self.publishers
                    or stats.published == published):  # nothing played: nor would the next
                return stats
            if stop():
                stats.stopped = True
                return stats

    def _play_once(self, stats: PlayStats, stop: Callable[[], bool]) -> None:
        opts = self.options
        if self.bag.start_ns == meta.NO_TIME:
            return
        bag_t0 = self.bag.start_ns + int(round(opts.start_offset * 1e9))
        with _ReadAhead(self.bag.messages(list(self.publishers), start_ns=bag_t0)) as ahead:
            message = ahead.get()  # the first chunk is read before the clock starts
            wall_t0 = time.perf_counter_ns()
            clock_period = int(1e9 / (opts.clock_rate * opts.rate)) if self._clock_pub else 0
            next_clock = wall_t0

            def bag_time(wall_ns: int) -> int:
                return bag_t0 + int((wall_ns - wall_t0) * opts.rate)

            while message is not None:
                target = wall_t0 + int((message.log_time - bag_t0) / opts.rate)
                while clock_period and next_clock <= target:
                    if not _wait_until(next_clock, stop):
                        stats.stopped = True
                        return
                    self._publish_clock(bag_time(next_clock), stats)
                    next_clock += clock_period
                if not _wait_until(target, stop):
                    stats.stopped = True
                    return
                self.publishers[message.topic].publish(message.data)
                if opts.record_timing:
                    stats.lateness_ns.append(time.perf_counter_ns() - target)
                stats.published += 1
                stats.per_topic[message.topic] = stats.per_topic.get(message.topic, 0) + 1
                message = ahead.get()
            if clock_period:
                self._publish_clock(bag_time(time.perf_counter_ns()), stats)


def ack_warning(late: dict[str, list[str]], timeout: float = ACK_TIMEOUT_S) -> str:
    """The line for ``Player.wait_for_acks``'s topics: which topics, which subscribers."""
    topics = '; '.join(f'{topic} (reliable subscribers: {", ".join(subs) or "none shown"})'
                       for topic, subs in sorted(late.items()))
    return (f'some reliable subscribers did not acknowledge every message within '
            f'{timeout:g} s: {topics}')


class _ReadAhead:
    """Read messages in a thread ahead of the publishing loop (chunk decoding is slow).

    While active, the GIL switch interval is short, so the publishing thread wakes on time.
    """

    SWITCH_INTERVAL_S = 1e-4

    def __init__(self, messages: Iterator[BagMessage], depth: int = 20_000) -> None:
        self._messages = messages
        self._queue: queue.Queue[BagMessage | None] = queue.Queue(maxsize=depth)
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, name='bag_read_ahead', daemon=True)
        self._error: BaseException | None = None
        self._interval = sys.getswitchinterval()

    def _run(self) -> None:
        try:
            for message in self._messages:
                self._put(message)
                if self._done.is_set():
                    return
        except BaseException as exc:  # noqa: BLE001 handed to the consumer in get()
            self._error = exc
        finally:
            self._put(None)

    def _put(self, item: BagMessage | None) -> None:
        """Queue ``item``, unless the consumer stops first."""
        while not self._done.is_set():
            try:
                self._queue.put(item, timeout=0.1)
                return
            except queue.Full:
                continue

    def get(self) -> BagMessage | None:
        """The next message, or None after the last; re-raises the reader's error."""
        message = self._queue.get()
        if message is None and self._error is not None:
            raise self._error
        return message

    def __enter__(self) -> _ReadAhead:
        """Start reading."""
        sys.setswitchinterval(self.SWITCH_INTERVAL_S)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        """Stop reading, restore the switch interval."""
        self._done.set()
        self._thread.join()
        sys.setswitchinterval(self._interval)
