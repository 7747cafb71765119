"""laser_sim as a process over real DDS: live scans of the room while the robot drives.

The references are written here: the robot's arcs in the lab's R = v / w form, the mount
composed by hand, each beam cast against the room's segments with Cramer's rule.
"""

from __future__ import annotations

import math
from pathlib import Path
import re
import subprocess
from typing import Any

from nav_msgs.msg import Odometry
import numpy as np
from numpy.testing import assert_allclose
import pytest
import rclpy
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan, PointCloud2

from planar_robot import adapters
from planar_robot.nodes.laser_sim import LaserSim
from planar_robot.qos import SENSOR, STATE
from planar_robot.room import load_room
from planar_robot.testing.fixtures import (
    collect,
    collect_links,
    executable,
    frame_publishers,
    tf_of,
    wait_for,
)

ROOT = Path(__file__).resolve().parents[2]
ROOM = load_room(ROOT / 'data' / 'room.yaml')
STARTUP = 15.0
"""Seconds allowed for processes to start and discover each other (discovery: up to 2.5 s)."""
MOUNT = (0.2, 0.0, math.pi)
SEP = 0.5
ON_A_WALL = 1e-5
"""m: the issue's bound; float32 ranges and cloud coordinates (~15 m) give ~2e-6 m."""
S = 1_000_000_000
ROOM2ODOM = (5.0, -7.0, -math.pi / 4)
"""The room frame in odom (data/room.yaml's pose)."""
TICK = 20_000_000
"""ns between diffdrive_sim's pose samples (50 Hz)."""


def compose(a2b: tuple[float, float, float],
            c2a: tuple[float, float, float]) -> tuple[float, float, float]:
    """Pose of frame c in b from c in a and a in b, by hand."""
    x, y, th = a2b
    cx, cy, cth = c2a
    return (x + math.cos(th) * cx - math.sin(th) * cy,
            y + math.sin(th) * cx + math.cos(th) * cy, th + cth)


def arc(pose: tuple[float, float, float], vl: float, vr: float,
        t: float) -> tuple[float, float, float]:
    """The lab's differential-drive step, R = v / w form (a straight line when w = 0)."""
    x, y, th = pose
    v, w = (vr + vl) / 2, (vr - vl) / SEP
    if w == 0.0:
        return x + v * math.cos(th) * t, y + v * math.sin(th) * t, th
    r = v / w
    return (x - r * math.sin(th) + r * math.sin(th + w * t),
            y + r * math.cos(th) - r * math.cos(th + w * t), th + w * t)


def pose_at(pose0: tuple[float, float, float], actions: list[tuple[float, float, float]],
            t: float) -> tuple[float, float, float]:
    """The pose ``t`` s after the first action starts (at rest before and after)."""
    pose = pose0
    for vl, vr, dt in actions:
        if t <= 0.0:
            break
        pose = arc(pose, vl, vr, min(t, dt))
        t -= dt
    return pose


def ray_range(x: float, y: float, heading: float) -> float:
    """First hit of the ray from (x, y) along ``heading`` among the room's segments."""
    dx, dy = math.cos(heading), math.sin(heading)
    best = math.inf
    for (ax, ay), (bx, by) in ROOM.segments.tolist():
        ex, ey = bx - ax, by - ay
        det = -dx * ey + dy * ex
        if abs(det) < 1e-14:
            continue
        rx, ry = ax - x, ay - y
        t = (-rx * ey + ry * ex) / det
        s = (dx * ry - dy * rx) / det
        if t > 0.0 and 0.0 <= s <= 1.0:
            best = min(best, t)
    return best


def expected_ranges(scan: LaserScan, base_at: Any) -> np.ndarray:
    """Each beam cast from the laser's pose at its time, ``base_at(t_ns)`` the robot's."""
    stamp = adapters.stamp_to_ns(scan.header.stamp)
    out = []
    for i in range(len(scan.ranges)):
        t = stamp + round(i * scan.time_increment * 1e9)
        x, y, th = compose(base_at(t), MOUNT)
        out.append(ray_range(x, y, th + scan.angle_min + i * scan.angle_increment))
    return np.array(out)


