"""Bad inputs (issue 7): each refused with a clear message naming what is wrong.

A running node logs a warning, drops the input and keeps running; a node given a bad
configuration refuses to start (exit status 2, the parameter named); the bag tools exit
non-zero with an ``error:`` line, never with a traceback. Cases already covered elsewhere
are listed in docs/reliability.md with the test that covers them.
"""

from __future__ import annotations

from collections.abc import Callable
import math
from pathlib import Path
import shutil
import struct
import subprocess
import time
from typing import Any

from geometry_msgs.msg import TransformStamped, TwistStamped
from mcap.writer import Writer
from nav_msgs.msg import Odometry
import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState, LaserScan, PointCloud2
from std_msgs.msg import Float64

from planar_robot import adapters, kinematics
from planar_robot.bag.info_cli import main as info_main
from planar_robot.bag.reader import BagMessage, BagReader
from planar_robot.bag.repair_cli import main as repair_main
from planar_robot.bag.ros_qos import offered_qos
from planar_robot.bag.writer import BagWriter
from planar_robot.drive_config import DriveConfig
from planar_robot.drive_model import MAX_SPEED, DriveModel, TooFastCommandError
from planar_robot.frames import FrameGraph
from planar_robot.msgtypes import message_definition
from planar_robot.projection import beam_stamps, cloud_array, project_scan
from planar_robot.qos import COMMAND, SENSOR, STATE, TF, TF_STATIC
from planar_robot.scan import load_scan
from planar_robot.se2 import pose_to_matrix
from planar_robot.testing import fixtures
from planar_robot.testing.fixtures import (
    collect,
    executable,
    frame_publishers,
    now_ns,
    tf_of,
    ticking_clock,
    wait_for,
)

STARTUP = 15.0
"""Seconds allowed for processes to start and discover each other (discovery: up to 2.5 s)."""
S = 1_000_000_000
START = (1.0, -2.0, 0.5)
JOINTS = ['left_wheel_joint', 'right_wheel_joint']
EXACT = 1e-6


def read_all(path: Path) -> list[BagMessage]:
    """Every readable message of a bag."""
    with BagReader(path) as bag:
        return list(bag.messages())
"""m / rad: the simulator integrates exactly; this bounds the round-off of a run."""


# -- helpers ---------------------------------------------------------------------------------

def run_to_exit(env: dict[str, str], name: str, *args: str,
                timeout: float = STARTUP) -> tuple[int, str]:
    """Run a package executable to its end; (exit status, stdout + stderr)."""
    done = subprocess.run([executable(name), *args], env=env, capture_output=True, text=True,
                          timeout=timeout)
    return done.returncode, done.stdout + done.stderr


def no_traceback(output: str) -> None:
    assert 'Traceback' not in output, output


def matched(*pubs: Any) -> Callable[[], bool]:
    return lambda: all(p.get_subscription_count() > 0 for p in pubs)


def start_sim(spawn: Any, node: Any, spin: Any, *params: str) -> tuple[Any, list[Odometry]]:
    return fixtures.start_sim(spawn, node, spin, START, *params, timeout=STARTUP)


def poses_of(odoms: list[Odometry]) -> tuple[np.ndarray, np.ndarray]:
    return (np.array([adapters.stamp_to_ns(m.header.stamp) for m in odoms]),
            np.array([adapters.odometry_to_pose(m)[1] for m in odoms]))


def pause(spin: Callable[[float], None], node: Any, seconds: float) -> None:
    """Spin (processing messages) until ``seconds`` of node time have passed."""
    until = now_ns(node) + round(seconds * S)
    wait_for(lambda: now_ns(node) >= until, seconds + 5.0, period=0.005, spin=spin)


def twist(v: float, w: float, stamp_ns: int = 0) -> TwistStamped:
    msg = TwistStamped()
    msg.header = adapters.header('base_link', stamp_ns)
    msg.twist.linear.x, msg.twist.angular.z = v, w
    return msg


def wheel_cmd(phi_left: float, phi_right: float, stamp_ns: int = 0) -> JointState:
    return adapters.joint_state(JOINTS, np.empty(0), np.array([phi_left, phi_right]), stamp_ns)


# -- commands --------------------------------------------------------------------------------

def test_model_refuses_faster_than_light_and_stays_finite_at_the_limit() -> None:
    """1e308 m/s is finite, but integrating it overflows: refused, the state unchanged."""
    model = DriveModel(DriveConfig(cmd_timeout=0.0), START, 10 * S)
    for vl, vr in [(1e308, 1e308), (1e308, -1e308), (-1e308, 0.0), (0.0, MAX_SPEED * 1.0001)]:
        with pytest.raises(TooFastCommandError, match='speed of light'):
            model.command(vl, vr, 11 * S, 11 * S)
    assert model.pending == 0
    # The fastest accepted commands, held to the end of int64 time (292 years): finite.
    end = 2**63 - 1
    model.command(-MAX_SPEED, MAX_SPEED, 11 * S, 11 * S)  # spinning on the spot
    state = model.state_at(end)
    assert np.all(np.isfinite(state.pose)) and np.all(np.isfinite(state.wheel_angles))
    assert_allclose(state.pose[:2], START[:2], rtol=0, atol=1e-6)
    straight = DriveModel(DriveConfig(cmd_timeout=0.0), START, 10 * S)
    straight.command(MAX_SPEED, MAX_SPEED, 11 * S, 11 * S)  # at the speed of light
    state = straight.state_at(end)
    travelled = MAX_SPEED * (end - 11 * S) / S
    assert np.all(np.isfinite(state.wheel_angles))
    assert_allclose(state.pose, [START[0] + travelled * math.cos(START[2]),
                                 START[1] + travelled * math.sin(START[2]), START[2]], rtol=1e-12)


