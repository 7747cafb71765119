"""scan_to_world as a process over real DDS: world clouds at the scan's stamp, waits, drops."""

from __future__ import annotations

import math
from pathlib import Path
import subprocess
import time
from typing import Any

import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest
from rclpy.duration import Duration
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan, PointCloud2

from planar_robot import adapters, kinematics
from planar_robot.qos import LATCHED, SENSOR
from planar_robot.room import load_room
from planar_robot.scan import load_scan, valid_mask
from planar_robot.se2 import pose_to_matrix
from planar_robot.testing.fixtures import (
    collect,
    executable,
    frame_publishers,
    now_ns,
    tf_of,
    wait_for,
)

ROOT = Path(__file__).resolve().parents[2]
STARTUP = 15.0
"""Seconds allowed for processes to start and discover each other (discovery: up to 2.5 s)."""
LAB_ROBOT = (5.0, -7.0, -math.pi / 4)
LAB_MOUNT = (0.2, 0.0, math.pi)
POINT_TOL = 1e-5
"""m: float32 ranges, angles and cloud coordinates at 13 m are each good to ~1e-6 m."""
ROUNDING = 0.005
"""m: the scan file's two decimals put each range within 5 mm of the true one."""
SEPARATION = 0.4
"""m: wheel separation of the test's arcs."""


def lab_points(ranges: np.ndarray, index: np.ndarray, robot: tuple[float, ...]) -> np.ndarray:
    """The lab's formula T_robot @ T_mount @ p for beams ``index`` of a -pi/2..pi/2 scan."""
    angles = np.linspace(-math.pi / 2, math.pi / 2, ranges.size)[index]
    p = np.stack([ranges[index] * np.cos(angles), ranges[index] * np.sin(angles),
                  np.ones(index.size)])
    return (pose_to_matrix(*robot) @ pose_to_matrix(*LAB_MOUNT) @ p)[:2].T


def cloud_xy(msg: PointCloud2) -> tuple[np.ndarray, np.ndarray]:
    cloud = adapters.point_cloud_array(msg)
    return np.stack([cloud['x'], cloud['y']], axis=-1).astype(np.float64), cloud


def test_1_lab_scene_points_on_the_room_walls(spawn: Any, node: Any, spin: Any) -> None:
    clouds = collect(node, PointCloud2, 'cloud', SENSOR)
    spawn('diffdrive_sim', '--ros-args', '-p', f'initial_pose:={list(LAB_ROBOT)}')
    spawn('scan_replayer')
    spawn('scan_to_world')
    wait_for(lambda: len(clouds) >= 3, STARTUP, spin=spin)
    ranges = load_scan(ROOT / 'data' / 'laserscan.dat')[0]
    room = load_room(ROOT / 'data' / 'room.yaml')
    for msg in clouds:
        assert msg.header.frame_id == 'odom'
        assert [f.name for f in msg.fields] == ['x', 'y', 'z', 'index']
        xy, cloud = cloud_xy(msg)
        index = cloud['index'].astype(np.intp)
        assert_array_equal(index, np.arange(ranges.size))  # every beam of the file is valid
        assert_allclose(xy, lab_points(ranges, index, LAB_ROBOT), atol=POINT_TOL, rtol=0)
        assert np.max(room.distance(xy)) <= ROUNDING + POINT_TOL
        assert np.all(cloud['z'] == 0.0)


def link(pose: Any, parent: str, child: str, stamp_ns: int) -> Any:
    """A TFMessage with one planar link: ``child`` at ``pose`` in ``parent``."""
    return tf_of(adapters.pose_to_transform(np.asarray(pose, dtype=float), parent, child,
                                            stamp_ns))


def send(pub: Any, messages: list[Any], spin: Any, times: int = 5) -> None:
    """Publish ``messages`` ``times`` times, 0.1 s apart.

    The same samples again change nothing; a reliable volatile reader that had not matched
    the writer yet (the writer can match first) misses only the first copies.
    """
    for _ in range(times):
        for msg in messages:
            pub.publish(msg)
        spin(0.1)


def start_world(spawn: Any, node: Any, spin: Any, *args: str) -> tuple[Any, Any, Any, Any]:
    """scan_to_world plus the test's publishers of scans and frames, all matched."""
    proc = spawn('scan_to_world', '--ros-args', *args)
    scan_pub = node.create_publisher(LaserScan, 'scan', SENSOR)
    frames_pub, static_pub = frame_publishers(node)
    wait_for(lambda: all(p.get_subscription_count() > 0
                         for p in (scan_pub, frames_pub, static_pub)), STARTUP, spin=spin)
    return proc, scan_pub, frames_pub, static_pub


