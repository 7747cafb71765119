"""Faults (issue 7): the recorder killed or out of disk, publishers vanishing mid-run.

SIGINT mid-run and SIGKILL + repair are in test/integration/test_bag_record_play.py; here
SIGTERM, a second SIGINT, SIGKILL right after a split, a full disk (a small tmpfs), a command
source killed mid-run, and the frame source killed and restarted under scan_to_world.
"""

from __future__ import annotations

from collections.abc import Iterator
import math
import os
from pathlib import Path
import re
import signal
import subprocess
import time
from typing import Any

from nav_msgs.msg import Odometry
import numpy as np
from numpy.testing import assert_allclose
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState, LaserScan, PointCloud2
from std_msgs.msg import Float64

from planar_robot import adapters
from planar_robot.bag.metadata import read_metadata
from planar_robot.bag.reader import BagReader
from planar_robot.qos import COMMAND, SENSOR, STATE
from planar_robot.scan import load_scan
from planar_robot.se2 import pose_to_matrix
from planar_robot.testing.fixtures import collect, executable, now_ns, wait_for

STARTUP = 20.0
"""Seconds allowed for a process to start and discover the graph (discovery alone ~2.5 s)."""
S = 1_000_000_000
STORE = get_typestore(Stores.ROS2_JAZZY)
DEEP = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def counter_values(bag: Path, topic: str = '/counter') -> list[float]:
    """The Float64 values on ``topic`` of a bag, read by rosbags (an independent reader)."""
    with AnyReader([bag], default_typestore=STORE) as reader:
        return [reader.deserialize(raw, c.msgtype).data for c, _t, raw in reader.messages()
                if c.topic == topic]


def publish_counter(spin: Any, pub: Any, start: int, count: int) -> int:
    """Publish Float64 start .. start+count-1 at about 1 kHz; return the next value."""
    for i in range(start, start + count):
        pub.publish(Float64(data=float(i)))
        spin(0.001)
    return start + count


def readable_after_repair(output: str) -> int:
    """The message count bag_repair says the repaired bag holds."""
    found = re.search(r'(\d+) messages readable', output)
    assert found, output
    return int(found.group(1))


def run_cli(env: dict[str, str], name: str, *args: str) -> tuple[int, str]:
    done = subprocess.run([executable(name), *args], env=env, capture_output=True, text=True,
                          timeout=STARTUP)
    return done.returncode, done.stdout + done.stderr


# -- the recorder killed -----------------------------------------------------------------------

@pytest.mark.parametrize('signals', [
    pytest.param((signal.SIGTERM,), id='SIGTERM'),
    pytest.param((signal.SIGINT, signal.SIGINT), id='SIGINT-twice', marks=pytest.mark.slow),
])
def test_sigterm_or_a_second_sigint_mid_run_gives_a_complete_bag(
        node: Any, spin: Any, spawn: Any, tmp_path: Path, signals: tuple[int, ...]) -> None:
    bag = tmp_path / 'bag'
    pub = node.create_publisher(Float64, 'counter', DEEP)
    rec = spawn('bag_record', '-o', str(bag), '--topics', 'counter')
    wait_for(lambda: pub.get_subscription_count() > 0, STARTUP, spin=spin)
    n = publish_counter(spin, pub, 0, 300)
    assert pub.wait_for_all_acked()
    for sig in signals:  # an impatient user presses Ctrl-C again while it finishes
        rec.popen.send_signal(sig)
        n = publish_counter(spin, pub, n, 5)
    while rec.exited() is None:  # keep publishing while it finishes
        n = publish_counter(spin, pub, n, 10)
    assert rec.stop() == 0, rec.output
    assert 'Traceback' not in rec.output
    finished = re.search(r'finished: (\d+) messages', rec.output)
    assert finished, rec.output
    values = counter_values(bag)  # rosbags needs the summary and metadata.yaml: complete
    assert 300 <= len(values) <= n
    assert values == list(range(len(values)))  # in order, none lost or doubled
    assert len(values) == int(finished.group(1)) == read_metadata(bag)['message_count']


