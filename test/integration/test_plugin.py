"""The pytest plugin as a user meets it: README's example test, run in a scratch package.

The package is a directory outside the repository (no conftest of ours above it) holding
exactly the example between README's markers; ``python -m pytest`` runs there with the
environment ``setup.bash`` gives (the installed planar_robot only), so pytest finds the plugin
through its ``pytest11`` entry point.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
import re
import subprocess
import sys
import time
from typing import Any

from nav_msgs.msg import Odometry
import pytest

from planar_robot.qos import STATE
from planar_robot.testing.fixtures import collect, wait_for

ROOT = Path(__file__).resolve().parents[2]
BEGIN, END = '<!-- example-test: begin -->', '<!-- example-test: end -->'
RUN_TIMEOUT = 300.0
STARTUP = 15.0

FAILING = """

def test_a_bad_parameter_shows_the_log(spawn):
    proc = spawn('diffdrive_sim', params={'publish_rate': -1.0})
    assert proc.wait(15) == 0


def test_a_failing_check_shows_the_running_node(spawn, node, spin):
    odoms = collect(node, Odometry, 'odom', STATE)
    spawn('diffdrive_sim', params={'publish_rate': 20.0})
    wait_for(lambda: odoms, timeout=15, spin=spin)
    assert odoms[-1].pose.pose.position.x == 99.0
"""
"""Two failing tests appended to the example (it imports what they use)."""


def readme_example() -> str:
    """The Python block between README's example markers."""
    text = (ROOT / 'README.md').read_text(encoding='utf-8')
    assert text.count(BEGIN) == 1 and text.count(END) == 1
    block = text.split(BEGIN, 1)[1].split(END, 1)[0].strip()
    assert block.startswith('```python\n') and block.endswith('\n```'), block[:40]
    return block.removeprefix('```python\n').removesuffix('```')


def scratch_package(root: Path, test_text: str) -> Path:
    """A user's package: a pyproject.toml with pytest's settings and tests/test_example.py."""
    pkg = root / 'my_robot_tests'
    (pkg / 'tests').mkdir(parents=True)
    (pkg / 'pyproject.toml').write_text(
        '[project]\nname = "my-robot-tests"\nversion = "0.0.1"\n\n'
        '[tool.pytest.ini_options]\ntestpaths = ["tests"]\n', encoding='utf-8')
    (pkg / 'tests' / 'test_example.py').write_text(test_text, encoding='utf-8')
    return pkg


TWICE_CONFTEST = """
pytest_plugins = ['planar_robot.testing.plugin']  # as well as the entry point: still once
"""
TWICE = """
import os

from planar_robot.domains import domain_ids


def test_a_private_loopback_domain(domain_id, ros_env):
    assert domain_id in domain_ids() and ros_env['ROS_DOMAIN_ID'] == str(domain_id)
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert ros_env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
"""
"""A user's conftest that names the plugin too; a test of the domain fixtures."""


UNTOUCHED = """
import os

DDS_VARIABLES = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'FASTRTPS_DEFAULT_PROFILES_FILE')


def test_a_test_without_the_fixtures_has_the_environment_it_was_given():
    assert [v for v in DDS_VARIABLES if v in os.environ] == []


def test_one_with_them_is_on_loopback_with_the_quick_profile(domain_id):
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'].endswith('/config/fastdds.xml')


def test_and_the_next_one_without_has_it_again():
    assert [v for v in DDS_VARIABLES if v in os.environ] == []
"""
"""Tests of what the plugin sets in ``os.environ``: only for the tests that use its fixtures."""


def run_pytest(pkg: Path, unset: tuple[str, ...] = ()) -> subprocess.CompletedProcess[str]:
    """``python -m pytest`` in ``pkg``, in this shell's environment less pytest's own variables.

    ``unset``: more variables to leave out.
    """
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(('PYTEST_', 'PYTHONSAFEPATH')) and k != 'ROS_DOMAIN_ID'
           and k not in unset}
    return subprocess.run([sys.executable, '-m', 'pytest', '-p', 'no:cacheprovider', '-rfE'],
                          cwd=pkg, env=env, capture_output=True, text=True,
                          timeout=RUN_TIMEOUT, check=False)


def outcomes(output: str) -> dict[str, int]:
    """The counts of pytest's last summary line (``1 passed, 2 failed``)."""
    last = output.rstrip().splitlines()[-1]
    return {word: int(n) for n, word in re.findall(r'(\d+) (passed|failed|errors?)', last)}


def test_readme_example_passes_in_a_scratch_package(tmp_path: Path) -> None:
    pkg = scratch_package(tmp_path, readme_example())
    assert ROOT not in pkg.resolve().parents
    result = run_pytest(pkg)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert outcomes(output) == {'passed': 1}, output
    assert f'rootdir: {pkg}' in output, output  # the scratch package, no conftest of ours
    assert re.search(r'^plugins: .*\bplanar-robot-0\.1\.0\b', output, re.M), output


