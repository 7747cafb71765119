"""drive_script + diffdrive_sim over real DDS: the lab's actions driven live, exactly."""

from __future__ import annotations

import math
from pathlib import Path
import re
import subprocess
import time
from typing import Any

from nav_msgs.msg import Odometry
import numpy as np
from numpy.testing import assert_allclose
import pytest
from sensor_msgs.msg import JointState

from planar_robot import adapters, kinematics
from planar_robot.actions import speed_up, write_actions
from planar_robot.nodes.drive_script import load_actions
from planar_robot.qos import COMMAND, STATE
from planar_robot.se2 import wrap_angle
from planar_robot.testing.fixtures import collect, executable, wait_for
from planar_robot.testing.reference import lab_pose_at

ROOT = Path(__file__).resolve().parents[2]
STARTUP = 15.0
"""Seconds allowed for processes to start and discover each other (discovery: up to 2.5 s)."""
LAB_START = (0.0, 0.0, math.pi / 4)
L = 0.5
EXACT = 1e-9
"""m and rad, against the lab's R form (testing.reference); exact integration gives ~1e-12."""
LAB_FINAL = (0.30233557, 0.11617531, -2.53141653)
"""The lab's final pose, to the 8 decimals printed (checked against the core below)."""
S = 1_000_000_000


def t0_of(output: str) -> int:
    match = re.search(r't0_ns=(\d+)', output)
    assert match, f'drive_script logged no t0_ns:\n{output}'
    return int(match.group(1))


def run_to_exit(env: dict[str, str], *ros_args: str) -> tuple[int, str]:
    """Run drive_script to its end; (exit status, stdout + stderr).

    (Not ``spawn``: its teardown reads a closed log for a process that exited non-zero.)
    """
    done = subprocess.run([executable('drive_script'), '--ros-args', *ros_args], env=env,
                          capture_output=True, text=True, timeout=STARTUP)
    return done.returncode, done.stdout + done.stderr


def sim_args(radius: float, *extra: str) -> list[str]:
    return ['--ros-args', '-p', f'initial_pose:=[{LAB_START[0]}, {LAB_START[1]}, '
            f'{LAB_START[2]!r}]', '-p', f'wheel_separation:={L}', '-p',
            f'wheel_radius:={radius}', *extra]


def test_lab_actions_file_is_the_lab_and_ends_at_its_final_pose() -> None:
    actions = load_actions(ROOT / 'config' / 'lab_actions.yaml')
    assert actions.shape == (7, 3)
    final = kinematics.simulate(LAB_START, actions, L).poses[-1]
    assert_allclose(final, LAB_FINAL, atol=5e-9)


