"""ScanLookup on a real node in the test's process: /tf over real DDS, the clock set by hand."""

from __future__ import annotations

from collections.abc import Iterator
import math
import time
from typing import Any

import numpy as np
from numpy.testing import assert_allclose
import pytest
import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.time import Time
from sensor_msgs.msg import LaserScan

from planar_robot import adapters
from planar_robot.nodes.scan_lookup import LookupParameters, ScanFrames, ScanLookup
from planar_robot.se2 import pose_to_matrix
from planar_robot.testing.fixtures import frame_publishers, tf_of, wait_for

STARTUP = 15.0
"""Seconds allowed for discovery and delivery between two nodes of one process."""
S = 1_000_000_000
MOUNT = (0.2, 0.0, math.pi)
ROBOT = (5.0, -7.0, -math.pi / 4)
BEAMS = 361


def link(pose: Any, parent: str, child: str, stamp_ns: int) -> Any:
    return tf_of(adapters.pose_to_transform(np.asarray(pose, dtype=float), parent, child,
                                            stamp_ns))


def scan_msg(stamp_ns: int) -> LaserScan:
    return adapters.laser_scan(np.full(BEAMS, 2.0), 'laser', stamp_ns, -math.pi / 2,
                               math.pi / (BEAMS - 1), 0.02, 30.0, 0.1)


class Lookup:
    """A ScanLookup on a node of its own (sim time, set by hand), with its executor."""

    def __init__(self, context: Any) -> None:
        self.node = rclpy.create_node('lookup_under_test', context=context,
                                      parameter_overrides=[Parameter('use_sim_time',
                                                                     value=True)])
        self.handled: list[ScanFrames] = []
        self.lookup = ScanLookup(self.node, LookupParameters('odom', '', 30.0, 5, 10.0),
                                 lambda msg, frames: self.handled.append(frames))
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)

    def set_time(self, ns: int) -> None:
        self.node.get_clock().set_ros_time_override(Time(nanoseconds=ns))

    def spin(self, period: float) -> None:
        self.executor.spin_once(timeout_sec=period)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture
def under_test(ros_context: Any) -> Iterator[Lookup]:
    lookup = Lookup(ros_context)
    try:
        yield lookup
    finally:
        lookup.close()


def test_frames_and_scans_received_before_a_jump_back_and_taken_after_it_are_dropped(
        node: Any, under_test: Lookup) -> None:
    """The order tf2_ros' Buffer gets wrong: received, the clock jumps back, then taken."""
    lookup = under_test.lookup
    under_test.set_time(1000 * S)
    frames_pub, static_pub = frame_publishers(node)
    wait_for(lambda: frames_pub.get_subscription_count() > 0
             and static_pub.get_subscription_count() > 0, STARTUP)
    static_pub.publish(link(MOUNT, 'base_link', 'laser', 998 * S))
    for k in range(21):  # the old time line: standing at the origin from 998 s to 1000 s
        frames_pub.publish(link((0.0, 0.0, 0.0), 'odom', 'base_link', 998 * S + k * S // 10))
    wait_for(lambda: lookup.graph.time_range('base_link') == (998 * S, 1000 * S), STARTUP,
             spin=under_test.spin)
    # One more sample of the old time line, in the node's reader (acknowledged: received)
    # but not taken: the node is not spun until the clock has jumped.
    frames_pub.publish(link((0.0, 0.0, 0.0), 'odom', 'base_link', 1000 * S + S // 10))
    assert frames_pub.wait_for_all_acked(Duration(seconds=STARTUP))
    scan_received_ns = time.time_ns()  # a scan of the old time line, received now
    under_test.set_time(999 * S)  # back 1 s, less than the 10 s history
    assert lookup.graph.parent_of('base_link') is None  # the jump cleared the dynamic links
    assert lookup.graph.parent_of('laser') == 'base_link'  # and kept the mount
    dropped = lookup.dropped
    lookup.add(scan_msg(1000 * S + S // 20), {'received_timestamp': scan_received_ns,
                                              'source_timestamp': scan_received_ns})
    assert lookup.pending == 0 and lookup.dropped == dropped + 1
    # The new time line, in one message: the robot at ROBOT from 998.9 s to 999.2 s. The
    # reader takes one writer's messages in order: once this one is in, the old sample was
    # taken before it (after the jump).
    first, last = 998 * S + 9 * S // 10, 999 * S + 2 * S // 10
    frames_pub.publish(tf_of(*(adapters.pose_to_transform(np.asarray(ROBOT), 'odom',
                                                          'base_link', stamp)
                               for stamp in (first, last))))
    wait_for(lambda: (lookup.graph.time_range('base_link') or (0, 0))[0] == first, STARTUP,
             spin=under_test.spin)
    # The old sample was left out: the chain ends at 999.2 s, not at 1000.1 s.
    assert lookup.graph.time_range('base_link') == (first, last)
    assert lookup.frames.stale == 1
    lookup.add(scan_msg(999 * S + S // 10))  # covered by the new time line
    lookup.add(scan_msg(999 * S + S // 2))  # past it: waits (never between 999.2 and 1000.1)
    assert [f.stamp_ns for f in under_test.handled] == [999 * S + S // 10]
    assert lookup.pending == 1
    assert_allclose(under_test.handled[0].laser2global,
                    pose_to_matrix(*ROBOT) @ pose_to_matrix(*MOUNT), atol=1e-12, rtol=0)