def sigint_until_exit(proc: Any, first_gap: float) -> None:
    """SIGINT, again ``first_gap`` s later, then every 20 ms until the process exits.

    Launch forwards Ctrl-C ~50 ms after the group got it; the repeats reach every phase of
    the shutdown (before the fix, one in the interpreter's exit killed bag_record: -2).
    """
    proc.popen.send_signal(signal.SIGINT)
    time.sleep(first_gap)  # the stimulus timing, not a wait for a condition
    while proc.popen.poll() is None:  # not reaped until it exits: the pid stays its own
        proc.popen.send_signal(signal.SIGINT)
        time.sleep(0.02)


SECOND_SIGNAL_S = (0.05, 0.1)


def test_a_second_sigint_while_bag_record_finishes(node: Any, spin: Any, spawn: Any,
                                                   tmp_path: Path) -> None:
    pub = node.create_publisher(Float64, 'counter', DEEP)
    for k, delay in enumerate(SECOND_SIGNAL_S):
        bag = tmp_path / f'bag{k}'
        rec = spawn('bag_record', '-o', str(bag), '--topics', 'counter')
        wait_for(lambda: pub.get_subscription_count() > 0, STARTUP, spin=spin)
        n = publish_counter(spin, pub, 0, 100)
        assert pub.wait_for_all_acked()
        sigint_until_exit(rec, delay)
        assert rec.wait(STARTUP) == 0, f'second SIGINT after {delay} s:\n{rec.output}'
        assert 'Traceback' not in rec.output
        assert counter_values(bag) == list(range(n))  # complete: rosbags reads all of it
        wait_for(lambda: pub.get_subscription_count() == 0, STARTUP, spin=spin)


def test_a_second_sigint_while_bag_play_stops(node: Any, spin: Any, spawn: Any,
                                              tmp_path: Path) -> None:
    from rclpy.serialization import serialize_message

    from planar_robot.bag.writer import BagWriter

    with BagWriter(tmp_path / 'bag') as writer:  # 4 s of messages: stopped while playing
        writer.add_topic('/counter', 'std_msgs/msg/Float64', [])
        for i in range(4000):
            writer.write('/counter', S + i * 1_000_000, serialize_message(Float64(data=i)))
    got = collect(node, Float64, 'counter', DEEP)
    for delay in SECOND_SIGNAL_S:
        got.clear()
        play = spawn('bag_play', str(tmp_path / 'bag'), '--wait-for-subscribers', str(STARTUP))
        # Playing: this process's messages (the last one's may still be arriving, and a SIGINT
        # before bag_play's handlers are in is Python's own KeyboardInterrupt: exit -2).
        wait_for(lambda p=play: 'playing /counter' in p.output, STARTUP, spin=spin)
        got.clear()
        wait_for(lambda: len(got) >= 10, STARTUP, spin=spin)
        sigint_until_exit(play, delay)
        assert play.wait(STARTUP) == 0, f'second SIGINT after {delay} s:\n{play.output}'
        assert 'Traceback' not in play.output and '(stopped)' in play.output, play.output


