"""localizer as a process over real DDS: room scans and drifted odometry in, map -> odom out."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from geometry_msgs.msg import PoseWithCovarianceStamped
import numpy as np
from numpy.testing import assert_allclose
from sensor_msgs.msg import LaserScan

from planar_robot import adapters
from planar_robot.qos import COMMAND, SENSOR, STATE
from planar_robot.room import load_room
from planar_robot.scan import beam_angles
from planar_robot.se2 import invert, matrix_to_pose, pose_to_matrix, wrap_angle
from planar_robot.testing.fixtures import (
    collect,
    collect_links,
    frame_publishers,
    now_ns,
    tf_of,
    wait_for,
)

ROOT = Path(__file__).resolve().parents[2]
STARTUP = 20.0
"""Seconds allowed for the process to start (it builds its field) and discover the test."""
MOUNT = (0.2, 0.0, math.pi)
BEAMS = 361
ROOM = load_room(ROOT / 'data' / 'room.yaml')
ROBOT_IN_MAP = matrix_to_pose(pose_to_matrix(5.0, -7.0, -math.pi / 4)
                              @ pose_to_matrix(-1.5, -1.0, math.pi))
"""The survey's start in the room: base_link in map."""
ODOM2MAP = np.array([0.31, -0.22, 0.12])
"""The odometry's error: odom's pose in map (what the localizer must find)."""


def scan_from(base2map: np.ndarray, stamp_ns: int) -> LaserScan:
    laser2map = base2map @ pose_to_matrix(*MOUNT)
    inc = math.pi / (BEAMS - 1)
    ranges = ROOM.cast(laser2map, beam_angles(BEAMS, -math.pi / 2, inc))
    return adapters.laser_scan(ranges, 'laser', stamp_ns, -math.pi / 2, inc, 0.02, 30.0, 0.1,
                               0.0)


def link(pose: Any, parent: str, child: str, stamp_ns: int) -> Any:
    return tf_of(adapters.pose_to_transform(np.asarray(pose, dtype=float), parent, child,
                                            stamp_ns))


def corrections(links: list[Any]) -> dict[int, np.ndarray]:
    """``map -> odom`` links by stamp."""
    out = {}
    for t in links:
        if (t.header.frame_id, t.child_frame_id) == ('map', 'odom'):
            out[adapters.stamp_to_ns(t.header.stamp)] = adapters.transform_to_pose(t)[3]
    return out


def drive(node: Any, spin: Any, frames_pub: Any, scan_pub: Any, t0: int, k: int) -> int:
    """The robot at its pose (still), odom drifted by ODOM2MAP: scan k and its odometry."""
    stamp = t0 + k * 100_000_000
    base2map = pose_to_matrix(*ROBOT_IN_MAP)
    base2odom = invert(pose_to_matrix(*ODOM2MAP)) @ base2map
    for dt in (-50_000_000, 0, 50_000_000):
        frames_pub.publish(link(matrix_to_pose(base2odom), 'odom', 'base_link', stamp + dt))
    spin(0.02)
    scan_pub.publish(scan_from(base2map, stamp))
    return stamp


def start(spawn: Any, node: Any, spin: Any, initial: np.ndarray) -> tuple[Any, Any, Any]:
    proc = spawn('localizer', params={'initial_pose': [float(v) for v in initial]})
    scan_pub = node.create_publisher(LaserScan, 'scan', SENSOR)
    frames_pub, static_pub = frame_publishers(node)
    wait_for(lambda: all(p.get_subscription_count() > 0
                         for p in (scan_pub, frames_pub, static_pub)), STARTUP, spin=spin)
    wait_for(lambda: '1 publisher matched' in proc.output, STARTUP, spin=spin)
    static_pub.publish(link(MOUNT, 'base_link', 'laser', now_ns(node)))
    return proc, scan_pub, frames_pub


def test_a_start_off_by_half_a_metre_and_20_deg_finds_the_odometry_error(
        spawn: Any, node: Any, spin: Any) -> None:
    links = collect_links(node)
    poses = collect(node, PoseWithCovarianceStamped, 'pose', STATE)
    initial = ROBOT_IN_MAP + [0.3, -0.4, math.radians(20.0)]
    proc, scan_pub, frames_pub = start(spawn, node, spin, initial)
    t0 = now_ns(node)
    stamps = []

    def corrected() -> bool:
        stamps.append(drive(node, spin, frames_pub, scan_pub, t0, len(stamps)))
        spin(0.1)
        return len(corrections(links)) >= 3

    wait_for(corrected, STARTUP, spin=spin)
    got = corrections(links)
    assert set(got) <= set(stamps)          # at the scans' stamps, nothing else
    for pose in got.values():
        # exact ranges (float32 on the wire): the correction to within 1e-4 m and rad
        assert_allclose(pose[:2], ODOM2MAP[:2], rtol=0, atol=1e-4)
        assert abs(wrap_angle(pose[2] - ODOM2MAP[2])) < 1e-4
    wait_for(lambda: len(poses) >= 3, STARTUP, spin=spin)
    msg = poses[-1]
    frame, stamp, pose, cov = adapters.pose_with_covariance_to_pose(msg)
    assert frame == 'map' and stamp in got
    assert_allclose(pose[:2], ROBOT_IN_MAP[:2], rtol=0, atol=1e-4)
    assert abs(wrap_angle(pose[2] - ROBOT_IN_MAP[2])) < 1e-4
    assert np.all(np.linalg.eigvalsh(cov) > 0.0)    # a covariance, positive definite
    assert cov[0, 0] < 1e-3 and cov[2, 2] < 1e-3
    assert 'not matched' not in proc.output


