"""Ctrl-C under ``ros2 launch``: SIGINT to the process group, then another one (issue 15).

The terminal sends SIGINT to the whole group and launch forwards one more about 50 ms later,
so the second signal lands anywhere in the node's shutdown (``destroy_node``, rclpy's
shutdown, the interpreter's exit). Every node must still exit 0, with no traceback.

And the bound on a stop (issue 23, ``planar_robot.shutdown``): a teardown made to hang (a fault
injected by a wrapper script) ends at the watchdog, or at faulthandler's backstop when it holds
the GIL; a further signal after the grace period leaves at once; the status says whether what
the process owned was closed. The stop stress (every kind, many times, under load) is
test/reliability/test_stop_stress.py.
"""

from __future__ import annotations

import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time
from typing import Any

import pytest
from sensor_msgs.msg import JointState

from planar_robot.bag.metadata import read_metadata
from planar_robot.processes import Process
from planar_robot.qos import COMMAND
from planar_robot.shutdown import BACKSTOP, EXIT_BACKSTOP, GRACE, TEARDOWN_TIMEOUT
from planar_robot.testing.fixtures import collect, wait_for

STARTUP = 15.0
"""Seconds allowed for a node to start (and drive_script to see its subscriber)."""
EXIT = 10.0
"""Seconds allowed for a node to exit after the signals."""
GAPS = (0.0, 0.005, 0.02, 0.05, 0.1)
"""Seconds between the two SIGINTs, one run each: the second lands in each shutdown phase."""
NODES = {
    # executable: (ROS arguments, what its log says once it is up and about to spin)
    'diffdrive_sim': ([], 'late commands'),
    'scan_replayer': ([], 'mount base_link -> laser'),
    'scan_to_world': ([], 'projecting scans'),
    # streaming to the test node: any wheel_cmd subscriber will do (no simulator here)
    'drive_script': (['-p', 'start_delay:=0.0', '-p', "target_node:='*'"], 't0_ns='),
}


@pytest.mark.parametrize('name', list(NODES))
def test_a_second_sigint_during_shutdown_still_exits_0(spawn: Any, node: Any,
                                                        name: str) -> None:
    args, ready = NODES[name]
    collect(node, JointState, 'wheel_cmd', COMMAND)  # drive_script's subscriber
    procs = [spawn(name, '--ros-args', *args) for _ in GAPS]
    wait_for(lambda: all(ready in p.output for p in procs), STARTUP)
    for proc, gap in zip(procs, GAPS):
        os.killpg(proc.popen.pid, signal.SIGINT)  # the terminal's Ctrl-C (own session)
        time.sleep(gap)  # the stimulus: launch's forwarded SIGINT comes this much later
        if proc.exited() is None:
            os.killpg(proc.popen.pid, signal.SIGINT)
    failures = []
    for proc, gap in zip(procs, GAPS):
        status = proc.wait(EXIT)
        if status != 0 or 'Traceback' in proc.output:
            failures.append(f'second SIGINT {gap * 1000:g} ms later: exit {status}\n'
                            f'{proc.tail(30)}')
    assert not failures, '\n'.join(failures)


def test_a_node_that_does_not_stop_shows_its_stacks_before_it_is_killed(spawn: Any) -> None:
    """``Process.stop``: after the timeout STACKS_SIGNAL (the stacks, to the log), SIGKILL."""
    proc = spawn('diffdrive_sim')
    wait_for(lambda: NODES['diffdrive_sim'][1] in proc.output, STARTUP)
    status = proc.stop(signal.SIGWINCH, timeout=1.0)  # ignored: it keeps spinning
    assert status == -signal.SIGKILL
    log = proc.output
    assert 'most recent call first' in log and 'in spin_once' in log, log


# -- the bound on a stop (issue 23): a teardown that hangs, a further signal ------------------

FAULTS = '''\
"""Run a package executable (argv[2:]) with a fault injected (argv[1])."""
import ctypes
import runpy
import sys
import time

import rclpy.node

from planar_robot.bag.writer import BagWriter

FAULT = sys.argv[1]


def hang(*_args):
    if FAULT == 'teardown-gil':
        ctypes.PyDLL(None).sleep(600)  # stuck in C with the GIL held, as rcl_node_fini can be
    time.sleep(600)


if FAULT.startswith('teardown'):
    rclpy.node.Node.destroy_node = hang
elif FAULT == 'bag-close':
    BagWriter.close = hang
sys.argv = sys.argv[2:]
runpy.run_path(sys.argv[0], run_name='__main__')
'''
MARGIN = 2.5
"""Seconds allowed beyond a bound for the process to be seen gone on a loaded machine."""
READY = {'scan_to_world': 'projecting scans', 'bag_record': 'recording to'}


def start_with_fault(fault: str, name: str, ros_env: dict[str, str], tmp_path: Path,
                     *args: str) -> Process:
    """``name`` started with ``fault`` (see ``FAULTS``), up and ready."""
    script = tmp_path / 'faults.py'
    script.write_text(FAULTS)
    proc = Process(name, list(args), ros_env, tmp_path / 'logs',
                   prefix=[sys.executable, str(script), fault])
    wait_for(lambda: READY[name] in proc.output or proc.exited() is not None, STARTUP)
    assert READY[name] in proc.output, proc.tail()
    return proc


def forced_lines(log: str) -> list[str]:
    return [line for line in log.splitlines() if 'leaving at once' in line]