def cloud_xy(msg: PointCloud2) -> np.ndarray:
    cloud = adapters.point_cloud_array(msg)
    return np.stack([cloud['x'], cloud['y']], axis=-1).astype(np.float64)


def run_to_exit(env: dict[str, str], *ros_args: str) -> tuple[int, str]:
    done = subprocess.run([executable('laser_sim'), '--ros-args', *ros_args], env=env,
                          capture_output=True, text=True, timeout=STARTUP)
    return done.returncode, done.stdout + done.stderr


ROUTE = [(0.8, 0.8, 1.0), (0.6, 1.4, 0.8), (-0.4, 0.4, 0.8), (-0.8, -0.8, 0.6),
         (1.4, 0.6, 0.6)]
"""A straight line, an arc at 1 m/s and 1.6 rad/s, a spin in place, a reversal, an arc."""
START_IN_ROOM = (-1.5, -1.0, math.pi)


def test_every_cloud_point_lies_on_a_wall_while_the_robot_drives(
        spawn: Any, node: Any, spin: Any, tmp_path: Path) -> None:
    start = compose(ROOM2ODOM, START_IN_ROOM)
    actions = tmp_path / 'route.yaml'
    actions.write_text('actions:\n' + ''.join(f'  - {list(a)}\n' for a in ROUTE))
    scans = collect(node, LaserScan, 'scan', SENSOR)
    clouds = collect(node, PointCloud2, 'cloud', SENSOR)
    odoms = collect(node, Odometry, 'odom', STATE)
    links = collect_links(node)
    sim = spawn('diffdrive_sim', '--ros-args', '-p', f'initial_pose:={list(start)}',
                '-p', f'wheel_separation:={SEP}')
    spawn('laser_sim')
    spawn('scan_to_world')
    wait_for(lambda: len(clouds) >= 3, STARTUP, spin=spin)
    # start_delay above lead_time: the first command goes out lead_time after the driver saw
    # the sim's subscription, time for the sim's side of the match too (a reliable message
    # sent before the reader knows the writer waits for the writer's resend).
    driver = spawn('drive_script', '--ros-args', '-p', f'actions_file:={actions}',
                   '-p', 'start_delay:=1.0')
    wait_for(lambda: driver.exited() is not None, STARTUP + 10, spin=spin)
    assert driver.exited() == 0, driver.output
    t0 = int(re.search(r't0_ns=(\d+)', driver.output).group(1))
    end = t0 + round(sum(a[2] for a in ROUTE) * S)
    wait_for(lambda: odoms and adapters.stamp_to_ns(odoms[-1].header.stamp) > end + S // 2,
             STARTUP, spin=spin)
    moving = [c for c in clouds if t0 <= adapters.stamp_to_ns(c.header.stamp) <= end]
    assert len(moving) >= 25  # 3.8 s of driving at 10 Hz; best effort may lose a few
    worst = 0.0
    for msg in clouds:
        xy = cloud_xy(msg)
        assert msg.header.frame_id == 'odom' and xy.shape[0] > 300
        worst = max(worst, float(np.max(ROOM.distance(xy))))
    assert worst <= ON_A_WALL, f'a cloud point {worst:.3g} m off the walls'
    # The scans are what the robot at its true pose sees, beam by beam: the closed form of
    # the route from the driver's t0. Where the wheel speeds change inside an interval
    # between two pose samples, the chain holds two arcs in it and no interpolation is the
    # truth (the cloud is still on the walls: the laser and scan_to_world share the chain).
    # A simulator that also samples its pose at each change (a /tf stamp at every action
    # boundary) has no such interval: then every scan is checked.
    bounds = [t0 + round(sum(a[2] for a in ROUTE[:k]) * S) for k in range(len(ROUTE) + 1)]
    sampled = {adapters.stamp_to_ns(t.header.stamp) for t in links}
    every_change_sampled = set(bounds) <= sampled
    stamps = [adapters.stamp_to_ns(s.header.stamp) for s in scans]
    assert set(np.diff(stamps) % (S // 10)) == {0}, 'the stamps leave the 10 Hz grid'
    checked = skipped = 0
    for scan, stamp in zip(scans, stamps):
        last = stamp + round((len(scan.ranges) - 1) * scan.time_increment * 1e9)
        across = [b for b in bounds if stamp - TICK < b < last + TICK]
        if across and not every_change_sampled:
            skipped += 1
            continue
        got = np.asarray(scan.ranges, dtype=np.float64)
        want = expected_ranges(scan, lambda t: pose_at(start, ROUTE, (t - t0) / S))
        assert_allclose(got, want, rtol=0, atol=ON_A_WALL, err_msg=f'scan at {stamp} ns, '
                        f't0 {t0} ns; the sim said:\n{sim.output}')
        checked += 1
    assert checked >= 10 and skipped <= 2 * len(bounds)


@pytest.mark.parametrize('time_increment', [1 / 3610, -1 / 3610])
def test_a_scan_goes_out_once_the_chain_covers_its_last_beam(spawn: Any, node: Any, spin: Any,
                                                              time_increment: float) -> None:
    """The test is the robot: its odom -> base_link samples cover 2.5 s of an arc, no more.

    A negative time increment sweeps from the last beam to the first (the stamp's).
    """
    scans = collect(node, LaserScan, 'scan', SENSOR)
    proc = spawn('laser_sim', '--ros-args', '-p', 'wait_timeout:=0.3',
                 '-p', f'time_increment:={time_increment!r}',
                 '-p', 'intensities:=true', '-p', 'hit_intensity:=5.0')
    frames_pub, _ = frame_publishers(node)
    wait_for(lambda: frames_pub.get_subscription_count() > 0, STARTUP, spin=spin)
    start = compose(ROOM2ODOM, START_IN_ROOM)
    t0 = node.get_clock().now().nanoseconds
    samples = [adapters.pose_to_transform(np.array(arc(start, 0.6, 1.4, 0.02 * k)), 'odom',
                                          'base_link', t0 + k * 20_000_000)
               for k in range(126)]  # 0 .. 2.5 s
    for _ in range(3):  # a reader may match after the writer: resending changes nothing
        frames_pub.publish(tf_of(*samples))
        spin(0.1)
    covered = t0 + 125 * 20_000_000
    wait_for(lambda: 'after the last sample' in proc.output, STARTUP, spin=spin)
    spin(0.2)
    warning = next(line for line in proc.output.splitlines() if 'after the last sample' in line)
    assert 'WARN' in warning and "'odom' -> 'base_link' is unknown at" in warning
    assert 'dropped the scan' in warning
    assert len(scans) >= 5
    for scan in scans:
        stamp = adapters.stamp_to_ns(scan.header.stamp)
        end = stamp + round((len(scan.ranges) - 1) * scan.time_increment * 1e9)
        assert t0 <= min(stamp, end) and max(stamp, end) <= covered
        assert scan.header.frame_id == 'laser' and len(scan.ranges) == 361
        assert scan.time_increment == pytest.approx(time_increment, rel=1e-7)
        assert scan.scan_time == pytest.approx(0.1, rel=1e-7)
        got = np.asarray(scan.ranges, dtype=np.float64)
        want = expected_ranges(scan, lambda t: arc(start, 0.6, 1.4, (t - t0) / S))
        assert_allclose(got, want, rtol=0, atol=ON_A_WALL)
        assert np.asarray(scan.intensities).tolist() == [5.0] * 361
    assert proc.popen.poll() is None


def test_the_mount_reaches_a_late_joiner(spawn: Any, node: Any, spin: Any) -> None:
    proc = spawn('laser_sim', '--ros-args', '-p', 'mount:=[0.25, -0.1, 3.0]',
                 '-p', 'base_frame:=chassis', '-p', 'frame_id:=lidar')
    wait_for(lambda: 'segments in' in proc.output, STARTUP, spin=spin)  # up and sent
    spin(0.5)
    links = collect_links(node, static=True)  # a late joiner of /tf_static
    wait_for(lambda: links, STARTUP, spin=spin)
    parent, child, _, pose = adapters.transform_to_pose(links[0])
    assert (parent, child) == ('chassis', 'lidar')
    assert_allclose(pose, [0.25, -0.1, 3.0], atol=1e-12)
    # No robot yet: no scans, and a line that says what is missing (info: a start).
    wait_for(lambda: 'no scans yet' in proc.output, STARTUP, spin=spin)
    line = next(line for line in proc.output.splitlines() if 'no scans yet' in line)
    assert line.startswith('[INFO]')
    assert "no transform 'odom' <- 'lidar': unknown frame 'odom'" in line


def test_no_scans_after_a_jump_back_is_a_warning(spawn: Any, node: Any, spin: Any) -> None:
    """The chain existed, the clock jumps back, no frames come: no longer a start."""
    scans = collect(node, LaserScan, 'scan', SENSOR)
    clock_pub = node.create_publisher(Clock, '/clock', 10)
    proc = spawn('laser_sim', '--ros-args', '-p', 'use_sim_time:=true',
                 '-p', 'time_increment:=0.0', '-p', 'wait_timeout:=0.3')
    frames_pub, _ = frame_publishers(node)
    wait_for(lambda: frames_pub.get_subscription_count() > 0
             and clock_pub.get_subscription_count() > 0, STARTUP, spin=spin)
    pose = np.array(compose(ROOM2ODOM, START_IN_ROOM))
    sim = [1000 * S]
    frames = [True]

    def tick() -> None:  # 5 ms of simulated time per 5 ms of wall time
        sim[0] += 5_000_000
        clock_pub.publish(Clock(clock=adapters.ns_to_stamp(sim[0])))
        if frames[0] and sim[0] % 20_000_000 == 0:
            frames_pub.publish(tf_of(adapters.pose_to_transform(pose, 'odom', 'base_link',
                                                                sim[0])))

    node.create_timer(0.005, tick)
    def no_scans_yet(level: str) -> list[str]:
        return [line for line in proc.output.splitlines()
                if 'no scans yet' in line and line.startswith(f'[{level}]')]

    wait_for(lambda: len(scans) >= 2, STARTUP, spin=spin)
    assert not no_scans_yet('WARN')  # a tick before the first frame says so at info level
    frames[0] = False
    sim[0] = 900 * S
    wait_for(lambda: no_scans_yet('WARN'), STARTUP, spin=spin)
    assert 'time jumped back' in proc.output
    assert "unknown frame 'odom'" in no_scans_yet('WARN')[0]


def test_a_jump_back_on_ground_truth_restarts_the_scans(spawn: Any, node: Any,
                                                        spin: Any) -> None:
    """pose_source ground_truth has no /tf listener: a jump back clears its graph and goes on."""
    scans = collect(node, LaserScan, 'scan', SENSOR)
    clock_pub = node.create_publisher(Clock, '/clock', 10)
    truth_pub = node.create_publisher(Odometry, 'ground_truth', STATE)
    proc = spawn('laser_sim', '--ros-args', '-p', 'use_sim_time:=true',
                 '-p', 'pose_source:=ground_truth', '-p', 'time_increment:=0.0')
    wait_for(lambda: truth_pub.get_subscription_count() > 0
             and clock_pub.get_subscription_count() > 0, STARTUP, spin=spin)
    pose = np.array(START_IN_ROOM)
    sim = [1000 * S]

    def tick() -> None:  # 5 ms of simulated time per 5 ms of wall time
        sim[0] += 5_000_000
        clock_pub.publish(Clock(clock=adapters.ns_to_stamp(sim[0])))
        if sim[0] % 20_000_000 == 0:
            truth_pub.publish(adapters.odometry(pose, 0.0, 0.0, 'room', 'base_link', sim[0],
                                                np.zeros(6), np.zeros(6)))

    node.create_timer(0.005, tick)
    wait_for(lambda: len(scans) >= 2, STARTUP, spin=spin)
    sim[0] = 900 * S
    wait_for(lambda: 'time jumped back' in proc.output, STARTUP, spin=spin)
    wait_for(lambda: any(900 * S <= adapters.stamp_to_ns(m.header.stamp) < 1000 * S
                         for m in scans), STARTUP, spin=spin)
    assert proc.exited() is None, proc.output


def test_sim_time_stamps_scans_on_the_simulated_clock(spawn: Any, node: Any,
                                                      spin: Any) -> None:
    """An instantaneous laser (time_increment 0) on /clock, dropping a quarter of its beams."""
    scans = collect(node, LaserScan, 'scan', SENSOR)
    clock_pub = node.create_publisher(Clock, '/clock', 10)
    spawn('laser_sim', '--ros-args', '-p', 'use_sim_time:=true', '-p', 'time_increment:=0.0',
          '-p', 'dropout_probability:=0.25', '-p', 'seed:=3')
    frames_pub, _ = frame_publishers(node)
    wait_for(lambda: frames_pub.get_subscription_count() > 0
             and clock_pub.get_subscription_count() > 0, STARTUP, spin=spin)
    sim_t0 = 1000 * S  # far from the wall clock: a stamp taken from it would show
    pose = compose(ROOM2ODOM, START_IN_ROOM)
    sim = [sim_t0]

    def tick() -> None:  # 5 ms of simulated time per 5 ms of wall time
        sim[0] += 5_000_000
        clock_pub.publish(Clock(clock=adapters.ns_to_stamp(sim[0])))
        if sim[0] % 20_000_000 == 0:
            frames_pub.publish(tf_of(adapters.pose_to_transform(np.array(pose), 'odom',
                                                                'base_link', sim[0])))

    node.create_timer(0.005, tick)
    wait_for(lambda: len(scans) >= 5, STARTUP, spin=spin)
    stamps = [adapters.stamp_to_ns(s.header.stamp) for s in scans]
    assert all(sim_t0 < s <= sim[0] for s in stamps)
    assert set(np.diff(stamps) % (S // 10)) == {0}
    ranges = np.stack([np.asarray(s.ranges, dtype=np.float64) for s in scans])
    dropped = np.isnan(ranges)
    assert 0.15 < dropped.mean() < 0.35
    assert all(s.time_increment == 0.0 for s in scans)
    want = expected_ranges(scans[0], lambda t: pose)
    for r in ranges:
        kept = ~np.isnan(r)
        assert_allclose(r[kept], want[kept], rtol=0, atol=ON_A_WALL)


@pytest.mark.parametrize(('args', 'name'), [
    (['scan_rate:=0.0'], 'scan_rate'),
    (['beams:=1'], 'beams'),
    (['angle_max:=-2.0'], 'angle_max'),
    (['range_max:=0.01'], 'range_max'),
    (['time_increment:=0.01'], 'time_increment'),
    (['dropout_probability:=1.5'], 'dropout_probability'),
    (['mount:=[1.0, 2.0]'], 'mount'),
    (['room_file:=/nowhere/room.yaml'], 'room_file'),
    (['base_frame:=laser'], 'base_frame'),
])
def test_bad_parameters_exit_2_naming_them(ros_env: dict[str, str], args: list[str],
                                           name: str) -> None:
    code, out = run_to_exit(ros_env, *[a for arg in args for a in ('-p', arg)])
    assert code == 2, out
    assert f"error: parameter '{name}'" in out


def test_noise_and_dropout_change_at_run_time_the_geometry_does_not(domain_id: int) -> None:
    rclpy.init(domain_id=domain_id)
    try:
        laser = LaserSim()
        try:
            done = laser.set_parameters([Parameter('range_noise_stddev', value=0.02),
                                         Parameter('dropout_probability', value=0.1)])
            assert all(r.successful for r in done)
            assert (laser.spec.range_noise_stddev, laser.spec.dropout_probability) == (0.02, 0.1)
            refused = laser.set_parameters([Parameter('dropout_probability', value=2.0),
                                            Parameter('beams', value=100),
                                            Parameter('scan_rate', value=20.0)])
            assert not any(r.successful for r in refused)
            assert laser.spec.dropout_probability == 0.1 and laser.spec.beams == 361
        finally:
            laser.destroy_node()
    finally:
        rclpy.try_shutdown()