def test_overflowing_commands_are_dropped_and_the_state_stays_finite(
        spawn: Any, node: Any, spin: Any) -> None:
    proc, odoms = start_sim(spawn, node, spin, 'cmd_timeout:=0.0')
    left = node.create_publisher(Float64, 'wheel_left/velocity', COMMAND)
    joint = node.create_publisher(JointState, 'wheel_cmd', COMMAND)
    cmd_vel = node.create_publisher(TwistStamped, 'cmd_vel', COMMAND)
    wait_for(matched(left, joint, cmd_vel), STARTUP, spin=spin)
    left.publish(Float64(data=1e308))
    joint.publish(wheel_cmd(1e308, 1e308))        # x 0.05 m: 5e306 m/s
    joint.publish(wheel_cmd(1e308, -1e308))
    cmd_vel.publish(twist(1e308, 0.0))
    cmd_vel.publish(twist(0.0, 1e308))            # 0.25 * 1e308 m/s on each wheel
    cmd_vel.publish(twist(-1e308, 1e308))
    wait_for(lambda: all(f'{k} dropped' in proc.output
                         for k in ('wheel_left/velocity', 'wheel_cmd', 'cmd_vel')),
             STARTUP, spin=spin)
    assert 'speed of light' in proc.output
    n = len(odoms)
    wait_for(lambda: len(odoms) > n + 10, 5.0, spin=spin)  # still publishing
    _, poses = poses_of(odoms)
    assert_allclose(poses, np.tile(START, (len(poses), 1)), rtol=0, atol=1e-15)
    # Still alive and listening: a sane command after the insane ones moves it.
    left.publish(Float64(data=0.3))
    wait_for(lambda: odoms[-1].twist.twist.linear.x != 0.0, STARTUP, spin=spin)
    assert odoms[-1].twist.twist.linear.x == pytest.approx(0.15, abs=1e-15)
    _, poses = poses_of(odoms)
    assert np.all(np.isfinite(poses))
    assert proc.exited() is None


def test_negative_zero_is_zero(spawn: Any, node: Any, spin: Any) -> None:
    proc, odoms = start_sim(spawn, node, spin, 'cmd_timeout:=0.0')
    left = node.create_publisher(Float64, 'wheel_left/velocity', COMMAND)
    right = node.create_publisher(Float64, 'wheel_right/velocity', COMMAND)
    joint = node.create_publisher(JointState, 'wheel_cmd', COMMAND)
    cmd_vel = node.create_publisher(TwistStamped, 'cmd_vel', COMMAND)
    wait_for(matched(left, right, joint, cmd_vel), STARTUP, spin=spin)
    right.publish(Float64(data=0.2))  # moving, then every input says -0.0
    wait_for(lambda: odoms[-1].twist.twist.linear.x != 0.0, STARTUP, spin=spin)
    right.publish(Float64(data=-0.0))
    left.publish(Float64(data=-0.0))
    joint.publish(wheel_cmd(-0.0, -0.0))
    cmd_vel.publish(twist(-0.0, -0.0))
    wait_for(lambda: odoms[-1].twist.twist.linear.x == 0.0
             and odoms[-1].twist.twist.angular.z == 0.0, STARTUP, spin=spin)
    stopped = len(odoms)
    wait_for(lambda: len(odoms) > stopped + 10, 5.0, spin=spin)
    _, poses = poses_of(odoms[stopped:])
    assert np.all(poses == poses[0])  # not a creep: exactly still
    assert 'dropped' not in proc.output
    assert abs(poses[0][2] - START[2]) > 0.0  # it had turned (right wheel alone)


def test_out_of_order_stamps_give_the_in_order_run(spawn: Any, node: Any, spin: Any) -> None:
    _, odoms = start_sim(spawn, node, spin, 'publish_rate:=200.0', 'cmd_timeout:=0.0',
                         'look_ahead:=3.0')
    joint = node.create_publisher(JointState, 'wheel_cmd', COMMAND)
    wait_for(matched(joint), STARTUP, spin=spin)
    t1 = now_ns(node) + S // 2
    plan = [(t1, 4.0, 6.0), (t1 + 300_000_000, -2.0, 3.0), (t1 + 700_000_000, 5.0, 5.0),
            (t1 + 1_000_000_000, 0.0, 0.0)]  # rad/s, radius 0.05 m
    for stamp, pl, pr in [plan[2], plan[0], plan[3], plan[1]]:  # scrambled, all ahead
        joint.publish(wheel_cmd(pl, pr, stamp))
    wait_for(lambda: adapters.stamp_to_ns(odoms[-1].header.stamp) > plan[-1][0] + S // 5,
             STARTUP, spin=spin)
    actions = [[0.05 * pl, 0.05 * pr, (nxt - stamp) / S]
               for (stamp, pl, pr), (nxt, _, _) in zip(plan, plan[1:])]
    stamps, poses = poses_of(odoms)
    expected = kinematics.pose_at(START, actions, 0.5, (stamps - t1) / S)
    d = np.abs(poses - expected)
    d[:, 2] = np.abs(np.angle(np.exp(1j * (poses[:, 2] - expected[:, 2]))))
    assert d.max() < EXACT
    assert ((stamps > t1) & (stamps < plan[-1][0])).sum() > 0.5 * 200 * 1.0  # sampled


