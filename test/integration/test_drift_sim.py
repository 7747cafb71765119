"""Odometry that errs, truth that does not: diffdrive_sim and laser_sim over real DDS.

The references are the lab's R form (``testing.reference``) with the believed wheel radii and
separation for ``/odom``, the true ones for ``ground_truth`` and the scans.
"""

from __future__ import annotations

import io
import math
from pathlib import Path
import re
import shutil
import subprocess
from typing import Any

from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest
from sensor_msgs.msg import LaserScan
from std_msgs.msg import Float64
from std_srvs.srv import Empty
from test_laser_sim import expected_ranges  # the hand-written per-beam reference
import yaml

from planar_robot import adapters
from planar_robot.domains import claim_domain_id
from planar_robot.drift import DeadReckoning, OdometryErrors
from planar_robot.lab import bagdata
from planar_robot.lab.runner import Progress, RunOptions, run_scenario
from planar_robot.lab.scenario import Scenario, default_config_dir
from planar_robot.qos import COMMAND, SENSOR, STATE
from planar_robot.testing.fixtures import (
    collect,
    collect_links,
    executable,
    ticking_clock,
    wait_for,
)
from planar_robot.testing.reference import lab_pose_at

ROOT = Path(__file__).resolve().parents[2]
STARTUP = 15.0
"""Seconds allowed for processes to start and discover each other (discovery: up to 2.5 s)."""
EXACT = 1e-9
"""m and rad: exact integration against the lab's R form."""
ON_A_WALL = 1e-5
"""m: float32 ranges of ~10 m (as test_laser_sim)."""
S = 1_000_000_000
SEP = 0.5
ERRORS = {'odom_left_radius_error': 0.01, 'odom_right_radius_error': -0.01,
          'odom_separation_error': 0.02}
ROUTE = [(0.8, 0.8, 1.0), (0.6, 1.4, 0.8), (-0.4, 0.4, 0.8), (-0.8, -0.8, 0.6),
         (1.4, 0.6, 0.6)]
"""A straight line, an arc at 1 m/s and 1.6 rad/s, a spin in place, a reversal, an arc."""
START = (3.232233047033631, -6.646446609406726, 2.356194490192345)
"""config/survey.yaml's start: inside the room, facing its back wall."""


def biased(route: list[tuple[float, float, float]]) -> list[tuple[float, float, float]]:
    """The route as the odometry believes it: each wheel's speed times (1 + its error)."""
    el, er = ERRORS['odom_left_radius_error'], ERRORS['odom_right_radius_error']
    return [(vl * (1.0 + el), vr * (1.0 + er), d) for vl, vr, d in route]


def error(a: np.ndarray, b: np.ndarray) -> float:
    d = np.asarray(a, dtype=np.float64) - b
    d[..., 2] = np.arctan2(np.sin(d[..., 2]), np.cos(d[..., 2]))
    return float(np.max(np.abs(d)))


def stamps_poses(msgs: list[Any]) -> tuple[np.ndarray, np.ndarray]:
    pairs = [adapters.odometry_to_pose(m) for m in msgs]
    return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


def drive(spawn: Any, spin: Any, tmp_path: Path) -> int:
    """Drive ROUTE with drive_script; its t0, ns."""
    actions = tmp_path / 'route.yaml'
    actions.write_text('actions:\n' + ''.join(f'  - {list(a)}\n' for a in ROUTE))
    driver = spawn('drive_script', '--ros-args', '-p', f'actions_file:={actions}',
                   '-p', 'start_delay:=1.0')
    wait_for(lambda: driver.exited() is not None, STARTUP + 10, spin=spin)
    assert driver.exited() == 0, driver.output
    return int(re.search(r't0_ns=(\d+)', driver.output).group(1))


@pytest.mark.parametrize(('executable_name', 'param', 'value'), [
    ('diffdrive_sim', 'odom_left_radius_error', '0.7'),
    ('diffdrive_sim', 'odom_separation_error', '-0.6'),
    ('diffdrive_sim', 'odom_wheel_noise', '-0.1'),
    ('diffdrive_sim', 'odom_wheel_noise', '.nan'),
    ('diffdrive_sim', 'odom_noise_seed', '-3'),
    ('diffdrive_sim', 'world_frame', 'base_link'),
    ('diffdrive_sim', 'world_frame', "''"),
    ('laser_sim', 'pose_source', 'odom'),
])
def test_a_bad_error_model_parameter_exits_2_naming_it(
        ros_env: dict[str, str], executable_name: str, param: str, value: str) -> None:
    done = subprocess.run([executable(executable_name), '--ros-args', '-p', f'{param}:={value}'],
                          env=ros_env, capture_output=True, text=True, timeout=STARTUP)
    assert done.returncode == 2, done.stdout + done.stderr
    assert f"error: parameter '{param}'" in done.stdout + done.stderr


