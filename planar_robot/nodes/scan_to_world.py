"""scan_to_world: project each ``LaserScan`` into the global frame as a ``PointCloud2``.

Keeps a frame graph (core ``frames``) fed by ``/tf`` (dynamic links) and ``/tf_static`` (the
mount), as a tf2 listener would; looks up ``global_frame <- laser`` at the scan's stamp,
interpolated between pose samples, and per beam (``stamp + i * time_increment``) when
``time_increment`` != 0. A scan whose chain is not covered yet waits in a bounded queue,
retried whenever a frame arrives and on a timer, for up to ``wait_timeout`` s (node clock);
then it is dropped with a throttled warning naming the missing link. A clock jumping back (a
/clock reset, a looping bag's clock) clears the dynamic links and the waiting scans, as
tf2_ros' Buffer does (the static mount is kept). The cloud (QoS SENSOR,
frame ``global_frame``, the scan's stamp) holds the valid beams only: x, y, z float32 [,
intensity float32], index uint32.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from rclpy.clock import ClockChange, JumpThreshold, TimeJump
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import LaserScan, PointCloud2

from planar_robot import adapters
from planar_robot._typing import SECOND_NS
from planar_robot.frames import ExtrapolationError, FrameError, FrameGraph
from planar_robot.nodes.common import ThrottledWarnings, declare, require, run
from planar_robot.nodes.tf import FrameListener
from planar_robot.projection import beam_stamps, scan_cloud
from planar_robot.qos import SENSOR

RETRY_PERIOD = 0.05
"""Seconds between timer retries of the pending scans (drop latency past wait_timeout)."""


@dataclass
class _Pending:
    msg: LaserScan
    received_ns: int
    error: str = ''


class _Drop(Exception):
    """A scan that can never be projected (bad fields, or older than the chain's samples)."""


class ScanToWorld(Node):
    """LaserScan in, PointCloud2 in the global frame out; one cloud per projected scan."""

    def __init__(self) -> None:
        super().__init__('scan_to_world')
        self.global_frame = declare(self, 'global_frame', 'odom',
                                    'frame of the clouds (the chain must reach it)',
                                    read_only=True)
        self.sensor_frame = declare(self, 'sensor_frame', '',
                                    "the scans' frame; '' uses each scan's header.frame_id",
                                    read_only=True)
        wait = declare(self, 'wait_timeout', 0.5,
                       'how long a scan may wait for its transforms (s) before it is dropped',
                       min_value=0.0, max_value=60.0, read_only=True)
        self.queue_size = declare(self, 'queue_size', 20, 'scans waiting for transforms, at most',
                                  min_value=1, max_value=10000, integer=True, read_only=True)
        history = declare(self, 'buffer_length', 10.0, 'frame history kept (s)',
                          min_value=0.1, max_value=3600.0, read_only=True)
        require(bool(self.global_frame), 'global_frame', 'must be a frame id, got an empty one')
        self.wait_ns = int(round(wait * SECOND_NS))
        self.graph = FrameGraph(history_ns=int(round(history * SECOND_NS)))
        self._pending: deque[_Pending] = deque()
        self._dropped = 0
        self._warn = ThrottledWarnings(self.get_logger())

        self._cloud_pub = self.create_publisher(PointCloud2, 'cloud', SENSOR)
        self.create_subscription(LaserScan, 'scan', self.on_scan, SENSOR)
        self.frames = FrameListener(self, self.graph, on_update=self.process)
        self.create_timer(RETRY_PERIOD, self.process)
        # As tf2_ros' Buffer does: after a jump back the frames are from another time line.
        self._jump_handle = self.get_clock().create_jump_callback(
            JumpThreshold(min_forward=None, min_backward=Duration(nanoseconds=-1),
                          on_clock_change=True), post_callback=self.on_time_jump)
        self.get_logger().info(f'projecting scans into {self.global_frame!r}, waiting up to '
                               f'{wait:g} s for transforms ({self.queue_size} scans at most)')

    def on_time_jump(self, jump: TimeJump) -> None:
        """The clock jumped back or changed source: clear the dynamic frames and the queue."""
        dropped = len(self._pending)
        self.frames.clear()
        self._pending.clear()
        what = ('the clock changed source' if jump.clock_change in (
            ClockChange.ROS_TIME_ACTIVATED, ClockChange.ROS_TIME_DEACTIVATED)
            else f'time jumped back {-jump.delta.nanoseconds / SECOND_NS:.3f} s')
        self._warn('time', f'{what}: dynamic frames cleared, {dropped} waiting scan(s) dropped')

    def on_scan(self, msg: LaserScan) -> None:
        """Queue the scan and try to project what is pending."""
        self._pending.append(_Pending(msg, self.get_clock().now().nanoseconds))
        if len(self._pending) > self.queue_size:
            old = self._pending.popleft()
            self._drop(old, 'queue full', f'the queue is full ({self.queue_size} scans waiting); '
                       f'last error: {old.error or "none"}')
        self.process()

    def process(self) -> None:
        """Project every pending scan whose chain is covered; drop the expired ones."""
        now = self.get_clock().now().nanoseconds
        waiting: deque[_Pending] = deque()
        for item in self._pending:
            try:
                cloud = self.project(item.msg)
            except _Drop as exc:
                self._drop(item, 'bad', str(exc))
            except FrameError as exc:
                item.error = str(exc)
                if now - item.received_ns >= self.wait_ns:
                    self._drop(item, 'no transform', f'no transform {self.global_frame!r} <- '
                               f'{self._frame(item.msg)!r} after {self.wait_ns / SECOND_NS:g} s: '
                               f'{exc}')
                else:
                    waiting.append(item)
            else:
                self._cloud_pub.publish(cloud)
        self._pending = waiting

    def project(self, msg: LaserScan) -> PointCloud2:
        """The scan's cloud; ``FrameError`` while the chain does not cover it yet."""
        ranges, intensities = adapters.scan_arrays(msg)
        stamp_ns = adapters.stamp_to_ns(msg.header.stamp)
        frame = self._frame(msg)
        try:
            stamps = (beam_stamps(stamp_ns, ranges.size, msg.time_increment)
                      if msg.time_increment != 0.0 else stamp_ns)
            laser2global = self.graph.lookup(self.global_frame, frame, stamps)
        except ExtrapolationError as exc:
            span = self.graph.time_range(exc.child)
            if span is not None and int(np.min(stamps)) < span[0]:
                raise _Drop(f'older than every sample of the chain: {exc}') from None
            raise
        except FrameError:
            raise
        except ValueError as exc:
            raise _Drop(f'bad scan: {exc}') from None
        try:
            # The graph's transforms are rigid by construction: no re-check per scan.
            cloud = scan_cloud(ranges, msg.angle_min, msg.angle_increment, msg.range_min,
                               msg.range_max, laser2global, intensities, check=False)
        except ValueError as exc:
            raise _Drop(f'bad scan: {exc}') from None
        return adapters.point_cloud(cloud, self.global_frame, stamp_ns)

    def _frame(self, msg: LaserScan) -> str:
        return self.sensor_frame or msg.header.frame_id

    def _drop(self, item: _Pending, kind: str, reason: str) -> None:
        self._dropped += 1
        stamp = adapters.stamp_to_ns(item.msg.header.stamp) / SECOND_NS
        self._warn(kind, f'dropped the scan stamped {stamp:.3f} s '
                   f'({self._dropped} dropped so far): {reason}')


def main(args: Sequence[str] | None = None) -> int:
    """Entry point: ``scan_to_world --ros-args -p global_frame:=odom``."""
    return run(ScanToWorld, args)


if __name__ == '__main__':
    raise SystemExit(main())
