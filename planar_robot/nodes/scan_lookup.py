"""The frame chain for laser scans, shared by ``scan_to_world`` and ``scan_to_map``.

``ScanLookup`` feeds a ``FrameGraph`` from ``/tf`` and ``/tf_static`` and looks up
``global_frame <- laser`` at each scan's stamp (per beam when ``time_increment`` != 0). A scan
not covered yet waits in a bounded queue (``scan_chain.FrameQueue``) up to ``wait_timeout``,
then is dropped with a throttled line naming the missing link: at info level until the first
scan is looked up (a node's normal start), as a warning after it and for bad scans always.
A clock jumping back or changing source clears the dynamic links and the waiting scans, as
tf2_ros' Buffer does; inputs DDS received before the jump are dropped too
(``FrameListener.received_before_clear``): they are of the old time line.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

from rclpy.event_handler import QoSSubscriptionMatchedInfo, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription
from sensor_msgs.msg import LaserScan

from planar_robot import adapters
from planar_robot._typing import SECOND_NS, Array
from planar_robot.frames import FrameError, FrameGraph
from planar_robot.nodes.clock_jumps import on_jump_back
from planar_robot.nodes.common import ThrottledWarnings, declare, declare_frame_prefix, require
from planar_robot.nodes.tf import FrameListener
from planar_robot.qos import SENSOR
from planar_robot.scan_chain import (
    BAD,
    EXPIRED,
    FULL,
    TOO_OLD,
    FrameQueue,
    NeverReady,
    lookup_scan,
)

RETRY_PERIOD = 0.05
"""Seconds between timer retries of the pending scans (drop latency past wait_timeout)."""
MATCHED = '{topic}: {count} publisher{s} matched'
"""The info line ``subscribe()`` logs when the scan subscription's matched publishers change."""


class BadScan(NeverReady):
    """A scan that can never be used; the message says why (it ends the log line)."""


@dataclass(frozen=True)
class LookupParameters:
    """The parameters of those names on the node, with ``frame_prefix``; times in s."""

    global_frame: str
    sensor_frame: str
    wait_timeout: float
    queue_size: int
    buffer_length: float

    @property
    def wait_ns(self) -> int:
        """``wait_timeout``, ns."""
        return int(round(self.wait_timeout * SECOND_NS))

    @property
    def history_ns(self) -> int:
        """``buffer_length``, ns."""
        return int(round(self.buffer_length * SECOND_NS))


def declare_lookup_parameters(node: Node) -> LookupParameters:
    """Declare the lookup's parameters on ``node`` (descriptors, ranges, read-only)."""
    global_frame = declare(node, 'global_frame', 'odom',
                           'frame the scans are looked up in (the chain must reach it)',
                           read_only=True)
    sensor_frame = declare(node, 'sensor_frame', '',
                           "the scans' frame; '' uses each scan's header.frame_id",
                           read_only=True)
    wait = declare(node, 'wait_timeout', 0.5,
                   'how long a scan may wait for its transforms (s) before it is dropped',
                   min_value=0.0, max_value=60.0, read_only=True)
    queue_size = declare(node, 'queue_size', 20,
                         'scans waiting for transforms, at most (also the scan reader depth)',
                         min_value=1, max_value=10000, integer=True, read_only=True)
    history = declare(node, 'buffer_length', 10.0, 'frame history kept (s)',
                      min_value=0.1, max_value=3600.0, read_only=True)
    require(bool(global_frame), 'global_frame', 'must be a frame id, got an empty one')
    prefix = declare_frame_prefix(node)
    return LookupParameters(prefix + global_frame, sensor_frame and prefix + sensor_frame,
                            float(wait), int(queue_size), float(history))


class ScanFrames(NamedTuple):
    """A scan's arrays and its transforms into the global frame."""

    stamp_ns: int
    """The header stamp (beam 0's time), ns."""
    ranges: Array
    """``(N,)`` ranges, m (float64 of the message's float32)."""
    intensities: Array | None
    """``(N,)``, or None unless there is one per range."""
    laser2global: Array
    """``(3, 3)`` for the scan (``time_increment == 0``) or ``(N, 3, 3)``, one per beam; rigid."""