@pytest.mark.parametrize('name', ['scan_to_world', 'bag_record'])
def test_a_teardown_that_hangs_ends_at_the_watchdog_with_status_0(
        ros_env: dict[str, str], tmp_path: Path, name: str) -> None:
    args = ['-o', str(tmp_path / 'bag'), '--topics', '/odom'] if name == 'bag_record' else []
    proc = start_with_fault('teardown', name, ros_env, tmp_path, *args)
    try:
        os.killpg(proc.popen.pid, signal.SIGINT)
        started = time.monotonic()
        status = proc.wait(TEARDOWN_TIMEOUT + MARGIN)
        took = time.monotonic() - started
    finally:
        proc.stop()
    log = proc.output
    lines = forced_lines(log)
    assert status == 0, log  # nothing it owns was open: the bag was closed before
    assert took >= TEARDOWN_TIMEOUT, log
    assert len(lines) == 1, log
    assert '(os._exit 0): the DDS teardown did not end in time (' in lines[0], log
    assert 'main thread in faults.py:' in lines[0] and ' hang < ' in lines[0], log
    if name == 'bag_record':
        assert 'finished: 0 messages' in log
        assert read_metadata(tmp_path / 'bag')['message_count'] == 0  # a complete bag


def test_a_teardown_stuck_holding_the_gil_ends_at_the_backstop(
        ros_env: dict[str, str], tmp_path: Path) -> None:
    proc = start_with_fault('teardown-gil', 'scan_to_world', ros_env, tmp_path)
    try:
        os.killpg(proc.popen.pid, signal.SIGINT)
        status = proc.wait(TEARDOWN_TIMEOUT + BACKSTOP + MARGIN)
    finally:
        proc.stop()
    log = proc.output
    assert status == EXIT_BACKSTOP, log
    assert re.search(r'^Timeout \(0:00:0\d', log, re.M) and 'in hang' in log, log  # faulthandler


def test_a_further_signal_after_the_grace_leaves_at_once(ros_env: dict[str, str],
                                                         tmp_path: Path) -> None:
    proc = start_with_fault('teardown', 'scan_to_world', ros_env, tmp_path)
    try:
        os.killpg(proc.popen.pid, signal.SIGINT)
        first = time.monotonic()
        time.sleep(GRACE + 0.3)  # the stimulus: a signal past the grace, before the watchdog
        assert proc.exited() is None, proc.tail()
        os.killpg(proc.popen.pid, signal.SIGTERM)
        status = proc.wait(MARGIN)
        took = time.monotonic() - first
    finally:
        proc.stop()
    lines = forced_lines(proc.output)
    assert status == 0 and len(lines) == 1, proc.output
    assert took < TEARDOWN_TIMEOUT, proc.output
    assert re.search(r'\(os\._exit 0\): SIGTERM 1\.\d s after SIGINT; main thread in '
                     r'faults\.py:\d+ hang < ', lines[0]), lines[0]


def test_a_forced_exit_with_the_bag_still_open_exits_130(ros_env: dict[str, str],
                                                         tmp_path: Path) -> None:
    proc = start_with_fault('bag-close', 'bag_record', ros_env, tmp_path,
                            '-o', str(tmp_path / 'bag'), '--topics', '/odom')
    try:
        os.killpg(proc.popen.pid, signal.SIGINT)
        time.sleep(GRACE + 0.3)
        os.killpg(proc.popen.pid, signal.SIGINT)
        status = proc.wait(MARGIN)
    finally:
        proc.stop()
    lines = forced_lines(proc.output)
    assert status == 128 + signal.SIGINT, proc.output
    assert len(lines) == 1 and '(os._exit 130, with what it owns still open): SIGINT' \
        in lines[0], proc.output


OWNER = '''\
"""A node that owns something: run() calls its finish() before the DDS teardown."""
import sys

from rclpy.node import Node

from planar_robot.nodes.common import run


class Owner(Node):
    def __init__(self):
        super().__init__('owner')
        self.get_logger().info('owner up')

    def finish(self):
        print(f'finish: context ok {self.context.ok()}, node alive {self.handle is not None}',
              flush=True)

    def destroy_node(self):
        print('destroy_node', flush=True)
        super().destroy_node()


sys.exit(run(Owner))
'''


def test_finish_runs_once_before_the_dds_teardown(ros_env: dict[str, str],
                                                    tmp_path: Path) -> None:
    script = tmp_path / 'owner.py'
    script.write_text(OWNER)
    proc = subprocess.Popen([sys.executable, str(script)], env=ros_env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            start_new_session=True)
    try:
        lines: list[str] = []
        while not any('owner up' in line for line in lines):
            line = proc.stdout.readline()  # type: ignore[union-attr]
            assert line, ''.join(lines)
            lines.append(line)
        os.killpg(proc.pid, signal.SIGINT)
        out, _ = proc.communicate(timeout=TEARDOWN_TIMEOUT + MARGIN)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    events = [line for line in out.splitlines() if line.startswith(('finish', 'destroy'))]
    assert proc.returncode == 0, out
    assert events == ['finish: context ok True, node alive True', 'destroy_node'], out


def test_bag_play_loop_of_a_bag_with_no_messages_ends(spawn: Any, tmp_path: Path) -> None:
    """``--loop`` over a bag whose topics have no message: one pass, then the end.

    It spun forever instead (each pass returned at once, no pass checked the stop), ignoring
    Ctrl-C: the stop stress's bag_play hangs.
    """
    from planar_robot.bag.writer import BagWriter

    with BagWriter(tmp_path / 'bag') as writer:
        writer.add_topic('/quiet', 'std_msgs/msg/Float64', [])
    play = spawn('bag_play', str(tmp_path / 'bag'), '--loop', '--match-timeout', '0')
    assert play.wait(STARTUP) == 0, play.output
    assert 'played 0 messages' in play.output, play.output
