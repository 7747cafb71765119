"""diffdrive_sim as a process over real DDS: wheel topics, timeout, bad input, config, service."""

from __future__ import annotations

from collections.abc import Callable
import math
import os
from pathlib import Path
import subprocess
from typing import Any

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
from numpy.testing import assert_allclose
import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Empty

from planar_robot import adapters, kinematics
from planar_robot.qos import COMMAND, STATE
from planar_robot.se2 import wrap_angle
from planar_robot.testing import fixtures
from planar_robot.testing.fixtures import (
    collect,
    collect_links,
    executable,
    now_ns,
    ticking_clock,
    wait_for,
)
from planar_robot.testing.reference import lab_pose_at, lab_step

STARTUP = 15.0
"""Seconds allowed for processes to start and discover each other (discovery: up to 2.5 s)."""
LATENCY = 0.1
"""Seconds: a generous bound on loopback delivery plus one 50 Hz tick on a loaded machine."""
EXACT = 1e-9
"""m and rad: exact integration against the lab's R form (testing.reference)."""
S = 1_000_000_000
START = (1.0, -2.0, 0.5)
JOINTS = ['left_wheel_joint', 'right_wheel_joint']


def stamps_poses(odoms: list[Odometry]) -> tuple[np.ndarray, np.ndarray]:
    return (np.array([adapters.stamp_to_ns(m.header.stamp) for m in odoms]),
            np.array([adapters.odometry_to_pose(m)[1] for m in odoms]))


def pose_error(a: np.ndarray, b: np.ndarray) -> float:
    d = np.abs(np.asarray(a) - np.asarray(b))
    d[..., 2] = np.abs(wrap_angle(np.asarray(a)[..., 2] - np.asarray(b)[..., 2]))
    return float(d.max())


def pause(spin: Callable[[float], None], node: Any, seconds: float) -> None:
    """Spin (processing messages) until ``seconds`` of node time have passed."""
    until = now_ns(node) + round(seconds * S)
    wait_for(lambda: now_ns(node) >= until, seconds + 5.0, period=0.005, spin=spin)


def start_sim(spawn: Any, node: Any, spin: Any, *params: str) -> tuple[Any, list[Odometry]]:
    return fixtures.start_sim(spawn, node, spin, START, *params, timeout=STARTUP)


def matched(pub: Any) -> Callable[[], bool]:
    return lambda: pub.get_subscription_count() > 0


def stream_float64_wheels(spawn: Any, node: Any, spin: Any,
                          timeout: float) -> tuple[list[Odometry], int, int]:
    """Both wheels at 0.2 m/s on the Float64 topics at 20 Hz for 1 s, then silence.

    Returns the odometry until well after the stop, and the test node's clock just before
    the first and the last commands were sent, ns.
    """
    _, odoms = start_sim(spawn, node, spin, f'cmd_timeout:={timeout}')
    left = node.create_publisher(Float64, 'wheel_left/velocity', COMMAND)
    right = node.create_publisher(Float64, 'wheel_right/velocity', COMMAND)
    wait_for(lambda: matched(left)() and matched(right)(), STARTUP, spin=spin)
    first_sent = now_ns(node)
    for _ in range(20):
        last_sent = now_ns(node)  # before publishing: delivery can beat publish()'s return
        left.publish(Float64(data=0.2))
        right.publish(Float64(data=0.2))
        pause(spin, node, 0.05)
    wait_for(lambda: adapters.stamp_to_ns(odoms[-1].header.stamp)
             > last_sent + round((timeout + 3 * LATENCY) * S), 5.0, spin=spin)
    return odoms, first_sent, last_sent