class ScanLookup:
    """Scans in (``add``), each handed with its transforms to ``handle`` once they are known.

    ``handle(msg, frames)`` runs on the executor's thread and may raise ``BadScan`` to drop the
    scan; ``on_clear()`` runs after a clock jump cleared the lookup.
    """

    def __init__(self, node: Node, params: LookupParameters,
                 handle: Callable[[LaserScan, ScanFrames], None],
                 on_clear: Callable[[], None] | None = None) -> None:
        self.params = params
        self.graph = FrameGraph(history_ns=params.history_ns)
        self._node = node
        self._handle = handle
        self._queue: FrameQueue[LaserScan] = FrameQueue(params.queue_size, params.wait_ns)
        self._dropped = 0
        self._started = False
        """Whether a scan has been looked up: drops warn from then on."""
        self._warn = ThrottledWarnings(node.get_logger())
        self.frames = FrameListener(node, self.graph, on_update=self.process)
        self._timer = node.create_timer(RETRY_PERIOD, self.process)
        self._on_clear = on_clear
        # As tf2_ros' Buffer does: after a jump back the frames are from another time line.
        self._jump_handle = on_jump_back(node, self.on_time_jump)

    def subscribe(self, topic: str = 'scan') -> Subscription:
        """The ``scan`` subscription into ``add`` (depth ``queue_size``), logging its matches.

        A best-effort scan sent before the match is lost: a launcher waits for ``MATCHED``'s line.
        """
        def matched(info: QoSSubscriptionMatchedInfo) -> None:
            n = info.current_count
            self._node.get_logger().info(MATCHED.format(topic=sub.topic_name, count=n,
                                                        s='s' * (n != 1)))

        qos = QoSProfile(history=SENSOR.history, depth=max(SENSOR.depth, self.params.queue_size),
                         reliability=SENSOR.reliability, durability=SENSOR.durability)
        sub = self._node.create_subscription(
            LaserScan, topic, self._on_scan, qos,
            event_callbacks=SubscriptionEventCallbacks(matched=matched))
        return sub

    def on_time_jump(self, what: str) -> None:
        """The clock jumped back or changed source (``what``): clear the frames and the queue."""
        dropped = len(self._queue)
        self.clear()
        self._warn('time', f'{what}: dynamic frames cleared, {dropped} waiting scan(s) dropped')
        if self._on_clear is not None:
            self._on_clear()

    @property
    def dropped(self) -> int:
        """Scans dropped so far (bad, expired or pushed out of the queue)."""
        return self._dropped

    @property
    def pending(self) -> int:
        """Scans waiting for their transforms."""
        return len(self._queue)

    def _on_scan(self, msg: LaserScan, info: Mapping[str, Any]) -> None:
        self.add(msg, info)

    def add(self, msg: LaserScan, info: Mapping[str, Any] | None = None) -> None:
        """Queue the scan, try all pending (drop it if DDS received it before the last jump)."""
        now = self._node.get_clock().now().nanoseconds
        if info is not None and self.frames.received_before_clear(info):
            self._drop(msg, 'before the jump', 'received before the clock jumped')
            return
        pushed = self._queue.push(msg, now)
        if pushed is not None:
            old, error = pushed
            self._drop(old, FULL, f'the queue is full ({self.params.queue_size} scans '
                       f'waiting); last error: {error or "none"}')
        self.process()

    def process(self) -> None:
        """Hand on every pending scan whose chain is covered; drop the expired ones."""
        self._queue.process(self._node.get_clock().now().nanoseconds, self.lookup, self._ready,
                            self._dropped_by_queue)

    def _ready(self, msg: LaserScan, frames: ScanFrames) -> None:
        self._started = True
        try:
            self._handle(msg, frames)
        except BadScan as exc:
            self._drop(msg, BAD, str(exc))

    def _dropped_by_queue(self, msg: LaserScan, kind: str, exc: Exception) -> None:
        if kind == TOO_OLD:
            self._drop(msg, kind, f'older than every sample of the chain: {exc}')
        elif kind == EXPIRED:
            self._drop(msg, kind, f'no transform {self.params.global_frame!r} <- '
                       f'{self.frame_of(msg)!r} after {self.params.wait_ns / SECOND_NS:g} s: '
                       f'{exc}')
        else:
            self._drop(msg, kind, str(exc))

    def lookup(self, msg: LaserScan) -> ScanFrames:
        """The scan's arrays and transforms; ``FrameError`` while the chain does not cover it.

        ``ExtrapolationError`` with ``before``: older than every sample; ``BadScan``: bad fields.
        """
        ranges, intensities = adapters.scan_arrays(msg)
        stamp_ns = adapters.stamp_to_ns(msg.header.stamp)
        try:
            laser2global = lookup_scan(self.graph, self.params.global_frame, self.frame_of(msg),
                                       stamp_ns, ranges.size, msg.time_increment)
        except FrameError:
            raise
        except ValueError as exc:
            raise BadScan(f'bad scan: {exc}') from None
        return ScanFrames(stamp_ns, ranges, intensities, laser2global)

    def frame_of(self, msg: LaserScan) -> str:
        """The scan's frame: ``sensor_frame`` if set, else its header's."""
        return self.params.sensor_frame or msg.header.frame_id

    def clear(self) -> None:
        """Forget the dynamic links and every pending scan; the static links stay, as in tf2."""
        self.frames.clear()
        self._queue.clear()

    def _drop(self, msg: LaserScan, kind: str, reason: str) -> None:
        """Count and log a dropped scan (for want of frames: info level until the start)."""
        self._dropped += 1
        stamp = adapters.stamp_to_ns(msg.header.stamp) / SECOND_NS
        self._warn(kind, f'dropped the scan stamped {stamp:.3f} s '
                   f'({self._dropped} dropped so far): {reason}',
                   warn=self._started or kind == BAD)