def test_a_failing_test_there_shows_the_node_log(tmp_path: Path) -> None:
    pkg = scratch_package(tmp_path, readme_example() + FAILING)
    result = run_pytest(pkg)
    output = result.stdout + result.stderr
    assert result.returncode == 1, output
    assert outcomes(output) == {'passed': 1, 'failed': 2}, output
    # The node that exited: its log, with the message naming the parameter, in the report.
    bad = re.search(r'-+ log of diffdrive_sim \(pid \d+, exit status 2; \S+\) -+\n(.*)\n',
                    output)
    assert bad is not None, output
    assert "parameter 'publish_rate'" in bad.group(1), output
    # The node still running when the check failed: its log section too.
    assert re.search(r'-+ log of diffdrive_sim \(pid \d+, running; \S+\) -+\n', output), output
    # The passing example's node is in no report.
    assert len(re.findall(r'-+ log of diffdrive_sim', output)) == 2, output


def test_naming_the_plugin_in_a_conftest_too_registers_it_once(tmp_path: Path) -> None:
    pkg = scratch_package(tmp_path, TWICE)
    (pkg / 'tests' / 'conftest.py').write_text(TWICE_CONFTEST, encoding='utf-8')
    result = run_pytest(pkg)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert outcomes(output) == {'passed': 1}, output


def test_the_plugin_sets_dds_variables_only_for_tests_that_use_its_fixtures(
        tmp_path: Path) -> None:
    pkg = scratch_package(tmp_path, UNTOUCHED)
    result = run_pytest(pkg, unset=('ROS_AUTOMATIC_DISCOVERY_RANGE',
                                    'FASTRTPS_DEFAULT_PROFILES_FILE'))
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert outcomes(output) == {'passed': 3}, output


def test_spawn_keywords_are_ros2_run_arguments(spawn: Any, node: Any, spin: Any) -> None:
    """Parameters, a remap, a namespace and a node name, after positional --ros-args."""
    odoms = collect(node, Odometry, '/robot1/odometry', STATE)
    proc = spawn('diffdrive_sim', '--ros-args', '-p', 'publish_rate:=20.0',
                 params={'initial_pose': [1, 2, 0.5], 'odom_frame': 'world'},
                 remaps={'odom': 'odometry'}, namespace='/robot1', node_name='base')
    wait_for(lambda: odoms, STARTUP, spin=spin)
    wait_for(lambda: ('base', '/robot1') in node.get_node_names_and_namespaces(), STARTUP,
             spin=spin)
    pose = odoms[-1].pose.pose
    assert (pose.position.x, pose.position.y) == (1.0, 2.0)
    yaw = 2.0 * math.atan2(pose.orientation.z, pose.orientation.w)
    assert yaw == pytest.approx(0.5, abs=1e-12)
    assert odoms[-1].header.frame_id == 'world'
    assert proc.argv[-11:] == [
        '--ros-args', '-r', '__ns:=/robot1', '-r', '__node:=base', '-r', 'odom:=odometry',
        '-p', 'initial_pose:=[1.0, 2.0, 0.5]', '-p', 'odom_frame:=world']


def test_sim_clock_paces_the_test_node_and_spawned_nodes(sim_clock: Any, spawn: Any, node: Any,
                                                         spin: Any) -> None:
    """Paused it holds at ``start``; resumed, sim time runs; spawned nodes stamp in it."""
    clock = sim_clock(factor=10, start=100.0, paused=True)
    assert node.get_parameter('use_sim_time').value is True
    odoms = collect(node, Odometry, 'odom', STATE)
    sim = spawn('diffdrive_sim', params={'publish_rate': 20.0})
    assert '-p' in sim.argv and 'use_sim_time:=true' in sim.argv
    wait_for(lambda: clock.now_ns() == 100 * 10**9, STARTUP, spin=spin)  # republished held
    wait_for(lambda: node.count_subscribers('/clock') >= 2, STARTUP, spin=spin)  # sim + us
    clock.resume()
    assert clock.wait_until(102.0) >= 102.0
    wait_for(lambda: odoms and odoms[-1].header.stamp.sec >= 102, STARTUP, spin=spin)
    newest = odoms[-1].header.stamp.sec + odoms[-1].header.stamp.nanosec * 1e-9
    assert 102.0 <= newest <= clock.now()  # the node's stamps are the clock's sim time
    clock.pause()
    spin_for(spin, 0.2)  # /clock messages sent before the pause
    held = clock.now_ns()
    spin_for(spin, 0.5)  # 5 s of sim time, were it running
    assert clock.now_ns() == held and clock.process.exited() is None


def spin_for(spin: Any, seconds: float) -> None:
    """Spin the test node for ``seconds`` of wall time."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        spin(0.01)
