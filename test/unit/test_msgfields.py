"""One field reader for both kinds of message: rclpy's and rosbags' (the same CDR bytes)."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_array_equal
import pytest
from rclpy.serialization import serialize_message

from planar_robot import adapters, msgfields
from planar_robot.msgtypes import decode
from planar_robot.projection import cloud_dtype

STAMP_NS = 1_700_000_123_456_789_012


def both(msg: object, msgtype: str) -> tuple[object, object]:
    """The rclpy message and rosbags' decoding of its serialized bytes."""
    return msg, decode(serialize_message(msg), msgtype)


def test_a_cloud_reads_the_same_from_either() -> None:
    points = np.zeros(4, dtype=cloud_dtype(False))
    points['x'], points['y'], points['index'] = [1.5, -2.0, 3.25, 0.0], [0.5, 1.0, -1.0, 2.0], \
        [0, 3, 7, 9]
    for msg in both(adapters.point_cloud(points, 'odom', STAMP_NS), 'sensor_msgs/msg/PointCloud2'):
        assert_array_equal(msgfields.point_cloud_array(msg), points)
        xy = msgfields.point_cloud_array(msg, ('x', 'y'))
        assert xy.dtype.names == ('x', 'y')
        assert_array_equal(xy['x'], points['x'])


def test_a_grid_a_link_an_odometry_and_a_scan_read_the_same_from_either() -> None:
    values = np.arange(-1, 14, dtype=np.int8).reshape(3, 5)
    pose = np.array([1.0, -2.0, 0.75])
    msgs = {
        'nav_msgs/msg/OccupancyGrid': adapters.occupancy_grid(values, 0.05, np.array([-1.0, 2.0]),
                                                              'odom', STAMP_NS),
        'geometry_msgs/msg/TransformStamped': adapters.pose_to_transform(pose, 'odom', 'base',
                                                                         STAMP_NS),
        'nav_msgs/msg/Odometry': adapters.odometry(pose, 0.1, 0.2, 'odom', 'base', STAMP_NS,
                                                   np.zeros(6), np.zeros(6)),
        'sensor_msgs/msg/LaserScan': adapters.laser_scan(np.array([1.0, np.inf, 2.5]), 'laser',
                                                         STAMP_NS, -1.0, 1.0, 0.1, 5.0),
    }
    for msgtype, msg in msgs.items():
        ours, theirs = both(msg, msgtype)
        if msgtype.endswith('OccupancyGrid'):
            got = [msgfields.grid_arrays(m) for m in (ours, theirs)]
            for v, resolution, origin, yaw in got:
                assert_array_equal(v, values)
                assert resolution == pytest.approx(0.05, rel=1e-7) and yaw == 0.0
                assert_array_equal(origin, [-1.0, 2.0])
        elif msgtype.endswith('TransformStamped'):
            a, b = (msgfields.transform_to_pose(m) for m in (ours, theirs))
            assert a[:3] == b[:3] == ('odom', 'base', STAMP_NS)
            assert_array_equal(a[3], b[3])
        elif msgtype.endswith('Odometry'):
            a, b = (msgfields.odometry_to_pose(m) for m in (ours, theirs))
            assert a[0] == b[0] == STAMP_NS
            assert_array_equal(a[1], b[1])
        else:
            a, b = (msgfields.scan_arrays(m) for m in (ours, theirs))
            assert_array_equal(a[0], [1.0, np.inf, 2.5])
            assert_array_equal(a[0], b[0])
            assert a[1] is None and b[1] is None


def test_a_turned_grid_gives_its_yaw_a_short_one_is_refused() -> None:
    msg = adapters.occupancy_grid(np.zeros((2, 2), dtype=np.int8), 0.1, np.zeros(2), 'map', 0)
    msg.info.origin.orientation.z, msg.info.origin.orientation.w = 0.6, 0.8
    assert msgfields.grid_arrays(msg)[3] == pytest.approx(2 * np.arctan2(0.6, 0.8), abs=1e-12)
    msg.info.width = 3
    with pytest.raises(ValueError, match='holds 4 cells, not width x height = 3 x 2'):
        msgfields.grid_arrays(msg)


def test_sec_nanosec_splits_integer_nanoseconds() -> None:
    assert msgfields.sec_nanosec(STAMP_NS) == (1_700_000_123, 456_789_012)
    assert msgfields.sec_nanosec(-1) == (-1, 999_999_999)