@pytest.mark.parametrize(('sec', 'nanosec', 'why'), [
    (2**31 - 1, 999_999_999, 'look_ahead'),   # 2038: the largest stamp a Time holds
    (0, 1, "before the timeline's start"),    # 1 ns after the epoch
    (-2**31, 0, "before the timeline's start"),  # 1901
])
def test_far_future_and_far_past_stamps_are_dropped(spawn: Any, node: Any, spin: Any,
                                                    sec: int, nanosec: int, why: str) -> None:
    proc, odoms = start_sim(spawn, node, spin, 'cmd_timeout:=0.0')
    joint = node.create_publisher(JointState, 'wheel_cmd', COMMAND)
    cmd_vel = node.create_publisher(TwistStamped, 'cmd_vel', COMMAND)
    wait_for(matched(joint, cmd_vel), STARTUP, spin=spin)
    stamp = sec * S + nanosec
    joint.publish(wheel_cmd(5.0, 5.0, stamp))
    cmd_vel.publish(twist(0.5, 0.0, stamp))
    wait_for(lambda: 'wheel_cmd dropped' in proc.output and 'cmd_vel dropped' in proc.output,
             STARTUP, spin=spin)
    assert why in proc.output
    # Nothing waits in the timeline for 2038, nothing re-integrates 1970: it never moves.
    joint.publish(wheel_cmd(2.0, 2.0))  # a good one behind them (same topic, in order)
    wait_for(lambda: odoms[-1].twist.twist.linear.x != 0.0, STARTUP, spin=spin)
    assert odoms[-1].twist.twist.linear.x == pytest.approx(0.1, abs=1e-15)
    first_moving = next(m for m in odoms if m.twist.twist.linear.x != 0.0)
    before = odoms[:odoms.index(first_moving)]
    _, poses = poses_of(before)
    assert_allclose(poses, np.tile(START, (len(poses), 1)), rtol=0, atol=1e-15)


# -- parameters ------------------------------------------------------------------------------

BAD_CONFIGURATIONS = [
    # each of these started (or died with a traceback) before this suite
    ('diffdrive_sim', ['-p', 'initial_pose:=[]'], "parameter 'initial_pose'"),
    ('scan_to_world', ['-p', "global_frame:=''"], "parameter 'global_frame'"),
    ('scan_replayer', ['-p', "frame_id:=''"], "parameter 'frame_id'"),
    ('scan_replayer', ['-p', 'base_frame:=laser'], "parameter 'base_frame'"),
    ('diffdrive_sim', ['-p', 'wheel_separation:='], "'-p wheel_separation:='"),
    ('scan_to_world', ['--params-file', '/nonexistent/robot.yaml'], '/nonexistent/robot.yaml'),
    # non-positive geometry and rate (zero and the other signs: test_diffdrive_sim test_4)
    ('diffdrive_sim', ['-p', 'wheel_radius:=-0.05'], "parameter 'wheel_radius'"),
    # a wrong type (an integer for a double) and a pose of the wrong length
    ('diffdrive_sim', ['-p', 'wheel_separation:=1'], "parameter 'wheel_separation'"),
    ('diffdrive_sim', ['-p', 'initial_pose:=[1.0, 2.0, 3.0, 4.0]'], "parameter 'initial_pose'"),
]
"""(executable, ROS arguments, what the error must name): in ``make test``."""
MORE_BAD_CONFIGURATIONS = [
    ('scan_replayer', ['-p', 'mount:=[]'], "parameter 'mount'"),
    ('diffdrive_sim', ['-p', 'publish_rate:=-50.0'], "parameter 'publish_rate'"),
    ('drive_script', ['-p', 'wheel_radius:=0.0'], "parameter 'wheel_radius'"),
    ('diffdrive_sim', ['-p', 'publish_rate:=true'], "parameter 'publish_rate'"),
    ('diffdrive_sim', ['-p', 'initial_pose:=[1, 2, 3]'], "parameter 'initial_pose'"),
    ('diffdrive_sim', ['-p', 'initial_pose:=[a, b, c]'], "parameter 'initial_pose'"),
    ('scan_to_world', ['-p', 'queue_size:=2.5'], "parameter 'queue_size'"),
    ('scan_replayer', ['-p', 'scan_time:=fast'], "parameter 'scan_time'"),
    ('scan_to_world', ['-p', 'buffer_length:=0.0'], "parameter 'buffer_length'"),
    ('drive_script', ['-p', 'stream_rate:=0.0'], "parameter 'stream_rate'"),
]
"""More of the same kinds (other nodes, other types): in ``make reliability``."""


def refuse_all(env: dict[str, str], cases: list[tuple[str, list[str], str]]) -> None:
    """Start every case at once; each must exit 2 with ``error:`` naming what is wrong."""
    procs = [(exe, args, named, subprocess.Popen(
        [executable(exe), '--ros-args', *args], env=env, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True)) for exe, args, named in cases]
    failures = []
    for exe, args, named, proc in procs:
        try:
            output, _ = proc.communicate(timeout=STARTUP)
        except subprocess.TimeoutExpired:
            proc.kill()
            output, _ = proc.communicate()
        if (proc.returncode != 2 or 'error:' not in output or named not in output
                or 'Traceback' in output):
            failures.append(f'{exe} {" ".join(args)}: exit {proc.returncode}\n{output}')
    assert not failures, '\n'.join(failures)


def test_bad_configuration_refuses_to_start_naming_it(ros_env: dict[str, str]) -> None:
    refuse_all(ros_env, BAD_CONFIGURATIONS)


@pytest.mark.slow
def test_more_bad_configurations_refuse_to_start(ros_env: dict[str, str]) -> None:
    refuse_all(ros_env, MORE_BAD_CONFIGURATIONS)