def publish_until_cloud(scan_pub: Any, scan: LaserScan, clouds: list[Any], spin: Any,
                        timeout: float = STARTUP) -> PointCloud2:
    """Send ``scan`` (best effort) every 0.2 s until a cloud with its stamp comes back."""
    stamp = adapters.stamp_to_ns(scan.header.stamp)
    last = [-math.inf]

    def arrived() -> PointCloud2 | None:
        for msg in clouds:
            if adapters.stamp_to_ns(msg.header.stamp) == stamp:
                return msg
        if time.monotonic() - last[0] > 0.2:
            scan_pub.publish(scan)
            last[0] = time.monotonic()
        return None

    return wait_for(arrived, timeout, spin=spin)


def lab_scan(stamp_ns: int, ranges: np.ndarray, time_increment: float = 0.0,
             intensities: np.ndarray | None = None, range_min: float = 0.02,
             range_max: float = 30.0) -> LaserScan:
    inc = math.pi / (ranges.size - 1)
    return adapters.laser_scan(ranges, 'laser', stamp_ns, -math.pi / 2, inc, range_min,
                               range_max, 0.1, time_increment, intensities)


@pytest.mark.parametrize('time_increment', [0.0, 0.001])
def test_2_moving_robot_uses_the_pose_at_the_scan_stamp(spawn: Any, node: Any, spin: Any,
                                                        time_increment: float) -> None:
    clouds = collect(node, PointCloud2, 'cloud', SENSOR)
    _, scan_pub, frames_pub, static_pub = start_world(spawn, node, spin)
    t0 = now_ns(node)
    static_pub.publish(link(LAB_MOUNT, 'base_link', 'laser', t0))
    # The robot drives an arc at 1 m/s, turning at 0.5 rad/s: samples every 0.1 s, 2 s.
    v_left, v_right = kinematics.body_to_wheels(1.0, 0.5, SEPARATION)
    send(frames_pub, [link(kinematics.diffdrive([0.0, 0.0, 0.0], v_left, v_right, 0.1 * k,
                                                SEPARATION), 'odom', 'base_link',
                           t0 + k * 100_000_000) for k in range(21)], spin)
    ranges = np.full(361, 3.0)
    stamp = t0 + 550_000_000  # between samples 5 and 6, long before the latest (k = 20)
    msg = publish_until_cloud(scan_pub, lab_scan(stamp, ranges, time_increment), clouds, spin)
    assert msg.header.frame_id == 'odom'
    xy, cloud = cloud_xy(msg)
    index = cloud['index'].astype(np.intp)
    assert_array_equal(index, np.arange(361))
    beam_t = 0.55 + index * time_increment  # s after t0: the truth is the arc at that time
    truth = kinematics.diffdrive([0.0, 0.0, 0.0], v_left, v_right, beam_t, SEPARATION)
    expected = np.vstack([lab_points(ranges, np.array([i]), tuple(pose))
                          for i, pose in zip(index, truth)])
    # Exact interpolation (constant twist): the chord would be off by ~v w dt^2 / 8 = 6e-4 m.
    assert_allclose(xy, expected, atol=POINT_TOL, rtol=0)
    latest = lab_points(ranges, index, tuple(kinematics.diffdrive([0.0, 0.0, 0.0], v_left,
                                                                  v_right, 2.0, SEPARATION)))
    assert np.min(np.linalg.norm(xy - latest, axis=1)) > 0.5


def test_2_a_scan_waits_in_the_queue_for_late_frames(spawn: Any, node: Any,
                                                     spin: Any) -> None:
    clouds = collect(node, PointCloud2, 'cloud', SENSOR)
    _, scan_pub, frames_pub, static_pub = start_world(spawn, node, spin,
                                                      '-p', 'wait_timeout:=20.0',
                                                      '-p', 'global_frame:=map',
                                                      '-p', 'sensor_frame:=lidar')
    t0 = now_ns(node)
    # Frame names from parameters: map -> base_link -> lidar (the scans still say 'laser').
    static_pub.publish(link(LAB_MOUNT, 'base_link', 'lidar', t0))
    send(frames_pub, [link([0.1 * k, 0.0, 0.0], 'map', 'base_link', t0 + k * 100_000_000)
                      for k in range(2)], spin)  # odometry up to t0 + 0.1 s only
    ranges = np.full(361, 2.0)
    scan = lab_scan(t0 + 300_000_000, ranges)
    for _ in range(5):  # best effort: send it a few times; every copy must wait
        scan_pub.publish(scan)
        spin(0.1)
    with pytest.raises(TimeoutError):  # no cloud while the chain stops at t0 + 0.1 s
        wait_for(lambda: clouds, 1.0, spin=spin)
    frames_pub.publish(link([0.5, 0.0, 0.0], 'map', 'base_link', t0 + 500_000_000))
    wait_for(lambda: clouds, STARTUP, spin=spin)  # from the queue: no scan was sent since
    xy, cloud = cloud_xy(clouds[0])
    assert clouds[0].header.frame_id == 'map'
    assert adapters.stamp_to_ns(clouds[0].header.stamp) == t0 + 300_000_000
    index = cloud['index'].astype(np.intp)
    assert_allclose(xy, lab_points(ranges, index, (0.3, 0.0, 0.0)), atol=POINT_TOL, rtol=0)


