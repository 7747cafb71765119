"""sim_clock over real DDS: the paced /clock, pause, its end, keep-up gates, a sim on it."""

from __future__ import annotations

from typing import Any

from nav_msgs.msg import Odometry
import numpy as np
from numpy.testing import assert_allclose
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_srvs.srv import SetBool

from planar_robot import adapters
from planar_robot.qos import COMMAND, STATE
from planar_robot.testing.fixtures import collect, wait_for
from planar_robot.testing.reference import lab_pose_at

S = 1_000_000_000
MS = 1_000_000
STARTUP = 15.0
DEEP = QoSProfile(depth=10_000, reliability=ReliabilityPolicy.RELIABLE)


def clock_ns(msgs: list[Clock]) -> np.ndarray:
    return np.array([adapters.stamp_to_ns(m.clock) for m in msgs], dtype=np.int64)


def set_paused(node: Any, spin: Any, paused: bool) -> str:
    """Call ``sim_clock/set_paused``; its message."""
    client = node.create_client(SetBool, 'sim_clock/set_paused')
    assert client.wait_for_service(timeout_sec=STARTUP)
    future = client.call_async(SetBool.Request(data=paused))
    wait_for(future.done, STARTUP, spin=spin)
    assert future.result().success
    return future.result().message


def test_clock_runs_on_its_step_grid_to_its_end_and_exits_0(spawn: Any, node: Any,
                                                            spin: Any) -> None:
    clocks = collect(node, Clock, '/clock', COMMAND)  # reliable, deep: every time
    proc = spawn('sim_clock', '--ros-args', '-p', 'real_time_factor:=20.0', '-p', 'step:=0.004',
                 '-p', 'start:=3.0', '-p', 'duration:=4.0', '-p', 'paused:=true')
    wait_for(lambda: clocks, STARTUP, spin=spin)  # matched (a paused clock republishes)
    set_paused(node, spin, False)
    wait_for(lambda: proc.exited() is not None, STARTUP, spin=spin)
    assert proc.exited() == 0
    spin(0.2)
    t = clock_ns(clocks)
    assert len(t) > 10
    assert np.all(np.diff(t) >= 0) and t[-1] == 7 * S
    assert np.all((t - 3 * S) % (4 * MS) == 0)  # every time on the 4 ms grid from the start
    assert 'reached the end, 7 s' in proc.output


def test_paused_clock_holds_its_time_until_resumed(spawn: Any, node: Any, spin: Any) -> None:
    clocks = collect(node, Clock, '/clock', COMMAND)  # reliable, deep: every time
    proc = spawn('sim_clock', '--ros-args', '-p', 'paused:=true', '-p', 'start:=2.5',
                 '-p', 'real_time_factor:=10.0')
    wait_for(lambda: len(clocks) >= 5, STARTUP, spin=spin)  # republished while paused
    assert set(clock_ns(clocks).tolist()) == {2_500_000_000}
    assert 'running at 2.500000000 s' in set_paused(node, spin, False)
    wait_for(lambda: clock_ns(clocks)[-1] > 3 * S, STARTUP, spin=spin)
    assert np.all(np.diff(clock_ns(clocks)) >= 0)
    assert 'EventsExecutor' not in proc.output  # spun on its own choice, no fallback


def test_keep_up_gate_holds_the_clock_at_the_newest_stamp_plus_lead(
        spawn: Any, node: Any, spin: Any) -> None:
    """keep_up_with odom:0.05: never more than 50 ms past the newest odom stamp published."""
    clocks = collect(node, Clock, '/clock', COMMAND)  # reliable, deep: every time
    odom = node.create_publisher(Odometry, 'odom', STATE)
    spawn('sim_clock', '--ros-args', '-p', 'real_time_factor:=0.0', '-p', 'paused:=true',
          '-p', "keep_up_with:=['odom:0.05']")

    def publish(stamp_ns: int) -> None:
        msg = Odometry()
        msg.header = adapters.header('odom', stamp_ns)
        odom.publish(msg)

    # Paused until the gate has subscribed (a gate acts once its topic is discovered).
    wait_for(lambda: odom.get_subscription_count() > 0, STARTUP, spin=spin)
    publish(1 * S)
    spin(0.5)  # ... and has it (a gate ahead of its topic acts from its first message)
    set_paused(node, spin, False)
    wait_for(lambda: clock_ns(clocks)[-1] == 1_050_000_000, STARTUP, spin=spin)
    n = len(clocks)
    wait_for(lambda: len(clocks) >= n + 3, STARTUP, spin=spin)  # held: the same time again
    assert clock_ns(clocks)[-1] == 1_050_000_000
    publish(2 * S)
    wait_for(lambda: clock_ns(clocks)[-1] == 2_050_000_000, STARTUP, spin=spin)
    assert clock_ns(clocks).max() == 2_050_000_000
    node.destroy_publisher(odom)  # no publisher: no gate, as fast as it goes
    wait_for(lambda: clock_ns(clocks)[-1] > 3 * S, STARTUP, spin=spin)