def test_initialpose_restarts_it(spawn: Any, node: Any, spin: Any) -> None:
    links = collect_links(node)
    # 3 m off: beyond the search, so the first estimate is wrong (or no match at all)
    proc, scan_pub, frames_pub = start(spawn, node, spin, ROBOT_IN_MAP + [3.0, 2.0, 1.5])
    t0 = now_ns(node)
    k = 0

    def scans(count: int) -> None:
        nonlocal k
        before = len(corrections(links))
        while len(corrections(links)) < before + count:
            drive(node, spin, frames_pub, scan_pub, t0, k)
            k += 1
            spin(0.1)

    wait_for(lambda: scans(2) or True, STARTUP, spin=spin)
    wrong = corrections(links)[max(corrections(links))]
    assert np.linalg.norm(wrong[:2] - ODOM2MAP[:2]) > 0.5
    # no scan matches there, and a lost estimate stays at the start: it does not wander
    base2odom = invert(pose_to_matrix(*ODOM2MAP)) @ pose_to_matrix(*ROBOT_IN_MAP)
    at_start = matrix_to_pose(pose_to_matrix(*(ROBOT_IN_MAP + [3.0, 2.0, 1.5]))
                              @ invert(base2odom))
    for pose in corrections(links).values():
        assert_allclose(pose[:2], at_start[:2], rtol=0, atol=1e-9)
        assert abs(wrap_angle(pose[2] - at_start[2])) < 1e-9
    pub = node.create_publisher(PoseWithCovarianceStamped, 'initialpose', COMMAND)
    wait_for(lambda: pub.get_subscription_count() > 0, STARTUP, spin=spin)
    guess = ROBOT_IN_MAP + [-0.2, 0.3, -0.2]
    pub.publish(adapters.pose_with_covariance(guess, np.eye(3) * 0.1, 'map', now_ns(node)))

    def restarted() -> bool:   # the odometry and the scans go on meanwhile, as on a robot
        scans(1)
        return 'restarting at the next scan' in proc.output

    wait_for(restarted, STARTUP, spin=spin)
    # corrections of scans matched before the restart may still be on their way (a loaded
    # machine): the newest one is right once the restart has reached the scans
    def right() -> bool:
        scans(1)
        newest = corrections(links)[max(corrections(links))]
        return (np.linalg.norm(newest[:2] - ODOM2MAP[:2]) <= 1e-4
                and abs(wrap_angle(newest[2] - ODOM2MAP[2])) < 1e-4)

    wait_for(right, STARTUP, spin=spin)
    first_right = max(corrections(links))
    scans(3)
    for stamp, pose in corrections(links).items():  # and it stays right
        if stamp >= first_right:
            assert_allclose(pose[:2], ODOM2MAP[:2], rtol=0, atol=1e-4)
            assert abs(wrap_angle(pose[2] - ODOM2MAP[2])) < 1e-4
    # an initial pose in another frame is refused, said, and changes nothing
    pub.publish(adapters.pose_with_covariance(guess, np.eye(3), 'odom', now_ns(node)))
    wait_for(lambda: "ignored an initial pose in 'odom'" in proc.output, STARTUP, spin=spin)
    scans(2)
    assert_allclose(corrections(links)[max(corrections(links))][:2], ODOM2MAP[:2], rtol=0,
                    atol=1e-4)


def test_a_bad_map_file_stops_it_with_status_2(spawn: Any, tmp_path: Path) -> None:
    bad = tmp_path / 'map.yaml'
    bad.write_text('image: missing.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n'
                   'occupied_thresh: 0.65\nfree_thresh: 0.196\n')
    proc = spawn('localizer', '--ros-args', '-p', f'map_file:={bad}')
    assert proc.popen.wait(timeout=STARTUP) == 2
    assert "parameter 'map_file'" in proc.output and 'cannot be read' in proc.output