def test_2_a_burst_of_queue_size_scans_is_all_projected(spawn: Any, node: Any,
                                                       spin: Any) -> None:
    """A node behind its scans (a fast clock, a busy CPU) holds ``queue_size`` in its reader.

    The scans come faster than it projects them; with the sensor profile's depth (5) all but
    the newest 5 would be lost. It logs its matched publishers: the burst waits for that line.
    """
    burst = 40
    clouds = collect(node, PointCloud2, 'cloud', QoSProfile(
        depth=burst, reliability=ReliabilityPolicy.BEST_EFFORT))
    proc, scan_pub, frames_pub, static_pub = start_world(spawn, node, spin,
                                                         '-p', f'queue_size:={burst}')
    wait_for(lambda: '/scan: 1 publisher matched' in proc.output, STARTUP, spin=spin)
    t0 = now_ns(node)
    static_pub.publish(link(LAB_MOUNT, 'base_link', 'laser', t0))
    send(frames_pub, [link(LAB_ROBOT, 'odom', 'base_link', t0 + k * 100_000_000)
                      for k in range(11)], spin, times=1)
    assert frames_pub.wait_for_all_acked(Duration(seconds=STARTUP))
    stamps = [t0 + 50_000_000 + k * 20_000_000 for k in range(burst)]
    ranges = np.full(361, 2.0)
    for stamp in stamps:  # at once, as a clock 10x fast delivers 1 s of scans
        scan_pub.publish(lab_scan(stamp, ranges))
    wait_for(lambda: len(clouds) >= burst, STARTUP, spin=spin)
    assert [adapters.stamp_to_ns(m.header.stamp) for m in clouds] == stamps
    assert_allclose(cloud_xy(clouds[-1])[0], lab_points(ranges, np.arange(361), LAB_ROBOT),
                    atol=POINT_TOL, rtol=0)


def drops(proc: Any, level: str, what: str = '') -> list[str]:
    """The node's log lines at ``level`` (INFO, WARN) about a dropped scan (saying ``what``)."""
    return [line for line in proc.output.splitlines()
            if line.startswith(f'[{level}]') and 'dropped the scan' in line and what in line]


def test_3_no_frames_drops_at_info_until_the_chain_starts_then_warns(spawn: Any, node: Any,
                                                                     spin: Any) -> None:
    clouds = collect(node, PointCloud2, 'cloud', SENSOR)
    proc = spawn('scan_to_world', '--ros-args', '-p', 'wait_timeout:=0.3')
    spawn('scan_replayer')  # scans at 10 Hz and the mount; nobody publishes odom -> base_link
    # The missing frame, by name (a scan that beat the latched mount may name 'laser'); a
    # start (the chain never seen yet): info, no warning.
    wait_for(lambda: drops(proc, 'INFO', "unknown frame 'odom'"), STARTUP, spin=spin)
    assert 'after 0.3 s' in drops(proc, 'INFO', "unknown frame 'odom'")[0]
    assert not drops(proc, 'WARN')
    assert not clouds and proc.popen.poll() is None
    # Frames arrive: the node, still running, projects the scans again.
    frames_pub, _ = frame_publishers(node)
    timer = node.create_timer(0.02, lambda: frames_pub.publish(link(
        LAB_ROBOT, 'odom', 'base_link', now_ns(node))))
    wait_for(lambda: len(clouds) >= 3, STARTUP, spin=spin)
    assert proc.popen.poll() is None
    assert all(m.width == 361 for m in clouds)
    # The frames stop after the chain has started: the scans past them drop with a warning.
    assert not drops(proc, 'WARN')
    node.destroy_timer(timer)
    wait_for(lambda: drops(proc, 'WARN', 'after the last sample'), STARTUP, spin=spin)
    assert 'after 0.3 s' in drops(proc, 'WARN', 'after the last sample')[0]