def test_1_every_odom_pose_is_the_closed_form_pose_at_its_stamp(
        spawn: Any, node: Any, spin: Any) -> None:
    """The whole 16 s lab run; the sim's radius (0.1 m) is read by drive_script from it."""
    actions = load_actions(ROOT / 'config' / 'lab_actions.yaml')
    radius = 0.1
    odoms = collect(node, Odometry, 'odom', STATE)
    commands = collect(node, JointState, 'wheel_cmd', COMMAND)
    spawn('diffdrive_sim', *sim_args(radius))
    wait_for(lambda: odoms, STARTUP, spin=spin)
    script = spawn('drive_script', '--ros-args', '-p', 'wheel_radius_from:=diffdrive_sim',
                   '-p', 'min_subscribers:=2', '-p', 'start_delay:=0.5')
    total = float(actions[:, 2].sum())
    wait_for(lambda: script.popen.poll() is not None, STARTUP + total + 10.0, spin=spin)
    assert script.popen.returncode == 0, script.output
    t0 = t0_of(script.output)
    end = t0 + round(total * S)
    # Odometry until well after the end (the zero command then holds the robot).
    wait_for(lambda: adapters.stamp_to_ns(odoms[-1].header.stamp) > end + S // 2, 5.0,
             spin=spin)

    stamps = np.array([adapters.stamp_to_ns(m.header.stamp) for m in odoms])
    poses = np.array([adapters.odometry_to_pose(m)[1] for m in odoms])
    expected = lab_pose_at(LAB_START, actions, L, (stamps - t0) / S)
    assert np.abs(poses[:, :2] - expected[:, :2]).max() < EXACT
    assert np.abs(wrap_angle(poses[:, 2] - expected[:, 2])).max() < EXACT
    # (Plumbing: the package's own closed form agrees.)
    assert_allclose(poses[-1], kinematics.simulate(LAB_START, actions, L).poses[-1],
                    atol=EXACT)
    # ... through the whole sequence, from before t0 to after the end, at ~50 Hz (a loaded
    # 2-core machine delays the sim's timer by 0.1 s now and then: allow gaps up to 0.5 s).
    during = stamps[(stamps >= t0) & (stamps <= end)]
    assert stamps[0] < t0 and stamps[-1] > end
    assert np.diff(stamps).max() < S // 2
    assert during.size > 0.8 * 50 * total
    assert_allclose(poses[-1], LAB_FINAL, atol=5e-9)
    # The twist is the active action's (v, w) in base_link, away from the boundaries.
    bounds = t0 + np.round(np.concatenate([[0], np.cumsum(actions[:, 2])]) * S).astype(int)
    for (vl, vr, _), start, stop in zip(actions, bounds[:-1], bounds[1:]):
        inside = [m for m, s in zip(odoms, stamps) if start + S // 10 < s < stop - S // 10]
        assert inside
        v, w = kinematics.wheels_to_body(vl, vr, L)
        for m in inside:
            assert m.twist.twist.linear.x == pytest.approx(float(v), abs=1e-12)
            assert m.twist.twist.angular.z == pytest.approx(float(w), abs=1e-12)
    assert {m.header.frame_id for m in odoms} == {'odom'}
    assert {m.child_frame_id for m in odoms} == {'base_link'}

    # The commands: first stamped t0, one exactly at each boundary, rad/s with the sim's r.
    cmd_stamps = [adapters.stamp_to_ns(m.header.stamp) for m in commands]
    assert cmd_stamps[0] == t0
    assert cmd_stamps == sorted(cmd_stamps)
    assert set(bounds.tolist()) <= set(cmd_stamps)
    assert np.diff(cmd_stamps).max() <= S // 20
    first = adapters.joint_velocities(commands[0], ['left_wheel_joint', 'right_wheel_joint'])
    assert_allclose(first, actions[0, :2] / radius, rtol=1e-15)
    last = adapters.joint_velocities(commands[-1], ['left_wheel_joint', 'right_wheel_joint'])
    assert cmd_stamps[-1] == end and np.all(last == 0.0)
    assert f'wheel_radius {radius!r} m from diffdrive_sim' in script.output


@pytest.mark.realtime  # counts the 200 Hz odometry in a wall-clock window
def test_short_actions_file_with_a_fractional_duration(spawn: Any, node: Any, spin: Any,
                                                       tmp_path: Path) -> None:
    """Another file, non-grid durations (0.37 s), streamed at 13 Hz: still exact."""
    actions = np.array([[0.3, 0.1, 0.37], [0.0, 0.0, 0.0], [-0.2, 0.25, 1.0]])
    path = tmp_path / 'actions.yaml'
    path.write_text('actions:\n' + ''.join(f'  - [{a}, {b}, {c}]\n' for a, b, c in actions))
    odoms = collect(node, Odometry, 'odom', STATE)
    spawn('diffdrive_sim', *sim_args(0.05, '-p', 'publish_rate:=200.0'))
    wait_for(lambda: odoms, STARTUP, spin=spin)
    script = spawn('drive_script', '--ros-args', '-p', f'actions_file:={path}',
                   '-p', 'stream_rate:=13.0', '-p', 'wheel_radius:=0.05')
    wait_for(lambda: script.popen.poll() is not None, STARTUP + 10.0, spin=spin)
    assert script.popen.returncode == 0, script.output
    t0 = t0_of(script.output)
    end = t0 + round(1.37 * S)
    wait_for(lambda: adapters.stamp_to_ns(odoms[-1].header.stamp) > end + S // 10, 5.0,
             spin=spin)
    stamps = np.array([adapters.stamp_to_ns(m.header.stamp) for m in odoms])
    poses = np.array([adapters.odometry_to_pose(m)[1] for m in odoms])
    expected = lab_pose_at(LAB_START, actions, L, (stamps - t0) / S)
    assert np.abs(poses[:, :2] - expected[:, :2]).max() < EXACT
    assert np.abs(wrap_angle(poses[:, 2] - expected[:, 2])).max() < EXACT
    assert ((stamps > t0) & (stamps < end)).sum() > 0.8 * 200 * 1.37


SPEEDUP = 4.0
"""The lab's actions this much faster (the same arcs: the same final pose, in 4 s)."""


def fast_lab_actions(tmp_path: Path) -> tuple[Path, float]:
    """The lab's actions sped up ``SPEEDUP`` times, written for drive_script; (path, duration)."""
    actions = speed_up(load_actions(ROOT / 'config' / 'lab_actions.yaml'), SPEEDUP)
    return write_actions(tmp_path / 'fast.yaml', actions), float(actions[:, 2].sum())


def final_pose(script: Any, odoms: list[Any], duration: float, spin: Any) -> np.ndarray:
    """The odometry pose well after the end of ``script``'s drive (it has exited 0)."""
    assert script.popen.returncode == 0, script.output
    end = t0_of(script.output) + round(duration * S)
    wait_for(lambda: adapters.stamp_to_ns(odoms[-1].header.stamp) > end + S // 2, 5.0,
             spin=spin)
    return adapters.odometry_to_pose(odoms[-1])[1]


@pytest.mark.parametrize('run', range(3))
def test_a_listener_up_before_drive_script_changes_nothing(
        spawn: Any, node: Any, spin: Any, tmp_path: Path, run: int) -> None:
    """The simulator, then a ``wheel_cmd`` listener, then drive_script: the lab's pose.

    The listener (this test's node) is discovered by drive_script as soon as the simulator;
    drive_script must start on the simulator's subscription, not on the listener's.
    """
    path, duration = fast_lab_actions(tmp_path)
    odoms = collect(node, Odometry, 'odom', STATE)
    spawn('diffdrive_sim', *sim_args(0.05))
    wait_for(lambda: odoms, STARTUP, spin=spin)
    collect(node, JointState, 'wheel_cmd', COMMAND)
    script = spawn('drive_script', '--ros-args', '-p', f'actions_file:={path}')
    wait_for(lambda: script.popen.poll() is not None, STARTUP + duration, spin=spin)
    assert_allclose(final_pose(script, odoms, duration, spin), LAB_FINAL, atol=5e-9)
    assert 'ready: /diffdrive_sim subscribes to /wheel_cmd and publishes /odom' in script.output


def test_drive_script_waits_for_the_simulator_not_for_a_listener(
        spawn: Any, node: Any, spin: Any, tmp_path: Path) -> None:
    """A listener first, drive_script, and only then the simulator: still the lab's pose.

    The first command is stamped 1 s after ready (``start_delay``), sent 0.9 s ahead: a
    simulator that discovers drive_script before it spins applies what waits for it in time.
    """
    path, duration = fast_lab_actions(tmp_path)
    commands = collect(node, JointState, 'wheel_cmd', COMMAND)
    script = spawn('drive_script', '--ros-args', '-p', f'actions_file:={path}',
                   '-p', 'start_delay:=1.0', '-p', 'lead_time:=0.9')
    wait_for(lambda: node.count_publishers('/wheel_cmd') == 1, STARTUP, spin=spin)
    odoms = collect(node, Odometry, 'odom', STATE)
    spawn('diffdrive_sim', *sim_args(0.05))
    wait_for(lambda: script.popen.poll() is not None, STARTUP + duration, spin=spin)
    assert_allclose(final_pose(script, odoms, duration, spin), LAB_FINAL, atol=5e-9)
    assert ('waiting for the simulator (a /wheel_cmd subscriber that publishes /odom), '
            '1 /wheel_cmd subscriber(s)') in script.output
    assert adapters.stamp_to_ns(commands[0].header.stamp) == t0_of(script.output)
    assert 'ready: /diffdrive_sim subscribes to /wheel_cmd and publishes /odom' in script.output


def test_a_named_target_node_is_waited_for(spawn: Any, node: Any, spin: Any,
                                           tmp_path: Path) -> None:
    """``target_node`` relative to drive_script's namespace; a simulator that publishes no odom."""
    path, duration = fast_lab_actions(tmp_path)
    odoms = collect(node, Odometry, '/robot1/odometry', STATE)
    spawn('diffdrive_sim', *sim_args(0.05), namespace='/robot1', node_name='base',
          remaps={'odom': 'odometry'})
    wait_for(lambda: odoms, STARTUP, spin=spin)
    script = spawn('drive_script', '--ros-args', '-p', f'actions_file:={path}',
                   '-p', 'target_node:=base', namespace='/robot1')
    wait_for(lambda: script.popen.poll() is not None, STARTUP + duration, spin=spin)
    assert_allclose(final_pose(script, odoms, duration, spin), LAB_FINAL, atol=5e-9)
    assert ('ready: /robot1/base subscribes to /robot1/wheel_cmd (1 subscriber(s) matched)'
            in script.output)


def test_without_its_simulator_it_gives_up_naming_what_it_waited_for(
        ros_env: dict[str, str], node: Any) -> None:
    """A listener is not the simulator: status 1 after ``ready_timeout``, the listener named."""
    collect(node, JointState, 'wheel_cmd', COMMAND)
    status, output = run_to_exit(ros_env, '-p', 'ready_timeout:=2.0')
    assert status == 1, output
    assert ('gave up after 2 s waiting for the simulator (a /wheel_cmd subscriber that '
            'publishes /odom): 1 wheel_cmd subscriber(s) of 1 matched, subscribed: '
            f'{node.get_fully_qualified_name()}') in output


def test_target_any_starts_on_any_subscriber(ros_env: dict[str, str], node: Any,
                                             tmp_path: Path) -> None:
    """``target_node:='*'`` (YAML-quoted: a bare * is not YAML): a listener is enough."""
    path = tmp_path / 'short.yaml'
    path.write_text('actions: [[0.1, 0.1, 0.2]]\n')
    collect(node, JointState, 'wheel_cmd', COMMAND)
    status, output = run_to_exit(ros_env, '-p', f'actions_file:={path}',
                                 '-p', "target_node:='*'")
    assert status == 0, output
    assert 'waiting for any subscriber, 1 /wheel_cmd subscriber(s)' in output
    assert 'ready: 1 /wheel_cmd subscriber(s); t0_ns=' in output


@pytest.mark.parametrize(('content', 'needle'), [
    (None, 'cannot read actions'),
    ('speed: 3\n', "no 'actions' list"),
    ('actions: [[0.1, 0.2, -1.0]]\n', 'action row 0 is invalid'),
    ('actions: [[0.1, .nan, 1.0]]\n', 'action row 0 is invalid'),
    ('actions: [[0.1, 0.2]]\n', 'rows of (v_left, v_right, duration)'),
    ('actions: [oops\n', 'cannot read actions'),
])
def test_bad_actions_file_exits_2_naming_it(ros_env: dict[str, str], tmp_path: Path,
                                            content: str | None, needle: str) -> None:
    path = tmp_path / 'bad.yaml'
    if content is not None:
        path.write_text(content)
    status, output = run_to_exit(ros_env, '-p', f'actions_file:={path}')
    assert status == 2, output
    assert "error: parameter 'actions_file'" in output
    assert str(path) in output and needle in output


def test_no_subscriber_gives_up_with_status_1(ros_env: dict[str, str]) -> None:
    status, output = run_to_exit(ros_env, '-p', 'ready_timeout:=1.0')
    assert status == 1, output
    assert '0 wheel_cmd subscriber(s) of 1' in output


@pytest.mark.parametrize(('param', 'value'), [('stream_rate', '0.0'),
                                              ('target_node', 'not/a//name')])
def test_bad_parameter_exits_2_naming_it(ros_env: dict[str, str], param: str,
                                         value: str) -> None:
    status, output = run_to_exit(ros_env, '-p', f'{param}:={value}')
    assert status == 2, output
    assert f"error: parameter '{param}'" in output


def test_drivers_given_one_start_at_start_on_one_stamp(spawn: Any, node: Any, spin: Any,
                                                       tmp_path: Path) -> None:
    """Two drivers started one after the other (as launch starts robots): one first stamp."""
    path = tmp_path / 'actions.yaml'
    path.write_text('actions: [[0.2, 0.1, 0.3]]\n')
    start_at = math.ceil(time.time()) + 2 * STARTUP / 3  # a whole second: exact in ns
    commands = {ns: collect(node, JointState, f'{ns}/wheel_cmd', COMMAND)
                for ns in ('/robot1', '/robot2')}
    drivers = []
    for ns in commands:
        drivers.append(spawn('drive_script', namespace=ns, params={
            'actions_file': str(path), 'start_at': float(start_at), 'target_node': '*'}))
        wait_for(lambda d=drivers[-1]: 'waiting for' in d.output, STARTUP, spin=spin)
    wait_for(lambda: all(d.popen.poll() is not None for d in drivers), 2 * STARTUP, spin=spin)
    assert [d.popen.returncode for d in drivers] == [0, 0], [d.output for d in drivers]
    assert [t0_of(d.output) for d in drivers] == [int(start_at) * S] * 2
    firsts = [adapters.stamp_to_ns(c[0].header.stamp) for c in commands.values()]
    assert firsts == [int(start_at) * S] * 2
    assert all('start_at' not in d.output for d in drivers)  # no warning


def test_a_start_at_already_past_starts_start_delay_from_ready(ros_env: dict[str, str],
                                                                node: Any,
                                                                tmp_path: Path) -> None:
    path = tmp_path / 'actions.yaml'
    path.write_text('actions: [[0.2, 0.1, 0.2]]\n')
    collect(node, JointState, 'wheel_cmd', COMMAND)  # the subscriber it waits for
    before = time.time_ns()
    status, output = run_to_exit(ros_env, '-p', "target_node:='*'", '-p', 'start_at:=1.0',
                                 '-p', 'start_delay:=0.25',
                                 '-p', f'actions_file:={path}')
    assert status == 0, output
    assert 'start_at 1.0 s is less than lead_time ahead of now' in output, output
    assert t0_of(output) > before + S // 4