def test_sigkill_right_after_a_split_keeps_the_finished_files(
        node: Any, spin: Any, ros_env: dict[str, str], tmp_path: Path) -> None:
    """Killed while its new file is still empty: the earlier files play, repair keeps them."""
    bag = tmp_path / 'split'
    pub = node.create_publisher(Float64, 'counter', DEEP)
    with open(tmp_path / 'rec.log', 'w') as log:  # not spawn(): SIGKILL is the point here
        rec = subprocess.Popen([executable('bag_record'), '-o', str(bag), '--topics', 'counter',
                                '--max-bag-duration', '0.3'], env=ros_env, stdout=log,
                               stderr=subprocess.STDOUT)
        try:
            wait_for(lambda: pub.get_subscription_count() > 0, STARTUP, spin=spin)
            n = 0
            while not (bag / 'split_1.mcap').exists() and n < 5000:
                n = publish_counter(spin, pub, n, 1)
        finally:
            rec.kill()
            assert rec.wait(STARTUP) == -signal.SIGKILL
    second = bag / 'split_1.mcap'
    assert second.exists(), f'no split after {n} messages'
    size = second.stat().st_size
    finished = read_metadata(bag)['message_count']  # written when the first file closed
    assert finished > 0
    status, output = run_cli(ros_env, 'bag_info', str(bag))
    assert status == 1 and 'Problem:' in output and 'split_1.mcap' in output, output
    assert int(re.search(r'Messages: +(\d+)', output).group(1)) >= finished, output
    status, output = run_cli(ros_env, 'bag_play', str(bag))
    played = re.search(r'played the readable part \((\d+) messages', output)
    assert status == 1 and played and int(played.group(1)) >= finished, output
    assert 'Traceback' not in output
    status, output = run_cli(ros_env, 'bag_repair', str(bag))
    assert status == 0, output
    values = counter_values(bag)
    assert finished <= len(values) <= n
    assert values == list(range(len(values)))  # a prefix of what was published
    assert len(values) == readable_after_repair(output)
    print(f'\nSIGKILL after the split: second file {size} B; {finished} messages in the '
          f'finished file, {len(values)} after repair, of {n} published')


@pytest.mark.slow
def test_sigkill_before_the_first_chunk_leaves_a_repairable_bag(
        node: Any, spin: Any, ros_env: dict[str, str], tmp_path: Path) -> None:
    """Killed within its first chunk interval: an empty file, repaired into an empty bag."""
    bag = tmp_path / 'early'
    pub = node.create_publisher(Float64, 'counter', DEEP)
    with open(tmp_path / 'rec.log', 'w') as log:
        rec = subprocess.Popen([executable('bag_record'), '-o', str(bag), '--topics', 'counter',
                                '--chunk-interval', '5'], env=ros_env, stdout=log,
                               stderr=subprocess.STDOUT)
        try:
            wait_for(lambda: pub.get_subscription_count() > 0, STARTUP, spin=spin)
            publish_counter(spin, pub, 0, 20)
        finally:
            rec.kill()
            assert rec.wait(STARTUP) == -signal.SIGKILL
    size = (bag / 'early_0.mcap').stat().st_size
    status, output = run_cli(ros_env, 'bag_info', str(bag))
    assert status == 1 and 'early_0.mcap' in output and 'Traceback' not in output, output
    status, output = run_cli(ros_env, 'bag_repair', str(bag))
    assert status == 0, output
    values = counter_values(bag)  # rosbags opens it: nothing, or what reached the disk
    assert values == list(range(len(values)))
    assert len(values) == readable_after_repair(output)  # as many as bag_repair found
    assert len(values) == 0 if size == 0 else len(values) <= 20
    print(f'\nSIGKILL within the first chunk: file of {size} B, {len(values)} messages after '
          'repair (20 published)')


# -- the disk full -----------------------------------------------------------------------------

@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """A 2 MiB tmpfs (root only); unmounted afterwards."""
    disk = tmp_path / 'disk'
    disk.mkdir()
    if os.geteuid() != 0:
        pytest.skip('mounting a tmpfs needs root')
    done = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=2m', 'tmpfs', str(disk)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here: {done.stderr.strip()}')
    try:
        yield disk
    finally:
        subprocess.run(['umount', str(disk)], check=False)
        if os.path.ismount(disk):
            subprocess.run(['umount', '-l', str(disk)], check=False)


def scan_with_index(i: int, rng: np.random.Generator) -> LaserScan:
    """An incompressible 2000-beam scan (8 kB) carrying its sequence number in the stamp."""
    ranges = rng.uniform(0.1, 10.0, 2000)
    return adapters.laser_scan(ranges, 'laser', i, -1.5, 0.0015, 0.02, 30.0)