@pytest.mark.realtime  # streams at 20 Hz of wall time against a 0.3 s cmd_timeout
def test_2_float64_wheels_move_the_robot_and_silence_stops_it(
        spawn: Any, node: Any, spin: Any) -> None:
    """On arrival, one wheel's first message a little before the other's: three arcs, exactly.

    The samples at the speed changes give their stamps: the first wheel's arrival, the
    second's, and the stop cmd_timeout after the last arrival.
    """
    timeout = 0.3
    odoms, first_sent, last_sent = stream_float64_wheels(spawn, node, spin, timeout)
    stamps, poses = stamps_poses(odoms)
    twists = [(m.twist.twist.linear.x, m.twist.twist.angular.z) for m in odoms]
    phases = [twists[0]] + [b for a, b in zip(twists, twists[1:]) if b != a]
    one = 0.2 / 0.5  # rad/s while one wheel runs alone (0.1 m/s forward)
    assert phases in ([(0.0, 0.0), (0.1, -one), (0.2, 0.0), (0.0, 0.0)],
                      [(0.0, 0.0), (0.1, one), (0.2, 0.0), (0.0, 0.0)]), phases
    t_one = stamps[twists.index(phases[1])]
    t_both = stamps[twists.index(phases[2])]
    t_stop = stamps[len(twists) - twists[::-1].index(phases[2])]  # after the last (0.2, 0)
    assert first_sent <= t_one < t_both < t_stop  # causal: not before it was sent
    assert t_stop >= last_sent + round(timeout * S)  # cmd_timeout after the last arrival
    first = (0.2, 0.0) if phases[1][1] < 0 else (0.0, 0.2)
    actions = [[*first, (t_both - t_one) / S], [0.2, 0.2, (t_stop - t_both) / S]]
    expected = lab_pose_at(START, actions, 0.5, (stamps - t_one) / S)
    assert pose_error(poses, expected) < EXACT
    after = poses[stamps >= t_stop]
    assert len(after) > 5 and np.all(after == after[0])  # not a creep: exactly still
    assert (t_stop - t_both) / S > 0.9 + timeout  # it drove for about the second of streaming


@pytest.mark.slow
def test_2_float64_wheels_act_within_a_tick_of_sending_and_stop_on_time(
        spawn: Any, node: Any, spin: Any) -> None:
    """Wall-clock bounds (delivery within LATENCY), so in the slow suite."""
    timeout = 0.3
    odoms, first_sent, last_sent = stream_float64_wheels(spawn, node, spin, timeout)
    stamps, _ = stamps_poses(odoms)
    moving = np.flatnonzero([m.twist.twist.linear.x != 0.0 for m in odoms])
    started, stopped = stamps[moving[0]], stamps[moving[-1] + 1]
    assert first_sent <= started < first_sent + LATENCY * S
    assert last_sent + timeout * S <= stopped < last_sent + (timeout + LATENCY) * S


def test_3_nan_and_inf_commands_are_rejected(spawn: Any, node: Any, spin: Any) -> None:
    proc, odoms = start_sim(spawn, node, spin, 'cmd_timeout:=0.0')
    left = node.create_publisher(Float64, 'wheel_left/velocity', COMMAND)
    wheel_cmd = node.create_publisher(JointState, 'wheel_cmd', COMMAND)
    cmd_vel = node.create_publisher(TwistStamped, 'cmd_vel', COMMAND)
    wait_for(lambda: all(matched(p)() for p in (left, wheel_cmd, cmd_vel)), STARTUP, spin=spin)
    joints = ['left_wheel_joint', 'right_wheel_joint']
    for bad in (math.nan, math.inf, -math.inf):
        left.publish(Float64(data=bad))
        wheel_cmd.publish(adapters.joint_state(joints, np.empty(0), np.array([1.0, bad]), 0))
        twist = TwistStamped()
        twist.twist.linear.x = bad
        cmd_vel.publish(twist)
        twist = TwistStamped()
        twist.twist.angular.z = bad
        cmd_vel.publish(twist)
    wait_for(lambda: all(f'{k} dropped' in proc.output
                         for k in ('wheel_left/velocity', 'wheel_cmd', 'cmd_vel')),
             STARTUP, spin=spin)
    pause(spin, node, 0.1)
    _, poses = stamps_poses(odoms)
    assert_allclose(poses, np.tile(START, (len(poses), 1)), atol=1e-15)
    # Throttled: one warning per input, not one per message.
    assert proc.output.count('dropped') == 3
    # Still alive and listening: a valid command after the bad ones (same topic, in order).
    left.publish(Float64(data=0.3))
    wait_for(lambda: odoms[-1].twist.twist.linear.x != 0.0, STARTUP, spin=spin)
    pause(spin, node, 0.2)
    _, poses = stamps_poses(odoms)
    assert np.all(np.isfinite(poses))
    assert pose_error(poses[-1], START) > 0.01
    assert odoms[-1].twist.twist.linear.x == pytest.approx(0.15)  # (0.3 + 0) / 2