def test_a_silent_gate_is_passed_over_while_an_advancing_one_keeps_holding(
        spawn: Any, node: Any, spin: Any) -> None:
    """gate_timeout: a /cloud that never speaks stops holding; a slow /odom still holds."""
    clocks = collect(node, Clock, '/clock', COMMAND)  # reliable, deep: every time
    odom = node.create_publisher(Odometry, 'odom', STATE)
    cloud = node.create_publisher(Odometry, 'cloud', STATE)  # publishers, never a message
    proc = spawn('sim_clock', '--ros-args', '-p', 'real_time_factor:=10.0', '-p', 'paused:=true',
                 '-p', 'gate_timeout:=1.0', '-p', "keep_up_with:=['odom:0.05', 'cloud:0.1']")

    def publish(stamp_ns: int) -> None:
        msg = Odometry()
        msg.header = adapters.header('odom', stamp_ns)
        odom.publish(msg)

    wait_for(lambda: odom.get_subscription_count() > 0 and cloud.get_subscription_count() > 0,
             STARTUP, spin=spin)
    publish(1 * S)
    spin(0.5)
    set_paused(node, spin, False)
    wait_for(lambda: clock_ns(clocks)[-1] == 100 * MS, STARTUP, spin=spin)  # cloud holds it
    # odom advances 10 ms of stamp every 0.2 s of wall time: 20x slower than the factor.
    stamp = 1 * S
    for _ in range(20):
        stamp += 10 * MS
        publish(stamp)
        spin(0.2)
    wait_for(lambda: clock_ns(clocks)[-1] == stamp + 50 * MS, STARTUP, spin=spin)
    spin(0.3)
    assert clock_ns(clocks).max() == stamp + 50 * MS  # never ahead of odom's gate
    assert ('/cloud held the clock at 0.100 s for 1 s of wall time with no new message '
            '(newest stamp: none yet)') in proc.output
    assert '/odom held' not in proc.output


@pytest.mark.parametrize('spec', ['odom:fast', ' :1'])
def test_a_bad_gate_exits_2_naming_it(spawn: Any, spec: str) -> None:
    proc = spawn('sim_clock', '--ros-args', '-p', f'keep_up_with:=[{spec!r}]')
    assert proc.wait(STARTUP) == 2
    assert "parameter 'keep_up_with'" in proc.output


def test_diffdrive_sim_on_a_fast_clock_samples_every_grid_stamp_exactly(
        spawn: Any, node: Any, spin: Any) -> None:
    """At 50x with 30 ms clock steps (1.5 odom periods per message): every 20 ms, exact."""
    from geometry_msgs.msg import TwistStamped

    odoms = collect(node, Odometry, 'odom', DEEP)  # 2500 a second: a deep reader queue
    spawn('diffdrive_sim', '--ros-args', '-p', 'use_sim_time:=true', '-p', 'cmd_timeout:=0.0',
          '-p', 'look_ahead:=60.0', '-p', 'initial_pose:=[1.0, -2.0, 0.5]')
    cmd = node.create_publisher(TwistStamped, 'cmd_vel', COMMAND)
    wait_for(lambda: cmd.get_subscription_count() > 0, STARTUP, spin=spin)
    msg = TwistStamped()
    msg.header = adapters.header('base_link', 2 * S)
    msg.twist.linear.x, msg.twist.angular.z = 0.5, 0.4
    cmd.publish(msg)
    spin(0.5)
    spawn('sim_clock', '--ros-args', '-p', 'real_time_factor:=50.0', '-p', 'step:=0.03',
          '-p', 'duration:=6.0', '-p', "keep_up_with:=['odom:0.1']", '-p', 'paused:=true')
    # Resumed once the sim listens to /clock and the clock's gate to odom (test node + gate).
    wait_for(lambda: node.count_subscribers('/clock') >= 1 and node.count_subscribers('odom') >= 2,
             STARTUP, spin=spin)
    set_paused(node, spin, False)
    wait_for(lambda: odoms and adapters.stamp_to_ns(odoms[-1].header.stamp) >= 6 * S - 20 * MS,
             STARTUP, spin=spin)
    stamps = np.array([adapters.stamp_to_ns(m.header.stamp) for m in odoms])
    poses = np.array([adapters.odometry_to_pose(m)[1] for m in odoms])
    # (2 s is both a grid stamp and the command's: one sample there)
    assert np.all(np.diff(stamps) == 20 * MS) and stamps[0] == 20 * MS
    v_l, v_r = 0.5 - 0.4 * 0.25, 0.5 + 0.4 * 0.25
    moving = stamps >= 2 * S
    expected = lab_pose_at((1.0, -2.0, 0.5), [[v_l, v_r, 100.0]], 0.5,
                           (stamps[moving] - 2 * S) / S)
    assert_allclose(poses[moving], expected, rtol=0, atol=1e-9)
    assert_allclose(poses[~moving], np.tile([1.0, -2.0, 0.5], (int((~moving).sum()), 1)),
                    rtol=0, atol=0)