def test_disk_full_gives_a_clear_error_and_a_readable_bag(
        node: Any, spin: Any, spawn: Any, ros_env: dict[str, str], small_disk: Path) -> None:
    bag = small_disk / 'bag'
    pub = node.create_publisher(LaserScan, 'big', DEEP)
    rec = spawn('bag_record', '-o', str(bag), '--topics', 'big', '--compression', 'none',
                '--chunk-interval', '0.1')
    wait_for(lambda: pub.get_subscription_count() > 0, STARTUP, spin=spin)
    rng = np.random.default_rng(5)
    n = 0
    while rec.exited() is None and n < 2000:  # 2 MiB hold about 250 of them
        pub.publish(scan_with_index(n, rng))
        n += 1
        spin(0.002)
    status = rec.wait(STARTUP)
    output = rec.output
    assert status == 1, output
    assert 'error: cannot write bag' in output and 'the disk is full' in output, output
    assert 'Traceback' not in output
    assert not list(bag.glob('*.repairing'))  # a failed repair leaves no partial copy
    # What is on the disk reads as a prefix of what was published, before any repair.
    with BagReader(bag) as reader:
        stamps = [adapters.stamp_to_ns(deserialize_message(m.data, LaserScan).header.stamp)
                  for m in reader.messages()]
        assert reader.problems
    assert 0 < len(stamps) < n and stamps == list(range(len(stamps)))
    status, info = run_cli(ros_env, 'bag_info', str(bag))
    assert status == 1 and 'Problem:' in info, info
    # Free space (a bigger disk), repair as the error said: a bag rosbags reads.
    subprocess.run(['mount', '-o', 'remount,size=16m', str(small_disk)], check=True)
    status, repaired = run_cli(ros_env, 'bag_repair', str(bag))
    assert status == 0, repaired
    with AnyReader([bag], default_typestore=STORE) as reader:
        got = [reader.deserialize(raw, c.msgtype).header.stamp.nanosec
               for c, _t, raw in reader.messages()]
    assert got[:len(stamps)] == stamps and got == list(range(len(got)))
    print(f'\ndisk full (2 MiB tmpfs): {n} scans of 8 kB published, {len(stamps)} readable '
          f'as written, {len(got)} after bag_repair; recorder said:\n{output}')


# -- publishers vanishing ----------------------------------------------------------------------