def test_3_a_scan_older_than_the_chain_is_info_at_the_start_a_warning_after(
        spawn: Any, node: Any, spin: Any) -> None:
    clouds = collect(node, PointCloud2, 'cloud', SENSOR)
    proc, scan_pub, frames_pub, static_pub = start_world(spawn, node, spin)
    t0 = now_ns(node)
    static_pub.publish(link(LAB_MOUNT, 'base_link', 'laser', t0))
    send(frames_pub, [link(LAB_ROBOT, 'odom', 'base_link', t0 + k * 10**8)
                      for k in range(11)], spin, times=2)
    ranges = np.full(361, 2.0)

    def drop_of(scan: LaserScan, level: str) -> list[str]:
        """Send ``scan`` every 0.2 s until the node logs its drop at ``level``."""
        stamp = f'dropped the scan stamped {adapters.stamp_to_ns(scan.header.stamp) / 1e9:.3f}'
        sent = [-math.inf]

        def logged() -> list[str]:
            if time.monotonic() - sent[0] > 0.2:
                scan_pub.publish(scan)
                sent[0] = time.monotonic()
            return [line for line in drops(proc, level, 'older than every sample')
                    if stamp in line]

        return wait_for(logged, STARTUP, spin=spin)

    # A scan from before the chain's first sample, as at a start (the scanner came up first).
    drop_of(lab_scan(t0 - 10**8, ranges), 'INFO')
    assert not drops(proc, 'WARN')
    publish_until_cloud(scan_pub, lab_scan(t0 + 5 * 10**8, ranges), clouds, spin)
    # The chain has started: the same kind of scan is now worth a warning.
    drop_of(lab_scan(t0 - 2 * 10**8, ranges), 'WARN')
    assert proc.exited() is None


def test_3_the_wait_queue_is_bounded(spawn: Any, node: Any, spin: Any) -> None:
    proc = spawn('scan_to_world', '--ros-args', '-p', 'wait_timeout:=30.0',
                 '-p', 'queue_size:=2')
    spawn('scan_replayer')  # 10 Hz, and nothing ever covers odom <- laser
    wait_for(lambda: 'the queue is full (2 scans waiting)' in proc.output, STARTUP, spin=spin)
    assert proc.popen.poll() is None


def test_4_invalid_beams_are_excluded_counts_match_the_mask(spawn: Any, node: Any,
                                                            spin: Any) -> None:
    clouds = collect(node, PointCloud2, 'cloud', SENSOR)
    proc, scan_pub, frames_pub, static_pub = start_world(spawn, node, spin)
    t0 = now_ns(node)
    static_pub.publish(link(LAB_MOUNT, 'base_link', 'laser', t0))
    send(frames_pub, [link(LAB_ROBOT, 'odom', 'base_link', t0 + k * 500_000_000)
                      for k in range(3)], spin)
    rng = np.random.default_rng(44)
    ranges = rng.uniform(0.5, 9.0, size=361)
    bad = rng.choice(np.arange(2, 361), size=60, replace=False)
    ranges[bad[:15]] = np.nan
    ranges[bad[15:30]] = np.inf
    ranges[bad[30:40]] = -1.0
    ranges[bad[40:50]] = 0.1      # below range_min = 0.2
    ranges[bad[50:]] = 12.0       # above range_max = 10
    ranges[0], ranges[1] = 0.2, 10.0   # both bounds are valid (inclusive)
    intensities = rng.uniform(0.0, 1000.0, size=361)
    mask = valid_mask(ranges.astype(np.float32), 0.2, 10.0)
    assert mask.sum() == 361 - 60
    with_i = publish_until_cloud(scan_pub, lab_scan(t0 + 10**8, ranges, 0.0, intensities,
                                                    0.2, 10.0), clouds, spin)
    assert [f.name for f in with_i.fields] == ['x', 'y', 'z', 'intensity', 'index']
    xy, cloud = cloud_xy(with_i)
    assert with_i.width == mask.sum()
    assert_array_equal(cloud['index'], np.flatnonzero(mask))
    assert_allclose(cloud['intensity'], intensities[mask], rtol=1e-7)
    index = cloud['index'].astype(np.intp)
    assert_allclose(xy, lab_points(ranges.astype(np.float32).astype(np.float64), index,
                                   LAB_ROBOT), atol=POINT_TOL, rtol=0)
    without_i = publish_until_cloud(scan_pub, lab_scan(t0 + 2 * 10**8, ranges, 0.0, None,
                                                       0.2, 10.0), clouds, spin)
    assert [f.name for f in without_i.fields] == ['x', 'y', 'z', 'index']
    assert without_i.width == mask.sum()
    # No valid beam at all: an empty cloud, and the node keeps running.
    empty = publish_until_cloud(scan_pub, lab_scan(t0 + 3 * 10**8, np.full(361, np.nan)),
                                clouds, spin)
    assert empty.width == 0 and len(empty.data) == 0
    # A scan with a broken angle is dropped with a warning; the next good one goes through.
    broken = lab_scan(t0 + 4 * 10**8, ranges)
    broken.angle_increment = math.nan

    def refused() -> bool:  # best effort: resend until the node has seen it
        scan_pub.publish(broken)
        spin(0.2)
        return 'bad scan: angle_min and angle_increment must be finite' in proc.output

    wait_for(refused, STARTUP, spin=spin)
    publish_until_cloud(scan_pub, lab_scan(t0 + 5 * 10**8, ranges), clouds, spin)
    assert not [m for m in clouds if adapters.stamp_to_ns(m.header.stamp) == t0 + 4 * 10**8]
    assert proc.popen.poll() is None