def test_params_file_with_bad_values_refuses_to_start(ros_env: dict[str, str],
                                                      tmp_path: Path) -> None:
    params = tmp_path / 'robot.yaml'
    params.write_text('diffdrive_sim:\n  ros__parameters:\n    wheel_separation: -0.5\n')
    status, output = run_to_exit(ros_env, 'diffdrive_sim', '--ros-args', '--params-file',
                                 str(params))
    assert status == 2 and "error: parameter 'wheel_separation'" in output, output
    params.write_text('diffdrive_sim:\n  ros__parameters:\n    wheel_separation: [0.5\n')
    status, output = run_to_exit(ros_env, 'diffdrive_sim', '--ros-args', '--params-file',
                                 str(params))
    assert status == 2 and 'error: bad ROS arguments' in output and str(params) in output, output
    no_traceback(output)


def set_parameters(node: Any, spin: Any, target: str, **values: Any) -> list[Any]:
    """Set parameters on node ``target`` through its service; the results."""
    client = node.create_client(SetParameters, f'{target}/set_parameters')
    wait_for(client.service_is_ready, STARTUP, spin=spin)
    request = SetParameters.Request(
        parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
    future = client.call_async(request)
    wait_for(future.done, STARTUP, spin=spin)
    return list(future.result().results)


def test_run_time_changes_to_read_only_values_are_refused(spawn: Any, node: Any, spin: Any,
                                                          tmp_path: Path) -> None:
    scans = collect(node, LaserScan, 'scan', SENSOR)
    sim, odoms = start_sim(spawn, node, spin)
    replayer = spawn('scan_replayer', '--ros-args', '-p', 'publish_rate:=20.0')
    world = spawn('scan_to_world')
    wait_for(lambda: scans, STARTUP, spin=spin)
    refused = {
        'diffdrive_sim': {'wheel_radius': 0.1, 'odom_frame': 'map',
                          'left_wheel_joint': 'wheel', 'cmd_vel_stamped': False,
                          'publish_rate': 'fast', 'initial_pose': [1.0, 2.0, 3.0, 4.0]},
        'scan_replayer': {'scan_file': str(tmp_path / 'other.dat'), 'frame_id': 'lidar',
                          'mount': [0.0, 0.0, 0.0], 'publish_rate': 5.0},
        'scan_to_world': {'global_frame': 'map', 'wait_timeout': 2.0, 'queue_size': 5},
    }
    for target, values in refused.items():
        for name, value in values.items():  # one by one: each must be refused on its own
            (result,) = set_parameters(node, spin, target, **{name: value})
            assert not result.successful, (target, name)
            # (the result answers that one parameter: rclpy's type message need not name it)
            assert (name in result.reason or 'read-only' in result.reason
                    or 'Wrong parameter type' in result.reason), (target, name, result.reason)
    # Every node still runs, in the same frames.
    n_odom, n_scan = len(odoms), len(scans)
    wait_for(lambda: len(odoms) > n_odom + 20 and len(scans) > n_scan + 5, 5.0, spin=spin)
    assert odoms[-1].header.frame_id == 'odom' and scans[-1].header.frame_id == 'laser'
    for proc in (sim, replayer, world):
        assert proc.exited() is None, proc.output
        no_traceback(proc.output)


# -- scan files ------------------------------------------------------------------------------

def scan_file_cases(tmp_path: Path) -> list[tuple[Path, str]]:
    """(a scan file the replayer must refuse, what its error must say)."""
    (tmp_path / 'a_file').write_text('1.0 2.0 3.0\n')
    (tmp_path / 'binary.dat').write_bytes(b'\x89PNG\r\n\x1a\n\x00\x00\xff\xfe')
    (tmp_path / 'one_beam.dat').write_text('2.5\r\n')
    return [
        (tmp_path, 'is a directory'),
        # unreadable for root too (chmod 0 is not: root reads any file)
        (tmp_path / 'a_file' / 'scan.dat', 'cannot be read: Not a directory'),
        (tmp_path / ('x' * 300 + '.dat'), 'cannot be read: File name too long'),
        (tmp_path / 'binary.dat', 'not a text file'),
        (tmp_path / 'one_beam.dat', 'need at least 2 beams'),
    ]


def test_unreadable_scan_files_refuse_to_start(ros_env: dict[str, str],
                                               tmp_path: Path) -> None:
    cases = [('scan_replayer', ['-p', f'scan_file:={path}'], f'{path}: {what}')
             for path, what in scan_file_cases(tmp_path)]
    refuse_all(ros_env, cases)


HUGE = 1_000_000
"""Beams in the huge scan."""


LIVE_HUGE = 100_000
"""Beams of the huge scan sent through the live nodes: 10^6-beam (4 MB) best-effort scans are
mostly lost on loopback (docs/reliability.md); 10^5 (400 kB scans, 1.6 MB clouds) get through."""


def huge_ranges(beams: int = HUGE) -> np.ndarray:
    ranges = np.random.default_rng(7).uniform(0.5, 9.5, beams).round(2)
    ranges[::1000] = np.nan  # a thousand invalid beams
    return ranges


@pytest.mark.parametrize('layout', ['row', pytest.param('column_crlf', marks=pytest.mark.slow)])
def test_huge_scan_loads_and_projects(tmp_path: Path, layout: str) -> None:
    """10^6 beams: loaded, and projected per beam through the frame graph, in seconds."""
    ranges = huge_ranges()
    path = tmp_path / 'huge.dat'
    sep = ' ' if layout == 'row' else '\r\n'
    path.write_text(sep.join('nan' if np.isnan(r) else f'{r:.2f}' for r in ranges) + '\n',
                    newline='')
    t0 = time.perf_counter()
    scans = load_scan(path)
    loaded = time.perf_counter() - t0
    assert scans.shape == (1, HUGE)
    assert_array_equal(scans[0], ranges)
    graph = FrameGraph()
    for k in range(3):  # the robot drives 1 m/s along x; the scan spans 1 s, 1 us a beam
        graph.set_transform('odom', 'base_link', k * S, [float(k), 0.0, 0.0])
    graph.set_transform('base_link', 'laser', 0, [0.2, 0.0, math.pi], static=True)
    t0 = time.perf_counter()
    laser2odom = graph.lookup('odom', 'laser', beam_stamps(0, HUGE, 1e-6))
    inc = math.pi / (HUGE - 1)
    points, index = project_scan(ranges, -math.pi / 2, inc, 0.02, 30.0, laser2odom)
    cloud = cloud_array(points, index)
    projected = time.perf_counter() - t0
    assert cloud.size == HUGE - HUGE // 1000
    i = index[-1]  # the last beam at t = 1 s - 1 us: robot at x ~ 1, laser at x ~ 0.8
    a = -math.pi / 2 + i * inc
    expected = [1.0 - 1e-6 + 0.2 - ranges[i] * math.cos(a), -ranges[i] * math.sin(a)]
    assert_allclose(points[-1], expected, rtol=0, atol=1e-9)
    print(f'\n{layout}: {HUGE} beams, {path.stat().st_size / 1e6:.1f} MB: load {loaded:.2f} s, '
          f'per-beam lookup + projection {projected:.2f} s')


@pytest.mark.slow
def test_huge_scan_goes_through_the_live_nodes(spawn: Any, node: Any, spin: Any,
                                               tmp_path: Path) -> None:
    """10^5 beams published by scan_replayer, projected by scan_to_world: a 1.6 MB cloud."""
    ranges = huge_ranges(LIVE_HUGE)
    path = tmp_path / 'huge.dat'
    path.write_text(' '.join('nan' if np.isnan(r) else f'{r:.2f}' for r in ranges) + '\n')
    clouds = collect(node, PointCloud2, 'cloud', SENSOR)
    scans = collect(node, LaserScan, 'scan', SENSOR)
    spawn('diffdrive_sim', '--ros-args', '-p', 'initial_pose:=[5.0, -7.0, -0.785]')
    started = time.monotonic()
    replayer = spawn('scan_replayer', '--ros-args', '-p', f'scan_file:={path}',
                     '-p', 'publish_rate:=2.0')
    world = spawn('scan_to_world')
    wait_for(lambda: scans, 60.0, spin=spin)
    first_scan = time.monotonic() - started
    wait_for(lambda: clouds, 60.0, spin=spin)
    first_cloud = time.monotonic() - started
    wait_for(lambda: len(clouds) >= 2, 90.0, spin=spin)
    second_cloud = time.monotonic() - started
    assert len(scans[0].ranges) == LIVE_HUGE
    for msg in clouds:
        assert msg.width == LIVE_HUGE - LIVE_HUGE // 1000
    assert replayer.exited() is None and world.exited() is None
    print(f'\n{LIVE_HUGE} beams over DDS at 2 Hz: first scan {first_scan:.1f} s after start, '
          f'first cloud {first_cloud:.1f} s, second {second_cloud:.1f} s; by then about '
          f'{int(2 * (second_cloud - first_scan)) + 1} scans published, {len(scans)} scans '
          f'(400 kB) and {len(clouds)} clouds (1.6 MB) received (best effort)')


# -- frames ----------------------------------------------------------------------------------

LAB_ROBOT = (5.0, -7.0, -math.pi / 4)
LAB_MOUNT = (0.2, 0.0, math.pi)


def lab_points(ranges: np.ndarray, robot: tuple[float, ...]) -> np.ndarray:
    """The lab's formula T_robot @ T_mount @ p for every beam of a -pi/2..pi/2 scan."""
    angles = np.linspace(-math.pi / 2, math.pi / 2, ranges.size)
    p = np.stack([ranges * np.cos(angles), ranges * np.sin(angles), np.ones(ranges.size)])
    return (pose_to_matrix(*robot) @ pose_to_matrix(*LAB_MOUNT) @ p)[:2].T


def lab_scan(stamp_ns: int, ranges: np.ndarray, frame: str = 'laser') -> LaserScan:
    return adapters.laser_scan(ranges, frame, stamp_ns, -math.pi / 2,
                               math.pi / (ranges.size - 1), 0.02, 30.0, 0.1)


def cloud_xy(msg: Any) -> np.ndarray:
    cloud = adapters.point_cloud_array(msg)
    return np.stack([cloud['x'], cloud['y']], axis=-1).astype(np.float64)


def resend_until(pub: Any, msg: Any, done: Callable[[], Any], spin: Any,
                 timeout: float = STARTUP) -> Any:
    """Publish ``msg`` (best effort) every 0.2 s until ``done()``; its value."""
    last = [-math.inf]

    def check() -> Any:
        value = done()
        if not value and time.monotonic() - last[0] > 0.2:
            pub.publish(msg)
            last[0] = time.monotonic()
        return value

    return wait_for(check, timeout, spin=spin)


def test_bad_links_and_malformed_scans_are_dropped_unknown_frames_named(spawn: Any, node: Any,
                                                        spin: Any) -> None:

    clouds = collect(node, PointCloud2, 'cloud', SENSOR)
    proc = spawn('scan_to_world', '--ros-args', '-p', 'wait_timeout:=0.3')
    scan_pub = node.create_publisher(LaserScan, 'scan', SENSOR)
    frames_pub, static_pub = frame_publishers(node)
    wait_for(matched(scan_pub, frames_pub, static_pub), STARTUP, spin=spin)
    t0 = now_ns(node)

    def link(parent: str, child: str, pose: tuple[float, ...], k: int = 0) -> TransformStamped:
        return adapters.pose_to_transform(np.array(pose), parent, child, t0 + k * S // 10)

    for _ in range(5):  # the same samples again: nothing lost while the reader matches back
        static_pub.publish(tf_of(link('base_link', 'laser', LAB_MOUNT)))
        frames_pub.publish(tf_of(*(link('odom', 'base_link', LAB_ROBOT, k) for k in range(3))))
        spin(0.1)
    # A cycle (laser -> odom closes odom -> base_link -> laser), self links, empty ids,
    # a non-finite pose; each on both topics. None may change the chain. A 3D link (it
    # rolls the laser) is not used either, and said so once.
    rolled = link('base_link', 'laser', LAB_MOUNT, 2)
    rolled.transform.rotation.x = 0.5
    bad = [link('laser', 'odom', (1.0, 2.0, 0.0)), link('base_link', 'base_link', (0, 0, 0)),
           link('', 'base_link', (0, 0, 0)), link('odom', '', (0, 0, 0)),
           link('odom', 'base_link', (math.nan, 0.0, 0.0), 1), rolled]
    for msg in bad:
        frames_pub.publish(tf_of(msg))
        static_pub.publish(tf_of(msg))
    wait_for(lambda: 'ignored link' in proc.output and "not using 'base_link' -> 'laser'"
             in proc.output, STARTUP, spin=spin)
    ranges = np.full(361, 2.0)
    stamp = t0 + S // 20  # between the samples k = 0 and 1 (k = 1 was sent again as NaN)
    resend_until(scan_pub, lab_scan(stamp, ranges), lambda: clouds, spin)
    assert_allclose(cloud_xy(clouds[0]), lab_points(ranges, LAB_ROBOT), rtol=0, atol=1e-5)
    # A scan in a frame nobody publishes, and one with no frame id: named, dropped.
    for frame in ('nowhere', ''):
        resend_until(scan_pub, lab_scan(stamp + S // 10, ranges, frame),
                     lambda f=frame: f"unknown frame '{f}'" in proc.output, spin)
    warning = next(line for line in proc.output.splitlines() if "unknown frame 'nowhere'" in line)
    assert 'dropped the scan' in warning and 'after 0.3 s' in warning
    assert len(clouds) == 1 and proc.exited() is None
    # Malformed scans: no beams, a NaN or absurd time_increment, a NaN range_min.
    malformed = []
    for k, (field, value) in enumerate([('ranges', []), ('time_increment', math.nan),
                                        ('time_increment', 1e30), ('range_min', math.nan)]):
        msg = lab_scan(stamp + (k + 1) * 10_000_000, ranges)
        setattr(msg, field, value)
        malformed.append(msg)
    for _ in range(3):  # best effort: a few copies each
        for msg in malformed:
            scan_pub.publish(msg)
        spin(0.05)
    good = lab_scan(stamp + 90_000_000, ranges)
    projected = resend_until(scan_pub, good, lambda: [  # it still projects
        m for m in clouds if adapters.stamp_to_ns(m.header.stamp) == stamp + 90_000_000], spin)
    assert projected[0].width == 361
    bad_stamps = {adapters.stamp_to_ns(m.header.stamp) for m in malformed}
    assert not [m for m in clouds if adapters.stamp_to_ns(m.header.stamp) in bad_stamps
                and m.width > 0]
    assert 'bad scan' in proc.output and proc.exited() is None
    no_traceback(proc.output)


def test_a_clock_reset_is_survived(spawn: Any, node: Any, spin: Any) -> None:
    """/clock jumps 100 s back under the whole system: it restarts and projects again."""
    # /clock from 1000 s, 10 ms of sim time per 10 ms of wall time
    clock = ticking_clock(node, 1000 * S, 10_000_000, 0.01)
    clouds = collect(node, PointCloud2, 'cloud', SENSOR)
    sim = spawn('diffdrive_sim', '--ros-args', '-p', 'use_sim_time:=true',
                '-p', f'initial_pose:={list(LAB_ROBOT)}')
    replayer = spawn('scan_replayer', '--ros-args', '-p', 'use_sim_time:=true')
    world = spawn('scan_to_world', '--ros-args', '-p', 'use_sim_time:=true')
    # A teleop streaming zeros (so the simulator has a timeline to restart); its first
    # message is stamped far ahead: its rejection shows the stream reaches the simulator.
    joint = node.create_publisher(JointState, 'wheel_cmd', COMMAND)
    resend_until(joint, wheel_cmd(0.0, 0.0, 2**40), lambda: 'wheel_cmd dropped' in sim.output,
                 spin)
    node.create_timer(0.1, lambda: joint.publish(wheel_cmd(0.0, 0.0)))
    pause(spin, node, 0.6)  # a timeline with commands to go on from
    wait_for(lambda: len(clouds) >= 3, STARTUP, spin=spin)
    assert all(adapters.stamp_to_ns(m.header.stamp) > 1000 * S for m in clouds)
    n = len(clouds)
    clock.ns -= 100 * S  # the reset: about 1003 s -> 903 s
    wait_for(lambda: len(clouds) > n + 3
             and adapters.stamp_to_ns(clouds[-1].header.stamp) < 1000 * S, STARTUP, spin=spin)
    after = [m for m in clouds[n:] if adapters.stamp_to_ns(m.header.stamp) < 1000 * S]
    assert len(after) >= 3
    xy = cloud_xy(after[-1])
    ranges = load_scan(Path(__file__).resolve().parents[2] / 'data' / 'laserscan.dat')[0]
    assert_allclose(xy, lab_points(ranges, LAB_ROBOT), rtol=0, atol=1e-5)
    try:
        wait_for(lambda: 'time jumped back' in world.output
                 and 'time jumped back' in sim.output, 5.0, spin=spin)
    except TimeoutError:
        raise AssertionError(f'{sim.output}\n{world.output}\n{replayer.output}') from None
    for proc in (sim, replayer, world):
        assert proc.exited() is None, proc.output
        no_traceback(proc.output)


def write_lab_bag(path: Path, t0: int, seconds: float = 1.0) -> None:
    """A bag of the lab scene: odom -> base_link at 50 Hz, the mount, scans at 10 Hz."""
    messages = [(t0, '/tf_static', tf_of(adapters.pose_to_transform(
        np.array(LAB_MOUNT), 'base_link', 'laser', t0)))]
    for k in range(int(seconds * 50) + 1):
        stamp = t0 + k * 20_000_000
        messages.append((stamp, '/tf', tf_of(adapters.pose_to_transform(
            np.array(LAB_ROBOT), 'odom', 'base_link', stamp))))
    for i in range(int(seconds * 10)):
        stamp = t0 + 50_000_000 + i * 100_000_000
        messages.append((stamp, '/scan', lab_scan(stamp, np.full(361, 2.0))))
    with BagWriter(path) as bag:
        bag.add_topic('/tf_static', 'tf2_msgs/msg/TFMessage', [offered_qos(TF_STATIC)])
        bag.add_topic('/tf', 'tf2_msgs/msg/TFMessage', [offered_qos(TF)])
        bag.add_topic('/scan', 'sensor_msgs/msg/LaserScan', [offered_qos(SENSOR)])
        for stamp, topic, msg in sorted(messages, key=lambda m: m[0]):
            bag.write(topic, stamp, serialize_message(msg))


def test_a_looping_bag_is_survived(spawn: Any, node: Any, spin: Any, tmp_path: Path) -> None:
    """bag_play --loop: every second the frames go 1 s back (past a 0.5 s history)."""
    write_lab_bag(tmp_path / 'lab', 1000 * S)
    clouds = collect(node, PointCloud2, 'cloud', SENSOR)
    world = spawn('scan_to_world', '--ros-args', '-p', 'buffer_length:=0.5')
    play = spawn('bag_play', str(tmp_path / 'lab'), '--loop', '--wait-for-subscribers',
                 str(STARTUP))
    wait_for(lambda: 'time went backwards' in world.output, STARTUP, spin=spin)
    n = len(clouds)
    first = time.monotonic()
    wait_for(lambda: len(clouds) >= n + 15, 10.0, spin=spin)  # 10 scans per loop
    elapsed = time.monotonic() - first
    assert elapsed > 1.0  # from more than one loop
    print(f'\nlooping bag: {len(clouds) - n} clouds in {elapsed:.2f} s after the first '
          'restart (10 scans/s played)')
    ranges = np.full(361, 2.0)
    for msg in clouds:
        assert_allclose(cloud_xy(msg), lab_points(ranges, LAB_ROBOT), rtol=0, atol=1e-5)
    assert play.exited() is None and world.exited() is None
    no_traceback(world.output)


# -- bags ------------------------------------------------------------------------------------

BAG_T0 = 1_700_000_000 * S


def float_bag(path: Path, n: int = 20, options: Any = None) -> list[float]:
    """A bag directory of ``n`` Float64 on /value, 1 ms apart; the values."""
    with BagWriter(path, options) as bag:
        bag.add_topic('/value', 'std_msgs/msg/Float64', [offered_qos(STATE)])
        for i in range(n):
            bag.write('/value', BAG_T0 + i * 1_000_000, serialize_message(Float64(data=i)))
    return [float(i) for i in range(n)]


def unknown_type_mcap(path: Path, with_known: bool) -> None:
    """A lone MCAP with a topic of a type no installed package defines (and /value)."""
    with open(path, 'wb') as fh:
        writer = Writer(fh)
        writer.start(profile='ros2', library='test')
        widget = writer.register_schema('acme_msgs/msg/Widget', 'ros2msg', b'float64 x\n')
        channels = [writer.register_channel('/widget', 'cdr', widget)]
        payloads = [b'\x00\x01\x00\x00' + struct.pack('<d', 1.5)]
        if with_known:
            value = writer.register_schema(
                'std_msgs/msg/Float64', 'ros2msg',
                message_definition('std_msgs/msg/Float64').encode())
            channels.append(writer.register_channel('/value', 'cdr', value))
            payloads.append(serialize_message(Float64(data=2.5)))
        for i in range(10):
            for channel, data in zip(channels, payloads):
                writer.add_message(channel, BAG_T0 + i * 1_000_000, data, BAG_T0)
        writer.finish()


def broken_bags(tmp_path: Path) -> dict[str, Path]:
    """Every kind of broken bag, by name (``float_bag`` contents unless said otherwise)."""
    bags: dict[str, Path] = {}
    good = tmp_path / 'good'
    float_bag(good)
    mcap_data = (good / 'good_0.mcap').read_bytes()

    def bag_dir(name: str, data: bytes | None = mcap_data, metadata: bool = True) -> Path:
        d = tmp_path / name
        d.mkdir()
        if data is not None:
            (d / f'{name}_0.mcap').write_bytes(data)
        if metadata:
            shutil.copy(good / 'metadata.yaml', d / 'metadata.yaml')
        bags[name] = d
        return d

    bags['zero_bytes_file'] = tmp_path / 'zero.mcap'
    bags['zero_bytes_file'].write_bytes(b'')
    bags['wrong_magic_file'] = tmp_path / 'magic.mcap'
    bags['wrong_magic_file'].write_bytes(b'\x89MCAQ0\r\n' + mcap_data[8:])
    bag_dir('zero_bytes_in_dir', b'', metadata=False)  # a recorder killed at once
    split = bag_dir('zero_bytes_split')  # ... killed right after opening its second file
    (split / 'zero_bytes_split_1.mcap').write_bytes(b'')
    bag_dir('truncated', mcap_data[:int(len(mcap_data) * 0.6)])
    bag_dir('no_metadata', metadata=False)
    bad = bag_dir('bad_metadata')
    (bad / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: [9\n')
    bag_dir('no_mcap', None)
    bags['missing'] = tmp_path / 'missing'
    bags['unknown_type'] = tmp_path / 'widget.mcap'
    unknown_type_mcap(bags['unknown_type'], with_known=False)
    bags['unknown_and_known'] = tmp_path / 'mixed.mcap'
    unknown_type_mcap(bags['unknown_and_known'], with_known=True)
    return bags


BAG_INFO = {
    # name: (exit status, what the output must say)
    'zero_bytes_file': (1, 'empty file (0 B)'),
    'wrong_magic_file': (1, 'not an MCAP file (bad magic)'),
    'zero_bytes_in_dir': (1, 'zero_bytes_in_dir_0.mcap: empty file (0 B)'),
    'zero_bytes_split': (1, 'Messages:          20'),
    'truncated': (1, 'truncated after byte'),
    'no_metadata': (0, 'no metadata.yaml'),
    'bad_metadata': (0, 'unreadable metadata.yaml'),
    'no_mcap': (1, 'no .mcap file in this bag directory'),
    'missing': (1, 'no such bag'),
    'unknown_type': (0, 'Type: acme_msgs/msg/Widget | Count: 10'),
    'unknown_and_known': (0, 'Type: std_msgs/msg/Float64 | Count: 10'),
}


def test_bag_info_on_broken_bags(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bags = broken_bags(tmp_path)
    failures = []
    for name, (status, needle) in BAG_INFO.items():
        got = info_main([str(bags[name])])  # an exception here is a traceback for the user
        out = capsys.readouterr()
        text = out.out + out.err
        if got != status or needle not in text or (status and 'error:' not in text
                                                   and 'Problem:' not in text):
            failures.append(f'{name}: exit {got}, expected {status} and {needle!r}:\n{text}')
    assert not failures, '\n'.join(failures)


BAG_REPAIR = {
    # name: (exit status, messages readable after it, or None)
    'zero_bytes_file': (0, 0),
    'wrong_magic_file': (1, None),
    'zero_bytes_in_dir': (0, 0),
    'zero_bytes_split': (0, 20),
    'truncated': (0, None),  # a prefix: checked in test_bag_files
    'no_metadata': (0, 20),
    'bad_metadata': (0, 20),
    'no_mcap': (1, None),
    'missing': (1, None),
    'unknown_type': (0, 10),
    'unknown_and_known': (0, 20),
}


def test_bag_repair_on_broken_bags(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bags = broken_bags(tmp_path)
    failures = []
    for name, (status, count) in BAG_REPAIR.items():
        got = repair_main([str(bags[name])])
        out = capsys.readouterr()
        text = out.out + out.err
        if got != status or (status and 'error: cannot repair' not in text):
            failures.append(f'{name}: exit {got}, expected {status}:\n{text}')
            continue
        if status == 0:  # repaired: clean for bag_info, every message readable
            info = info_main([str(bags[name])])
            described = capsys.readouterr().out
            if info != 0 or 'Problem:' in described:
                failures.append(f'{name}: bag_info after repair exits {info}:\n{described}')
            if count is not None and len(read_all(bags[name])) != count:
                failures.append(f'{name}: {len(read_all(bags[name]))} messages, not {count}')
    assert not failures, '\n'.join(failures)


BAG_PLAY = {
    # name: (exit status, what the output must say)
    'zero_bytes_file': (1, 'empty file (0 B)'),
    'wrong_magic_file': (1, 'not an MCAP file (bad magic)'),
    'zero_bytes_in_dir': (1, 'is damaged: played the readable part (0 messages)'),
    'zero_bytes_split': (1, 'played 20 messages'),
    'no_metadata': (0, 'played 20 messages'),
    'no_mcap': (1, 'no .mcap file in this bag directory'),
    'missing': (1, 'no such bag'),
    'truncated': (1, 'is damaged: played the readable part'),
    'bad_metadata': (0, 'played 20 messages'),
    'unknown_type': (1, 'error: nothing to play'),
    'unknown_and_known': (0, 'skipping /widget: type acme_msgs/msg/Widget cannot be imported'),
}


def test_bag_play_on_broken_bags(ros_env: dict[str, str], tmp_path: Path) -> None:
    bags = broken_bags(tmp_path)
    procs = {name: subprocess.Popen([executable('bag_play'), str(bags[name])], env=ros_env,
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for name in BAG_PLAY}
    failures = []
    for name, (status, needle) in BAG_PLAY.items():
        try:
            text, _ = procs[name].communicate(timeout=STARTUP)
        except subprocess.TimeoutExpired:
            procs[name].kill()
            text, _ = procs[name].communicate()
        if procs[name].returncode != status or needle not in text or 'Traceback' in text:
            failures.append(f'{name}: exit {procs[name].returncode}, expected {status} and '
                            f'{needle!r}:\n{text}')
    assert not failures, '\n'.join(failures)
