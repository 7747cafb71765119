"""scan_replayer as a process over real DDS: scans, the latched mount, bad files."""

from __future__ import annotations

import math
from pathlib import Path
import subprocess
from typing import Any

import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest
from sensor_msgs.msg import LaserScan

from planar_robot import adapters
from planar_robot.qos import SENSOR
from planar_robot.scan import load_scan
from planar_robot.testing.fixtures import collect, collect_links, executable, wait_for

ROOT = Path(__file__).resolve().parents[2]
STARTUP = 15.0
"""Seconds allowed for a process to start and be discovered (discovery alone can take 2.5)."""


def run_to_exit(env: dict[str, str], *ros_args: str) -> tuple[int, str]:
    """Run scan_replayer expecting it to refuse to start; (exit status, stdout + stderr)."""
    done = subprocess.run([executable('scan_replayer'), '--ros-args', *ros_args], env=env,
                          capture_output=True, text=True, timeout=STARTUP)
    return done.returncode, done.stdout + done.stderr


@pytest.mark.realtime  # the 20 Hz is measured in wall-clock stamps
def test_scans_of_the_installed_file_at_the_rate(spawn: Any, node: Any, spin: Any) -> None:
    scans = collect(node, LaserScan, 'scan', SENSOR)
    proc = spawn('scan_replayer', '--ros-args', '-p', 'publish_rate:=20.0')
    wait_for(lambda: len(scans) >= 6, STARTUP, spin=spin)
    expected = load_scan(ROOT / 'data' / 'laserscan.dat')[0]
    for msg in scans:
        assert msg.header.frame_id == 'laser'
        assert_array_equal(np.asarray(msg.ranges), expected.astype(np.float32))
        assert msg.angle_min == pytest.approx(-math.pi / 2, abs=1e-7)
        assert msg.angle_max == pytest.approx(math.pi / 2, abs=1e-6)
        assert msg.angle_increment == pytest.approx(math.pi / 360, rel=1e-7)
        assert (msg.range_min, msg.range_max) == (pytest.approx(0.02), 30.0)
        assert msg.scan_time == pytest.approx(0.1) and msg.time_increment == 0.0
        assert len(msg.intensities) == 0
    stamps = np.array([adapters.stamp_to_ns(m.header.stamp) for m in scans]) / 1e9
    assert np.all(np.diff(stamps) > 0)
    # 20 Hz: the median gap is 50 ms (a loaded machine may stretch single gaps).
    assert np.median(np.diff(stamps)) == pytest.approx(0.05, abs=0.01)
    assert proc.popen.poll() is None


def test_mount_is_latched_for_late_subscribers(spawn: Any, node: Any, spin: Any) -> None:
    scans = collect(node, LaserScan, 'scan', SENSOR)
    spawn('scan_replayer', '--ros-args', '-p', 'mount:=[0.25, -0.1, 3.0]',
          '-p', 'base_frame:=chassis', '-p', 'frame_id:=lidar')
    wait_for(lambda: scans, STARTUP, spin=spin)  # running: the mount went out long ago
    assert scans[0].header.frame_id == 'lidar'
    frames = collect_links(node, static=True)  # a late joiner of /tf_static
    wait_for(lambda: frames, STARTUP, spin=spin)
    parent, child, _, pose = adapters.transform_to_pose(frames[0])
    assert (parent, child) == ('chassis', 'lidar')
    assert_allclose(pose, [0.25, -0.1, 3.0], atol=1e-12)
    spin(0.5)
    assert len(frames) == 1


def test_rows_of_a_multi_scan_file_cycle(spawn: Any, node: Any, spin: Any,
                                         tmp_path: Path) -> None:
    path = tmp_path / 'three.dat'
    path.write_text('1.0 1.0 1.0 1.0\n2.0 2.0 2.0 2.0\n3.0 3.0 3.0 3.0\n')
    scans = collect(node, LaserScan, 'scan', SENSOR)
    spawn('scan_replayer', '--ros-args', '-p', f'scan_file:={path}', '-p', 'publish_rate:=50.0')
    wait_for(lambda: len(scans) >= 10, STARTUP, spin=spin)
    rows = [int(m.ranges[0]) - 1 for m in scans]
    assert all(len(m.ranges) == 4 for m in scans)
    assert set(rows) == {0, 1, 2}
    steps = np.mod(np.diff(rows), 3)
    assert np.mean(steps == 1) >= 0.9, rows  # best effort may lose one, never reorder
    assert scans[0].angle_increment == pytest.approx(math.pi / 3, rel=1e-7)


def test_invalid_beams_go_out_as_they_are(spawn: Any, node: Any, spin: Any,
                                          tmp_path: Path) -> None:
    path = tmp_path / 'holes.dat'
    path.write_text('1.5 nan inf -1.0 0.0 2.25\n')
    scans = collect(node, LaserScan, 'scan', SENSOR)
    spawn('scan_replayer', '--ros-args', '-p', f'scan_file:={path}')
    wait_for(lambda: scans, STARTUP, spin=spin)
    r = np.asarray(scans[0].ranges)
    assert r[0] == 1.5 and np.isnan(r[1]) and r[2] == np.inf
    assert_array_equal(r[3:], [-1.0, 0.0, 2.25])


def test_publish_rate_zero_publishes_once(spawn: Any, node: Any, spin: Any) -> None:
    scans = collect(node, LaserScan, 'scan', SENSOR)
    spawn('scan_replayer', '--ros-args', '-p', 'publish_rate:=0.0')
    wait_for(lambda: scans, STARTUP, spin=spin)
    with pytest.raises(TimeoutError):  # a window in which a second scan would show
        wait_for(lambda: len(scans) > 1, 1.0, spin=spin)
    assert len(scans) == 1


@pytest.mark.parametrize(('text', 'position'), [
    ('1.0 2.0 3.0\n1.0 2.O 3.0\n', ':2:2: not a number'),
    ('1.0 2.0 3.0\n1.0 2.0\n', ':2: ragged rows'),
    ('\n  \n', ': empty file'),
    (None, ': no such file'),
])
def test_malformed_scan_file_exits_naming_file_and_position(
        ros_env: dict[str, str], tmp_path: Path, text: str | None, position: str) -> None:
    path = tmp_path / 'broken_scan.dat'
    if text is not None:
        path.write_text(text)
    status, output = run_to_exit(ros_env, '-p', f'scan_file:={path}')
    assert status == 2, output
    assert f'{path}{position}' in output
    assert "'scan_file'" in output


@pytest.mark.parametrize(('override', 'name'), [
    ('mount:=[0.2, 0.0]', 'mount'),
    ('range_max:=0.01', 'range_max'),
    ('angle_max:=-2.0', 'angle_max'),
    ('publish_rate:=-5.0', 'publish_rate'),
    ('time_increment:=0.01', 'time_increment'),
])
def test_bad_parameters_exit_naming_the_parameter(ros_env: dict[str, str], override: str,
                                                  name: str) -> None:
    status, output = run_to_exit(ros_env, '-p', override)
    assert status == 2, output
    assert 'error:' in output and f"'{name}'" in output