def test_6_a_clock_jump_back_clears_the_dynamic_frames_and_keeps_the_mount(
        spawn: Any, node: Any, spin: Any) -> None:
    """/clock goes 1 s back (less than the 10 s history): the old time line must not mix in."""
    s = 1_000_000_000
    clock_pub = node.create_publisher(Clock, '/clock', LATCHED)
    clock = [1000 * s]  # held, sent every 10 ms (the node's /clock reader is volatile)
    node.create_timer(0.01, lambda: clock_pub.publish(Clock(clock=adapters.ns_to_stamp(
        clock[0]))))
    clouds = collect(node, PointCloud2, 'cloud', SENSOR)
    proc, scan_pub, frames_pub, static_pub = start_world(spawn, node, spin, '-p',
                                                         'use_sim_time:=true')
    static_pub.publish(link(LAB_MOUNT, 'base_link', 'laser', 998 * s))  # latched, sent once
    before = (0.0, 0.0, 0.0)  # standing here from 998 s to 1000 s, a sample every 0.1 s
    send(frames_pub, [link(before, 'odom', 'base_link', 998 * s + k * 100_000_000)
                      for k in range(21)], spin, times=2)
    ranges = np.full(361, 2.0)
    index = np.arange(361)
    msg = publish_until_cloud(scan_pub, lab_scan(999 * s + s // 2, ranges), clouds, spin)
    assert_allclose(cloud_xy(msg)[0], lab_points(ranges, index, before), atol=POINT_TOL, rtol=0)
    # Every old sample in the node's reader before the jump: a reliable writer repairs a lost
    # sample at its next heartbeat (seconds later), which would bring the old time line back
    # after the clear.
    assert frames_pub.wait_for_all_acked(Duration(seconds=STARTUP))
    # ... and taken by the node: one that is still queued when the clock jumps would go into
    # the cleared buffer (seen once in a loaded run: the cloud below on the old time line).
    # A reader takes one writer's samples in order, so once a last sample, sent after them
    # all, gives a cloud, every one before it is in.
    last = 1000 * s + 50_000_000
    send(frames_pub, [link(before, 'odom', 'base_link', last)], spin, times=1)
    publish_until_cloud(scan_pub, lab_scan(last, ranges), clouds, spin)
    clock[0] = 999 * s
    try:
        wait_for(lambda: 'time jumped back 1.000 s' in proc.output, STARTUP, spin=spin)
    except TimeoutError:
        raise AssertionError(proc.output) from None
    assert 'dynamic frames cleared' in proc.output
    # The new time line: the robot at LAB_ROBOT, two samples around 999.05 s; in the old one
    # it stood at the origin at 999.0 and 999.1 s, which must be gone.
    send(frames_pub, [link(LAB_ROBOT, 'odom', 'base_link', stamp)
                      for stamp in (998 * s + 900_000_000, 999 * s + 200_000_000)], spin)
    msg = publish_until_cloud(scan_pub, lab_scan(999 * s + 50_000_000, ranges), clouds, spin)
    assert_allclose(cloud_xy(msg)[0], lab_points(ranges, index, LAB_ROBOT), atol=POINT_TOL,
                    rtol=0)
    assert proc.exited() is None


def test_5_bad_configuration_exits_naming_the_parameter(ros_env: dict[str, str]) -> None:
    done = subprocess.run([executable('scan_to_world'), '--ros-args', '-p',
                           'wait_timeout:=-1.0'], env=ros_env, capture_output=True, text=True,
                          timeout=STARTUP)
    assert done.returncode == 2
    assert "error: parameter 'wait_timeout'" in done.stdout + done.stderr