def test_a_killed_command_source_stops_the_robot_after_cmd_timeout(
        node: Any, spin: Any, spawn: Any, tmp_path: Path) -> None:
    timeout, lead, period = 0.5, 0.2, 0.05
    actions = tmp_path / 'straight.yaml'
    actions.write_text('actions: [[0.2, 0.2, 30.0]]\n')
    odoms = collect(node, Odometry, 'odom', STATE)
    commands = collect(node, JointState, 'wheel_cmd', COMMAND)  # what the driver sent
    sim = spawn('diffdrive_sim', '--ros-args', '-p', f'cmd_timeout:={timeout}')
    driver = spawn('drive_script', '--ros-args', '-p', f'actions_file:={actions}',
                   '-p', f'lead_time:={lead}', '-p', f'stream_rate:={1 / period}',
                   '-p', 'min_subscribers:=2')
    wait_for(lambda: odoms and odoms[-1].twist.twist.linear.x != 0.0, STARTUP, spin=spin)
    wait_for(lambda: len(odoms) > 25, 5.0, spin=spin)  # half a second of driving
    killed = now_ns(node)
    driver.stop(signal.SIGKILL)
    wait_for(lambda: odoms[-1].twist.twist.linear.x == 0.0, 5.0, spin=spin)
    spin(0.1)  # the last commands in flight
    last_cmd = max(adapters.stamp_to_ns(m.header.stamp) for m in commands)
    moving = [m for m in odoms if m.twist.twist.linear.x != 0.0]
    first_still = odoms[odoms.index(moving[-1]) + 1]
    last_moving, stopped = (adapters.stamp_to_ns(m.header.stamp) for m in (moving[-1],
                                                                          first_still))
    # The driver stamps ahead by at most lead; the robot holds its last command for exactly
    # cmd_timeout (the simulator may have missed the very last one in flight: one period).
    assert last_cmd <= killed + (lead + 0.02) * S, (last_cmd - killed) / S
    assert last_moving < last_cmd + timeout * S, (last_moving - last_cmd) / S
    assert stopped >= last_cmd + (timeout - period) * S, (stopped - last_cmd) / S
    n = len(odoms)
    wait_for(lambda: len(odoms) > n + 50, 5.0, spin=spin)  # a second later: still still
    after = np.array([adapters.odometry_to_pose(m)[1] for m in odoms[odoms.index(first_still):]])
    assert np.all(after == after[0])
    assert all(m.twist.twist.linear.x == 0.0 for m in odoms[odoms.index(first_still):])
    assert sim.exited() is None
    print(f'\ncommand source SIGKILLed: its last command was stamped '
          f'{(last_cmd - killed) / S:.3f} s after the kill, the robot stopped between '
          f'{(last_moving - killed) / S:.3f} and {(stopped - killed) / S:.3f} s after it '
          f'(cmd_timeout {timeout} s, lead_time {lead} s)')


LAB_ROBOT = (5.0, -7.0, -math.pi / 4)
LAB_MOUNT = (0.2, 0.0, math.pi)


@pytest.mark.slow
def test_scan_to_world_recovers_when_the_frames_come_back(
        node: Any, spin: Any, spawn: Any) -> None:
    clouds = collect(node, PointCloud2, 'cloud', SENSOR)
    pose = f'initial_pose:={list(LAB_ROBOT)}'
    sim = spawn('diffdrive_sim', '--ros-args', '-p', pose)
    spawn('scan_replayer')
    world = spawn('scan_to_world', '--ros-args', '-p', 'wait_timeout:=0.3')
    wait_for(lambda: len(clouds) >= 3, STARTUP, spin=spin)
    mark = len(world.output)
    sim.stop(signal.SIGKILL)
    killed = now_ns(node)
    wait_for(lambda: 'after the last sample' in world.output[mark:], STARTUP, spin=spin)
    assert 'dropped the scan' in world.output[mark:], world.output
    late = [m for m in clouds if adapters.stamp_to_ns(m.header.stamp) > killed]
    assert not late  # nothing projected past the last frame
    restarted = now_ns(node)
    spawn('diffdrive_sim', '--ros-args', '-p', pose)
    wait_for(lambda: sum(adapters.stamp_to_ns(m.header.stamp) > restarted for m in clouds) >= 3,
             STARTUP, spin=spin)
    recovered = min(adapters.stamp_to_ns(m.header.stamp) for m in clouds
                    if adapters.stamp_to_ns(m.header.stamp) > restarted)
    ranges = load_scan(Path(__file__).resolve().parents[2] / 'data' / 'laserscan.dat')[0]
    angles = np.linspace(-math.pi / 2, math.pi / 2, ranges.size)
    p = np.stack([ranges * np.cos(angles), ranges * np.sin(angles), np.ones(ranges.size)])
    expected = (pose_to_matrix(*LAB_ROBOT) @ pose_to_matrix(*LAB_MOUNT) @ p)[:2].T
    cloud = adapters.point_cloud_array(clouds[-1])
    assert_allclose(np.stack([cloud['x'], cloud['y']], axis=-1), expected, rtol=0, atol=1e-5)
    assert world.exited() is None and 'Traceback' not in world.output
    print(f'\nframes back: first cloud stamped {(recovered - restarted) / S:.2f} s after the '
          'frame source was restarted (process start and discovery included)')
