"""scan_replayer: publish the rows of a ``laserscan.dat`` file as ``sensor_msgs/LaserScan``.

Topics and parameters: README.md ("Nodes", "scan_replayer"). Rows cycle, stamped with the node
clock's now; invalid beams go out as they are. ``publish_rate`` 0: the first row once, when a
subscriber is matched (best-effort messages are not kept).
"""

from __future__ import annotations

from collections.abc import Sequence
import math

from rclpy.node import Node
from sensor_msgs.msg import LaserScan

from planar_robot import PACKAGE, adapters
from planar_robot.nodes.common import ConfigError, declare, installed_file, require, run
from planar_robot.nodes.laser_mount import declare_laser_mount
from planar_robot.nodes.tf import StaticFrameBroadcaster
from planar_robot.qos import SENSOR
from planar_robot.scan import ScanFileError, angle_increment_for, load_scan

DEFAULT_SCAN = 'data/laserscan.dat'
MAX_RATE = 1000.0
ONCE_POLL = 0.1
"""Seconds between checks for a first subscriber when publishing once."""


class ScanReplayer(Node):
    """Replays a scan file on ``scan`` and latches the laser mount on ``/tf_static``."""

    def __init__(self) -> None:
        super().__init__('scan_replayer')
        scan_file = declare(self, 'scan_file', installed_file(DEFAULT_SCAN),
                            'scan file: ranges in m, one scan per row (laserscan.dat format)',
                            read_only=True)
        rate = declare(self, 'publish_rate', 10.0, 'scans per second (Hz); 0 publishes once',
                       read_only=True, min_value=0.0, max_value=MAX_RATE)
        laser = declare_laser_mount(self)
        self.frame_id, base_frame, mount_pose = laser.frame_id, laser.base_frame, laser.pose
        self.angle_min = declare(self, 'angle_min', -math.pi / 2,
                                 'angle of the first beam (rad, laser frame)', read_only=True)
        angle_max = declare(self, 'angle_max', math.pi / 2,
                            'angle of the last beam (rad, laser frame)', read_only=True)
        self.range_min = declare(self, 'range_min', 0.02, 'shortest valid range (m)',
                                 read_only=True, min_value=0.0)
        self.range_max = declare(self, 'range_max', 30.0, 'longest valid range (m)',
                                 read_only=True, min_value=0.0)
        self.scan_time = declare(self, 'scan_time', 0.1, 'time between scans (s), as sent',
                                 read_only=True, min_value=0.0)
        self.time_increment = declare(
            self, 'time_increment', 0.0,
            'time between beams (s); 0: every beam at the stamp (an instantaneous scan)',
            read_only=True)
        require(bool(scan_file), 'scan_file',
                f'no default: {PACKAGE} is not installed (run `make setup`); set it')
        require(self.range_max > self.range_min, 'range_max',
                f'must exceed range_min ({self.range_min}), got {self.range_max}')
        require(math.isfinite(self.time_increment), 'time_increment', 'must be finite')
        try:
            self.scans = load_scan(scan_file)
        except ScanFileError as exc:
            raise ConfigError(f"parameter 'scan_file': {exc}") from None
        beams = self.scans.shape[1]
        try:
            self.angle_increment = angle_increment_for(beams, self.angle_min, angle_max)
        except ValueError as exc:
            raise ConfigError(f"parameters 'angle_min'/'angle_max' for {scan_file}: "
                              f'{exc}') from None
        require(self.scan_time == 0.0
                or (beams - 1) * abs(self.time_increment) <= self.scan_time + 1e-12,
                'time_increment', f'{beams - 1} x {self.time_increment} s exceeds scan_time '
                f'({self.scan_time} s): the beams would overlap the next scan')

        self._scan_pub = self.create_publisher(LaserScan, 'scan', SENSOR)
        self._static_tf = StaticFrameBroadcaster(self)
        self._static_tf.send([adapters.pose_to_transform(
            mount_pose, base_frame, self.frame_id, self.get_clock().now().nanoseconds)])
        self._count = 0
        self.get_logger().info(
            f'{scan_file}: {self.scans.shape[0]} scan(s) of {beams} beams, '
            f'{"once" if rate == 0.0 else f"at {rate:g} Hz"} in {self.frame_id!r}; mount '
            f'{base_frame} -> {self.frame_id} = {mount_pose.tolist()}')
        if rate == 0.0:
            self._timer = self.create_timer(ONCE_POLL, self._publish_once)
        else:
            self._timer = self.create_timer(1.0 / rate, self.publish_next)

    def _publish_once(self) -> None:
        # Best-effort scans sent before anyone listens are lost: wait for a subscriber.
        if self._scan_pub.get_subscription_count() > 0:
            self._timer.cancel()
            self.publish_next()

    def publish_next(self) -> None:
        """Publish the next row of the file (cycling), stamped now."""
        ranges = self.scans[self._count % self.scans.shape[0]]
        self._count += 1
        self._scan_pub.publish(adapters.laser_scan(
            ranges, self.frame_id, self.get_clock().now().nanoseconds, self.angle_min,
            self.angle_increment, self.range_min, self.range_max, self.scan_time,
            self.time_increment))


def main(args: Sequence[str] | None = None) -> int:
    """Entry point: ``scan_replayer --ros-args -p scan_file:=...``."""
    return run(ScanReplayer, args)


if __name__ == '__main__':
    raise SystemExit(main())
