"""scan_to_world: project each ``LaserScan`` into the global frame as a ``PointCloud2``.

The frame chain is ``scan_lookup.ScanLookup``'s. The cloud (QoS SENSOR, frame ``global_frame``,
the scan's stamp) holds the valid beams only: x, y, z float32 [, intensity float32], index
uint32.
"""

from __future__ import annotations

from collections.abc import Sequence

from rclpy.node import Node
from sensor_msgs.msg import LaserScan, PointCloud2

from planar_robot import adapters
from planar_robot.nodes.common import run
from planar_robot.nodes.scan_lookup import (
    BadScan,
    ScanFrames,
    ScanLookup,
    declare_lookup_parameters,
)
from planar_robot.projection import scan_cloud
from planar_robot.qos import SENSOR


class ScanToWorld(Node):
    """LaserScan in, PointCloud2 in the global frame out; one cloud per projected scan."""

    def __init__(self) -> None:
        super().__init__('scan_to_world')
        params = declare_lookup_parameters(self)
        self.global_frame = params.global_frame
        self._cloud_pub = self.create_publisher(PointCloud2, 'cloud', SENSOR)
        self.lookup = ScanLookup(self, params, self.publish_cloud)
        self.graph = self.lookup.graph
        self.lookup.subscribe()
        self.get_logger().info(f'projecting scans into {self.global_frame!r}, waiting up to '
                               f'{params.wait_timeout:g} s for transforms '
                               f'({params.queue_size} scans at most)')

    def publish_cloud(self, msg: LaserScan, frames: ScanFrames) -> None:
        """Publish the cloud of a scan whose transforms are known."""
        self._cloud_pub.publish(self.cloud(msg, frames))

    def project(self, msg: LaserScan) -> PointCloud2:
        """The scan's cloud; ``FrameError`` while the chain does not cover it yet."""
        return self.cloud(msg, self.lookup.lookup(msg))

    def cloud(self, msg: LaserScan, frames: ScanFrames) -> PointCloud2:
        """The cloud of ``msg`` through its looked-up transforms; ``BadScan`` for bad fields."""
        try:
            # The graph's transforms are rigid by construction: no re-check per scan.
            cloud = scan_cloud(frames.ranges, msg.angle_min, msg.angle_increment,
                               msg.range_min, msg.range_max, frames.laser2global,
                               frames.intensities, check=False)
        except ValueError as exc:
            raise BadScan(f'bad scan: {exc}') from None
        return adapters.point_cloud(cloud, self.global_frame, frames.stamp_ns)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point: ``scan_to_world --ros-args -p global_frame:=odom``."""
    return run(ScanToWorld, args)


if __name__ == '__main__':
    raise SystemExit(main())