def run_to_exit(env: dict[str, str], *ros_args: str) -> tuple[int, str]:
    done = subprocess.run([executable('diffdrive_sim'), '--ros-args', *ros_args], env=env,
                          capture_output=True, text=True, timeout=STARTUP)
    return done.returncode, done.stdout + done.stderr


@pytest.mark.parametrize(('param', 'value'), [
    ('wheel_separation', '0.0'), ('wheel_separation', '-0.5'), ('wheel_radius', '0.0'),
    ('publish_rate', '0.0'), ('publish_rate', '20000.0'), ('initial_pose', '[1.0, 2.0]'),
    ('initial_pose', '[1.0, 2.0, .nan]'), ('cmd_timeout', '-1.0'),
    ('max_wheel_acceleration', '2.0'), ('pose_covariance_diagonal', '[0.1, 0.1]'),
    ('wheel_separation', 'wide'), ('base_frame', 'odom'),
])
def test_4_bad_parameter_exits_2_naming_it(ros_env: dict[str, str], param: str,
                                           value: str) -> None:
    status, output = run_to_exit(ros_env, '-p', f'{param}:={value}')
    assert status == 2, output
    assert f"error: parameter '{param}'" in output


def test_5_executable_resolved_as_ros2_run_starts_and_publishes(
        spawn: Any, node: Any, spin: Any) -> None:
    path = Path(executable('diffdrive_sim'))
    assert path.parts[-3:] == ('lib', 'planar_robot', 'diffdrive_sim')
    assert os.access(path, os.X_OK)
    links = collect_links(node)
    joints = collect(node, JointState, 'joint_states', STATE)
    _, odoms = start_sim(spawn, node, spin)
    wait_for(lambda: len(odoms) >= 20 and len(links) >= 20 and len(joints) >= 20, 5.0,
             spin=spin)
    odom = odoms[5]
    assert (odom.header.frame_id, odom.child_frame_id) == ('odom', 'base_link')
    assert_allclose(adapters.odometry_to_pose(odom)[1], START, atol=1e-15)
    assert_allclose(np.diag(np.reshape(odom.pose.covariance, (6, 6))),
                    [0.001, 0.001, 0.001, 0.001, 0.001, 0.01])
    # /tf: odom -> base_link at every odom stamp, with the odom pose (and the wheels' links).
    by_stamp = {adapters.stamp_to_ns(f.header.stamp): f for f in links
                if f.child_frame_id == 'base_link'}
    links = [f for f in links if f.child_frame_id == 'base_link']
    assert len(by_stamp) == len(links)
    for m in odoms[:20]:
        parent, child, _, pose = adapters.transform_to_pose(
            by_stamp[adapters.stamp_to_ns(m.header.stamp)])
        assert (parent, child) == ('odom', 'base_link')
        assert_allclose(pose, adapters.odometry_to_pose(m)[1], atol=0)
    assert list(joints[0].name) == ['left_wheel_joint', 'right_wheel_joint']
    assert list(joints[0].velocity) == [0.0, 0.0]
    stamps = np.array([adapters.stamp_to_ns(m.header.stamp) for m in odoms])
    # publish_rate 50 Hz, the default: ticks 20 ms apart (each stamped when its callback runs)
    assert np.median(np.diff(stamps)) == pytest.approx(S // 50, rel=0.25)


@pytest.mark.realtime  # counts the 200 Hz samples in a wall-clock window
def test_stamped_cmd_vel_in_the_future_is_applied_at_its_stamp(
        spawn: Any, node: Any, spin: Any) -> None:
    _, odoms = start_sim(spawn, node, spin, 'publish_rate:=200.0', 'cmd_timeout:=0.0',
                         'look_ahead:=2.0')
    cmd_vel = node.create_publisher(TwistStamped, 'cmd_vel', COMMAND)
    wait_for(matched(cmd_vel), STARTUP, spin=spin)
    t1 = now_ns(node) + S // 2
    plan = [(t1, 0.2, 0.4), (t1 + 700_000_000, -0.1, -0.3), (t1 + 1_100_000_000, 0.0, 0.0)]
    for stamp, v, w in plan:  # all sent now, up to 1.6 s ahead of their stamps
        msg = TwistStamped()
        msg.header = adapters.header('base_link', stamp)
        msg.twist.linear.x, msg.twist.angular.z = v, w
        cmd_vel.publish(msg)
    wait_for(lambda: adapters.stamp_to_ns(odoms[-1].header.stamp) > plan[-1][0] + S // 5,
             STARTUP, spin=spin)
    actions = [[v - w * 0.25, v + w * 0.25, (nxt - stamp) / S]  # l = 0.5 m
               for (stamp, v, w), (nxt, _, _) in zip(plan, plan[1:])]
    stamps, poses = stamps_poses(odoms)
    expected = lab_pose_at(START, actions, 0.5, (stamps - t1) / S)
    assert pose_error(poses, expected) < EXACT
    # (Plumbing: the package's own closed form agrees.)
    assert pose_error(poses, kinematics.pose_at(START, actions, 0.5, (stamps - t1) / S)) < EXACT
    assert ((stamps > t1) & (stamps < plan[-1][0])).sum() > 0.8 * 200 * 1.1


def test_plain_twist_with_cmd_vel_stamped_false(spawn: Any, node: Any, spin: Any) -> None:
    _, odoms = start_sim(spawn, node, spin, 'cmd_vel_stamped:=false')
    cmd_vel = node.create_publisher(Twist, 'cmd_vel', COMMAND)
    wait_for(matched(cmd_vel), STARTUP, spin=spin)
    msg = Twist()
    msg.linear.x, msg.angular.z = 0.1, -0.5
    cmd_vel.publish(msg)
    wait_for(lambda: odoms[-1].twist.twist.angular.z != 0.0, STARTUP, spin=spin)
    assert odoms[-1].twist.twist.linear.x == pytest.approx(0.1, abs=1e-15)
    assert odoms[-1].twist.twist.angular.z == pytest.approx(-0.5, abs=1e-15)


def test_reset_service_returns_to_the_initial_pose(spawn: Any, node: Any, spin: Any) -> None:
    _, odoms = start_sim(spawn, node, spin, 'cmd_timeout:=0.0')
    joints = collect(node, JointState, 'joint_states', STATE)
    right = node.create_publisher(Float64, 'wheel_right/velocity', COMMAND)
    wait_for(matched(right), STARTUP, spin=spin)
    right.publish(Float64(data=0.5))
    wait_for(lambda: pose_error(adapters.odometry_to_pose(odoms[-1])[1], START) > 0.05,
             STARTUP, spin=spin)
    assert joints[-1].position[1] > 0.0 and joints[-1].velocity[1] == pytest.approx(10.0)
    client = node.create_client(Empty, 'diffdrive_sim/reset')
    wait_for(client.service_is_ready, STARTUP, spin=spin)
    future = client.call_async(Empty.Request())
    wait_for(future.done, STARTUP, spin=spin)
    n = len(odoms)
    wait_for(lambda: len(odoms) > n + 5, 5.0, spin=spin)
    later = [adapters.odometry_to_pose(m)[1] for m in odoms[n + 1:]]
    assert_allclose(later, np.tile(START, (len(later), 1)), atol=1e-15)
    assert odoms[-1].twist.twist.linear.x == 0.0
    assert list(joints[-1].position) == [0.0, 0.0]


def set_parameters(node: Any, spin: Any, **values: Any) -> list[Any]:
    client = node.create_client(SetParameters, 'diffdrive_sim/set_parameters')
    wait_for(client.service_is_ready, STARTUP, spin=spin)
    request = SetParameters.Request(
        parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
    future = client.call_async(request)
    wait_for(future.done, STARTUP, spin=spin)
    return list(future.result().results)


def test_runtime_parameter_changes_are_validated_or_refused(
        spawn: Any, node: Any, spin: Any) -> None:
    _, odoms = start_sim(spawn, node, spin)
    refused = {
        'wheel_separation': 1.0,  # read-only geometry
        'cmd_timeout': -1.0,  # out of range
        'max_wheel_acceleration': 1.0,  # needs max_wheel_speed
        'initial_pose': [0.0, 1.0],  # not a pose
    }
    for name, value in refused.items():
        (result,) = set_parameters(node, spin, **{name: value})
        assert not result.successful, name
        assert result.reason
    (result,) = set_parameters(node, spin, max_wheel_acceleration=1.0)
    assert 'max_wheel_speed' in result.reason
    (result,) = set_parameters(node, spin, publish_rate=200.0)
    assert result.successful, result.reason
    n = len(odoms)
    wait_for(lambda: len(odoms) > n + 100, 5.0, spin=spin)
    stamps = np.array([adapters.stamp_to_ns(m.header.stamp) for m in odoms[n + 10:]])
    assert np.median(np.diff(stamps)) == pytest.approx(S // 200, rel=0.25)  # 5 ms ticks
    # A limit set at run time applies to the next command.
    (result,) = set_parameters(node, spin, max_wheel_speed=0.1)
    assert result.successful, result.reason
    left = node.create_publisher(Float64, 'wheel_left/velocity', COMMAND)
    wait_for(matched(left), STARTUP, spin=spin)
    left.publish(Float64(data=0.4))
    wait_for(lambda: odoms[-1].twist.twist.linear.x != 0.0, STARTUP, spin=spin)
    assert odoms[-1].twist.twist.linear.x == pytest.approx(0.05, abs=1e-15)  # (0.1 + 0) / 2


def test_use_sim_time_follows_clock(spawn: Any, node: Any, spin: Any) -> None:
    """With use_sim_time the stamps are /clock's and commands are timed in it, exactly."""
    # /clock from 1000 s, 10 ms of sim time per 5 ms of wall time: twice real time
    clock = ticking_clock(node, 1000 * S, 10_000_000, 0.005)
    _, odoms = start_sim(spawn, node, spin, 'use_sim_time:=true', 'publish_rate:=50.0',
                         'cmd_timeout:=0.0', 'look_ahead:=5.0')
    cmd_vel = node.create_publisher(TwistStamped, 'cmd_vel', COMMAND)
    wait_for(matched(cmd_vel), STARTUP, spin=spin)
    t1 = clock.ns + S
    for stamp, v in ((t1, 0.3), (t1 + 2 * S, 0.0)):
        msg = TwistStamped()
        msg.header = adapters.header('base_link', stamp)
        msg.twist.linear.x = v
        cmd_vel.publish(msg)
    n = len(odoms)
    wait_for(lambda: adapters.stamp_to_ns(odoms[-1].header.stamp) > t1 + 3 * S, STARTUP,
             spin=spin)
    stamps, poses = stamps_poses(odoms[n:])
    assert stamps.min() > 1000 * S and stamps.max() <= clock.ns
    expected = lab_pose_at(START, [[0.3, 0.3, 2.0]], 0.5, (stamps - t1) / S)
    assert pose_error(poses, expected) < EXACT
    assert_allclose(poses[-1, :2], np.array(START[:2]) + 0.6 * np.array(
        [math.cos(START[2]), math.sin(START[2])]), atol=1e-12)
    # Odometry at 50 Hz of sim time: about 0.02 s of sim time apart.
    assert np.median(np.diff(stamps)) == pytest.approx(0.02 * S, rel=0.3)


def test_late_wheel_cmd_is_integrated_from_its_stamp_and_a_stale_one_dropped(
        spawn: Any, node: Any, spin: Any) -> None:
    proc, odoms = start_sim(spawn, node, spin, 'cmd_timeout:=0.0', 'look_back:=0.25',
                            'wheel_radius:=0.1', 'publish_rate:=100.0')
    wheel_cmd = node.create_publisher(JointState, 'wheel_cmd', COMMAND)
    wait_for(matched(wheel_cmd), STARTUP, spin=spin)
    pause(spin, node, 0.3)  # the sim's history must reach 0.1 s back (it began at its start)
    joints = ['left_wheel_joint', 'right_wheel_joint']
    sent = now_ns(node)
    wheel_cmd.publish(adapters.joint_state(joints, np.empty(0), np.array([9.0, 9.0]),
                                           sent - S))  # 1 s late: dropped
    stamp = sent - S // 10  # 0.1 s late: integrated from its stamp
    wheel_cmd.publish(adapters.joint_state(joints, np.empty(0), np.array([2.0, 3.0]), stamp))
    wait_for(lambda: adapters.stamp_to_ns(odoms[-1].header.stamp) > sent + S // 2, STARTUP,
             spin=spin)
    assert 'wheel_cmd dropped' in proc.output and 'look_back' in proc.output
    stamps, poses = stamps_poses(odoms)
    later = np.any(poses != START, axis=1)  # published after it arrived: from its stamp on
    expected = lab_pose_at(START, [[0.2, 0.3, 100.0]], 0.5, (stamps[later] - stamp) / S)
    assert later.sum() > 20 and np.all(stamps[later] > sent)
    assert pose_error(poses[later], expected) < EXACT
    assert odoms[-1].twist.twist.linear.x == pytest.approx(0.25, abs=1e-15)


def test_late_wheel_cmd_takes_effect_on_arrival_and_odometry_stays_causal(
        spawn: Any, node: Any, spin: Any) -> None:
    """look_back 0 (the default): nothing published is rewritten; a warning says how late."""
    proc, odoms = start_sim(spawn, node, spin, 'cmd_timeout:=0.0', 'wheel_radius:=0.1',
                            'publish_rate:=100.0')
    wheel_cmd = node.create_publisher(JointState, 'wheel_cmd', COMMAND)
    wait_for(matched(wheel_cmd), STARTUP, spin=spin)
    pause(spin, node, 0.3)  # the stamp must follow the sim's start (older ones are garbage)
    sent = now_ns(node)
    stamp = sent - S // 10  # 0.1 s late: ten ticks
    wheel_cmd.publish(adapters.joint_state(JOINTS, np.empty(0), np.array([2.0, 3.0]), stamp))
    wait_for(lambda: adapters.stamp_to_ns(odoms[-1].header.stamp) > sent + S // 2, STARTUP,
             spin=spin)
    assert 'wheel_cmd applied on arrival' in proc.output and 'dropped' not in proc.output
    stamps, poses = stamps_poses(odoms)
    moving = np.flatnonzero(np.any(poses != START, axis=1))
    assert moving.size > 20 and np.all(np.diff(moving) == 1)
    still = stamps[:moving[0]]
    assert still[-1] > stamp  # published after the command's stamp, and never rewritten
    assert_allclose(poses[:moving[0]], np.tile(START, (moving[0], 1)), rtol=0, atol=0)
    # (0.2, 0.3) m/s: v = 0.25 m/s, w = 0.2 rad/s from the arrival on; when it arrived, from
    # the last heading (s before the last stamp; differences of int ns first: 1.8e18 ns as a
    # float is off by up to 128 ns).
    since = wrap_angle(poses[-1, 2] - START[2]) / 0.2
    elapsed = (stamps - stamps[-1]) / S + since  # s since the arrival
    # It took effect on arrival: the last still sample is the one at the change (s, float).
    assert abs(elapsed[moving[0] - 1]) < 1e-9 and elapsed[moving[0]] > 0.0
    assert odoms[moving[0] - 1].twist.twist.linear.x == 0.25
    assert (sent - stamps[-1]) / S + since < 0.0  # ... after it was sent
    expected = lab_pose_at(START, [[0.2, 0.3, 100.0]], 0.5, elapsed[moving])
    assert pose_error(poses[moving], expected) < EXACT


def test_clock_jumping_back_keeps_the_moving_robot_where_it_was(
        spawn: Any, node: Any, spin: Any) -> None:
    """/clock goes 100 s back under a robot driving at 1 m/s: it goes on from its last pose."""
    # /clock from 1000 s, 10 ms of sim time per 5 ms of wall time
    clock = ticking_clock(node, 1000 * S, 10_000_000, 0.005)
    joints = collect(node, JointState, 'joint_states', STATE)
    proc, odoms = start_sim(spawn, node, spin, 'use_sim_time:=true', 'cmd_timeout:=0.0')
    cmd_vel = node.create_publisher(TwistStamped, 'cmd_vel', COMMAND)
    wait_for(matched(cmd_vel), STARTUP, spin=spin)
    t1 = clock.ns + S // 2
    msg = TwistStamped()
    msg.header = adapters.header('base_link', t1)
    msg.twist.linear.x = 1.0
    cmd_vel.publish(msg)
    wait_for(lambda: adapters.stamp_to_ns(odoms[-1].header.stamp) > t1 + S, STARTUP, spin=spin)
    clock.ns -= 100 * S  # the next /clock is 100 s back
    back = clock.ns  # after the jump /clock says back + k * 10 ms, k = 1, 2, ...
    wait_for(lambda: sum(adapters.stamp_to_ns(m.header.stamp) < 1000 * S for m in odoms) > 20,
             STARTUP, spin=spin)
    stamps, poses = stamps_poses(odoms)
    first = int(np.argmax(stamps < 1000 * S))  # the first sample after the jump
    before, after = slice(first), slice(first, None)
    assert np.all(stamps[before] >= 1000 * S) and np.all(stamps[after] < 1000 * S)
    assert np.all(np.diff(stamps[before]) > 0) and np.all(np.diff(stamps[after]) > 0)
    # A sample at the jump itself, at the first /clock time the sim saw after it (rclpy's
    # /clock reader is best effort, depth 1: under load it can miss the first one back)...
    jumped = int(stamps[first])
    assert (jumped - back) % 10_000_000 == 0 and back < jumped <= back + S // 10
    assert f'at {jumped / S:.3f} s, pending commands dropped' in proc.output
    assert_allclose(poses[first], poses[first - 1], rtol=0, atol=1e-9)  # ... where it was
    # Moving before: 1 m/s from t1 on, along theta = 0.5.
    moved = lab_pose_at(START, [[1.0, 1.0, 100.0]], 0.5, (stamps[before] - t1) / S)
    assert pose_error(poses[before], moved) < EXACT
    assert poses[first - 1, 0] - START[0] > 0.9 * math.cos(START[2])  # it had driven > 0.9 m
    # ... and after, at 1 m/s from the last pose: no teleport to the oldest pose kept.
    going_on = lab_pose_at(poses[first - 1], [[1.0, 1.0, 100.0]], 0.5,
                           (stamps[after] - jumped) / S)
    assert pose_error(poses[after], going_on) < EXACT
    assert all(m.twist.twist.linear.x == 1.0 for m in odoms[first:])
    # The wheels too: the joint angles go on from where they were (radius 0.05 m).
    by_stamp = {adapters.stamp_to_ns(m.header.stamp): np.array(m.position) for m in joints}
    assert_allclose(by_stamp[jumped], by_stamp[stamps[first - 1]], rtol=0, atol=1e-9)
    later = max(k for k in by_stamp if k < 1000 * S)  # (joint_states may trail odom a little)
    assert later > jumped + S // 10
    assert_allclose(by_stamp[later] - by_stamp[jumped], [(later - jumped) / S / 0.05] * 2,
                    rtol=0, atol=1e-9)
    assert 'time jumped back' in proc.output


def one_arc_pose(a: np.ndarray, b: np.ndarray, dt: float, t: float) -> np.ndarray:
    """The pose ``t`` s after ``a`` if the motion to ``b``, ``dt`` s after it, is one arc.

    The arc's (v, w) from its ends: w = dtheta / dt; the chord, seen from ``a``, points at
    dtheta / 2 and has length 2 R sin(dtheta / 2), so v dt = (chord . heading) h / sin h with
    h = dtheta / 2. Then the lab's step from ``a`` for ``t``.
    """
    dth = float(wrap_angle(b[2] - a[2]))
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = c * (b[0] - a[0]) + s * (b[1] - a[1]), -s * (b[0] - a[0]) + c * (b[1] - a[1])
    if abs(dth) < 1e-12:  # straight (a float heading difference, not a turn)
        v, w = dx / dt, 0.0
    else:
        h = dth / 2
        v, w = (dx * math.cos(h) + dy * math.sin(h)) * h / math.sin(h) / dt, dth / dt
    return np.array(lab_step(*a, v - w * 0.25, v + w * 0.25, t, 0.5))


def test_a_sample_at_each_speed_change_makes_every_interval_one_arc(
        spawn: Any, node: Any, spin: Any) -> None:
    """Speeds change between the 10 Hz ticks: /tf gets a sample at each change (issue 11)."""
    links = collect_links(node)
    _, odoms = start_sim(spawn, node, spin, 'publish_rate:=10.0', 'cmd_timeout:=0.0')
    cmd_vel = node.create_publisher(TwistStamped, 'cmd_vel', COMMAND)
    wait_for(matched(cmd_vel), STARTUP, spin=spin)
    t1 = now_ns(node) + 400_000_000
    plan = [(0, 0.3, 0.5), (37_000_000, 0.5, -0.8), (151_000_000, 0.2, 0.0),
            (230_000_000, -0.3, 1.2), (391_123_457, 0.4, 0.3), (500_000_000, 0.0, 0.0)]
    for offset, v, w in plan:  # all sent now, stamped up to 0.9 s ahead
        msg = TwistStamped()
        msg.header = adapters.header('base_link', t1 + offset)
        msg.twist.linear.x, msg.twist.angular.z = v, w
        cmd_vel.publish(msg)
    end = t1 + plan[-1][0]
    wait_for(lambda: sum(adapters.stamp_to_ns(f.header.stamp) > end for f in links) > 3
             and adapters.stamp_to_ns(odoms[-1].header.stamp) > end, STARTUP, spin=spin)
    samples = [adapters.transform_to_pose(f)[2:] for f in links
               if (f.header.frame_id, f.child_frame_id) == ('odom', 'base_link')]
    stamps = np.array([stamp for stamp, _ in samples])
    poses = np.array([pose for _, pose in samples])
    assert np.all(np.diff(stamps) > 0)  # in stamp order, one sample per stamp
    changes = {t1 + offset for offset, _, _ in plan}
    assert changes <= set(stamps.tolist())  # a sample at each change, between the ticks
    odom_stamps = {adapters.stamp_to_ns(m.header.stamp) for m in odoms}
    assert set(stamps[stamps <= max(odom_stamps)].tolist()) <= odom_stamps  # odom too
    # Every interval is one arc: its midpoint from the ends matches the truth (the lab's R form
    # over the plan), before, during and after the commands.
    actions = [[v - w * 0.25, v + w * 0.25, (nxt - offset) / S]
               for (offset, v, w), (nxt, _, _) in zip(plan, plan[1:])]
    checked = 0
    for a, b, sa, sb in zip(poses, poses[1:], stamps, stamps[1:]):
        m = (sa + sb) // 2
        mid = lab_pose_at(START, actions, 0.5, (m - t1) / S)
        got = one_arc_pose(a, b, (sb - sa) / S, (m - sa) / S)
        assert pose_error(got, mid) < EXACT, (sa - t1, sb - t1)
        checked += int(t1 <= sa < end)
    assert checked >= len(plan) - 1 + 4  # the changes and the 10 Hz ticks within 0.5 s