def test_odometry_is_the_biased_closed_form_and_ground_truth_the_true_one(
        spawn: Any, node: Any, spin: Any, tmp_path: Path) -> None:
    odoms = collect(node, Odometry, 'odom', STATE)
    truths = collect(node, Odometry, 'ground_truth', STATE)
    links = collect_links(node)
    spawn('diffdrive_sim', params={'initial_pose': list(START), **ERRORS})
    wait_for(lambda: odoms and truths, STARTUP, spin=spin)
    t0 = drive(spawn, spin, tmp_path)
    end = t0 + round(sum(a[2] for a in ROUTE) * S)
    wait_for(lambda: adapters.stamp_to_ns(odoms[-1].header.stamp) > end + S // 2
             and adapters.stamp_to_ns(truths[-1].header.stamp) > end + S // 2, STARTUP,
             spin=spin)
    assert {m.header.frame_id for m in odoms} == {'odom'}
    assert {m.header.frame_id for m in truths} == {'map'}
    assert {m.child_frame_id for m in odoms + truths} == {'base_link'}
    stamps, poses = stamps_poses(odoms)
    assert np.sum((stamps > t0) & (stamps < end)) > 0.5 * 50 * (end - t0) / S
    believed = lab_pose_at(START, biased(ROUTE), SEP * (1.0 + ERRORS['odom_separation_error']),
                           (stamps - t0) / S)
    assert error(poses, believed) < EXACT
    true_stamps, true_poses = stamps_poses(truths)
    truth = lab_pose_at(START, ROUTE, SEP, (true_stamps - t0) / S)
    assert error(true_poses, truth) < EXACT
    assert error(poses[-1], true_poses[-1]) > 0.05  # the odometry drifted: the test can tell
    # /tf carries the estimate, sample for sample
    tf = {adapters.stamp_to_ns(t.header.stamp): adapters.transform_to_pose(t)[3]
          for t in links if t.child_frame_id == 'base_link'}
    assert {t.header.frame_id for t in links if t.child_frame_id == 'base_link'} == {'odom'}
    common = [k for k, s in enumerate(stamps) if s in tf]
    assert len(common) > 0.9 * len(stamps)
    assert error(np.array([tf[stamps[k]] for k in common]), poses[common]) < 1e-12
    # the twist is the believed one: the arc's (v, w) with the believed radii and separation
    k = int(np.searchsorted(stamps, t0 + 1_400_000_000))  # inside the arc at 1.6 rad/s
    (vl, vr, _), b = biased(ROUTE)[1], SEP * (1.0 + ERRORS['odom_separation_error'])
    assert odoms[k].twist.twist.linear.x == (vl + vr) / 2
    assert math.isclose(odoms[k].twist.twist.angular.z, (vr - vl) / b, abs_tol=1e-12)
    assert truths[-1].pose.covariance.tolist() == [0.0] * 36


def test_reset_brings_estimate_and_truth_back_to_the_initial_pose(
        spawn: Any, node: Any, spin: Any) -> None:
    odoms = collect(node, Odometry, 'odom', STATE)
    truths = collect(node, Odometry, 'ground_truth', STATE)
    spawn('diffdrive_sim', params={'initial_pose': list(START), 'cmd_timeout': 0.0,
                                   'odom_separation_error': 0.2, 'odom_wheel_noise': 0.1})
    right = node.create_publisher(Float64, 'wheel_right/velocity', COMMAND)
    wait_for(lambda: right.get_subscription_count() > 0 and truths, STARTUP, spin=spin)
    right.publish(Float64(data=0.5))
    wait_for(lambda: error(adapters.odometry_to_pose(truths[-1])[1], np.array(START)) > 0.05,
             STARTUP, spin=spin)
    assert error(adapters.odometry_to_pose(odoms[-1])[1],
                 adapters.odometry_to_pose(truths[-1])[1]) > 1e-3  # drifting
    client = node.create_client(Empty, 'diffdrive_sim/reset')
    wait_for(client.service_is_ready, STARTUP, spin=spin)
    future = client.call_async(Empty.Request())
    wait_for(future.done, STARTUP, spin=spin)
    n, m = len(odoms), len(truths)
    wait_for(lambda: len(odoms) > n + 5 and len(truths) > m + 5, 5.0, spin=spin)
    for msgs in (odoms[n + 1:], truths[m + 1:]):
        later = [adapters.odometry_to_pose(msg)[1] for msg in msgs]
        assert_allclose(later, np.tile(START, (len(later), 1)), atol=1e-15)


def test_a_clock_jumping_back_keeps_estimate_and_truth_where_they_were(
        spawn: Any, node: Any, spin: Any) -> None:
    """/clock goes 100 s back under a robot driving straight at 1 m/s, its odometry turning."""
    # /clock from 1000 s, 10 ms of sim time per 5 ms of wall time
    clock = ticking_clock(node, 1000 * S, 10_000_000, 0.005)
    odoms = collect(node, Odometry, 'odom', STATE)
    truths = collect(node, Odometry, 'ground_truth', STATE)
    spawn('diffdrive_sim', params={'initial_pose': list(START), 'use_sim_time': True,
                                   'cmd_timeout': 0.0, 'odom_left_radius_error': 0.1})
    cmd_vel = node.create_publisher(TwistStamped, 'cmd_vel', COMMAND)
    wait_for(lambda: cmd_vel.get_subscription_count() > 0 and truths, STARTUP, spin=spin)
    t1 = clock.ns + S // 2
    msg = TwistStamped()
    msg.header = adapters.header('base_link', t1)
    msg.twist.linear.x = 1.0
    cmd_vel.publish(msg)
    wait_for(lambda: adapters.stamp_to_ns(odoms[-1].header.stamp) > t1 + S
             and adapters.stamp_to_ns(truths[-1].header.stamp) > t1 + S, STARTUP, spin=spin)
    clock.ns -= 100 * S
    wait_for(lambda: all(sum(adapters.stamp_to_ns(m.header.stamp) < 1000 * S for m in msgs) > 20
                         for msgs in (odoms, truths)), STARTUP, spin=spin)
    route = [(1.0, 1.0, 1000.0)]
    for msgs, believed in ((odoms, True), (truths, False)):
        stamps, poses = stamps_poses(msgs)
        first = int(np.argmax(stamps < 1000 * S))  # the first sample after the jump
        jumped = int(stamps[first])
        assert error(poses[first], poses[first - 1]) < EXACT  # where it was
        plan = [(1.1, 1.0, 1000.0)] if believed else route
        moved = lab_pose_at(START, plan, SEP, (stamps[:first] - t1) / S)
        assert error(poses[:first], moved) < EXACT
        going_on = lab_pose_at(poses[first - 1], plan, SEP, (stamps[first:] - jumped) / S)
        assert error(poses[first:], going_on) < EXACT
    assert error(stamps_poses(odoms)[1][-1], stamps_poses(truths)[1][-1]) > 0.01  # drifted


def test_laser_sim_casts_from_the_truth_when_the_odometry_drifts(
        spawn: Any, node: Any, spin: Any, tmp_path: Path) -> None:
    scans = collect(node, LaserScan, 'scan', SENSOR)
    spawn('diffdrive_sim', params={'initial_pose': list(START), 'odom_separation_error': 0.1})
    sim_scan = spawn('laser_sim', params={'pose_source': 'ground_truth'})
    wait_for(lambda: len(scans) >= 2, STARTUP, spin=spin)
    t0 = drive(spawn, spin, tmp_path)
    end = t0 + round(sum(a[2] for a in ROUTE) * S)
    wait_for(lambda: scans and adapters.stamp_to_ns(scans[-1].header.stamp) > end + S // 2,
             STARTUP, spin=spin)
    checked = 0
    for scan in scans:
        stamp = adapters.stamp_to_ns(scan.header.stamp)
        if stamp < t0 - S // 2:
            continue
        got = np.asarray(scan.ranges, dtype=np.float64)
        want = expected_ranges(scan, lambda t: tuple(lab_pose_at(START, ROUTE, SEP,
                                                                 (t - t0) / S)))
        assert_allclose(got, want, rtol=0, atol=ON_A_WALL,
                        err_msg=f'scan at {stamp} ns; laser_sim said:\n{sim_scan.output}')
        checked += 1
    assert checked >= 30
    # ... and from the drifting estimate (believed separation 1.1 b) the last scan would differ
    drifted = expected_ranges(scans[-1], lambda t: tuple(lab_pose_at(START, ROUTE, SEP * 1.1,
                                                                     (t - t0) / S)))
    assert np.nanmax(np.abs(np.asarray(scans[-1].ranges) - drifted)) > 0.1


NOISY = {**ERRORS, 'odom_wheel_noise': 0.05, 'odom_noise_seed': 7}
FACTORS = (1.0, 10.0)


def noisy_scenario(tmp_path: Path) -> Scenario:
    """The locomotion scenario driving ROUTE with NOISY odometry, ground truth recorded."""
    config = tmp_path / 'config'
    shutil.copytree(default_config_dir(), config)
    path = config / 'locomotion.yaml'
    doc = yaml.safe_load(path.read_text())
    doc['lab_scenario']['ros__parameters'].update(
        topics=['/odom', '/tf', '/ground_truth', '/wheel_cmd'], actions_file='route.yaml')
    doc['diffdrive_sim']['ros__parameters'].update(initial_pose=list(START), **NOISY)
    path.write_text(yaml.safe_dump(doc))
    (config / 'route.yaml').write_text(yaml.safe_dump(
        {'drive_script': {'ros__parameters': {'actions': [list(a) for a in ROUTE]}}}))
    return Scenario.load(config, 'locomotion')


def test_noisy_odometry_is_the_same_at_every_clock_factor_and_the_cores(
        tmp_path: Path) -> None:
    scenario = noisy_scenario(tmp_path)
    runs = {}
    for factor in FACTORS:
        with claim_domain_id() as did:
            run = run_scenario(scenario, tmp_path / f'x{factor:g}', did, Progress(io.StringIO()),
                               RunOptions(real_time_factor=factor))
        data = bagdata.load(run.bag, odom_topic='/odom')
        assert data.odom is not None and data.commands is not None
        runs[factor] = (data.odom, data.odoms['/ground_truth'],
                        int(data.commands.stamps_ns[0]))
    odom, truth, t0 = runs[FACTORS[0]]
    end = t0 + round(sum(a[2] for a in ROUTE) * S)
    assert odom.stamps_ns[0] < t0 and odom.stamps_ns[-1] > end
    for factor in FACTORS[1:]:
        other, _, other_t0 = runs[factor]
        assert other_t0 == t0
        n = min(len(odom.stamps_ns), len(other.stamps_ns))
        assert other.stamps_ns[n - 1] > end
        assert_array_equal(other.stamps_ns[:n], odom.stamps_ns[:n])
        assert_array_equal(other.poses[:n], odom.poses[:n])
    # The truth is the true closed form; the odometry is the core's dead reckoning of it,
    # noise and all (the 50 Hz grid from stamp 0, wheel speeds changing at the boundaries).
    assert error(truth.poses, lab_pose_at(START, ROUTE, SEP, (truth.stamps_ns - t0) / S)) \
        < EXACT
    errors = OdometryErrors(NOISY['odom_left_radius_error'],
                            NOISY['odom_right_radius_error'], NOISY['odom_separation_error'],
                            NOISY['odom_wheel_noise'], NOISY['odom_noise_seed'])
    reckoning = DeadReckoning(errors, SEP, S // 50, START, 0)
    bounds = [t0 + round(sum(a[2] for a in ROUTE[:k]) * S) for k in range(len(ROUTE) + 1)]
    speeds = [(vl, vr) for vl, vr, _ in ROUTE] + [(0.0, 0.0)]
    held, k, want = (0.0, 0.0), 0, []
    for stamp in odom.stamps_ns:
        while k < len(bounds) and bounds[k] <= stamp:
            held = speeds[k]
            reckoning.sample(bounds[k], held)
            k += 1
        want.append(reckoning.sample(int(stamp), held)[0])
    assert error(odom.poses, np.array(want)) < EXACT
    biased_only = lab_pose_at(START, biased(ROUTE), SEP * (1 + ERRORS['odom_separation_error']),
                              (odom.stamps_ns - t0) / S)
    assert error(odom.poses, biased_only) > 1e-3  # the noise is there
