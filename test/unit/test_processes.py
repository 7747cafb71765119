"""Domain id claims are exclusive across processes; children stay on loopback; prefixes."""

from __future__ import annotations

import json
import os
from pathlib import Path
import signal
import subprocess
import sys

import pytest

from planar_robot import processes
from planar_robot.domains import claim_domain_id, claim_domain_ids, domain_ids
from planar_robot.processes import (
    Process,
    domain_env,
    executable,
    param_value,
    ros_args,
)
from planar_robot.testing.fixtures import process_alive, wait_for

HOLD = """
import sys, time
from planar_robot.domains import claim_domain_ids
with claim_domain_ids(int(sys.argv[1])) as ids:
    print(' '.join(map(str, ids)), flush=True)
    sys.stdin.readline()
"""


def test_claims_in_another_process_are_never_handed_out_again() -> None:
    count = min(30, len(domain_ids()) // 3)  # a third each: other runs may hold some
    holder = subprocess.Popen([sys.executable, '-c', HOLD, str(count)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        held = {int(v) for v in holder.stdout.readline().split()}
        assert len(held) == count
        with claim_domain_ids(count) as mine:
            assert len(set(mine)) == count
            assert not held & set(mine)
    finally:
        holder.communicate('\n', timeout=10)


def test_nested_claims_differ_and_env_is_loopback() -> None:
    with claim_domain_id() as a, claim_domain_id() as b:
        assert a != b
        env = domain_env(a, {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'})
        assert env['ROS_DOMAIN_ID'] == str(a)
        assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'


PARENT = """
import os
import shutil
import sys
import threading

from planar_robot import processes

if sys.argv[1] == 'preexec':
    processes.SETPRIV = None  # the fallback: prctl in the child before exec
children = []
start = lambda: children.append(processes.die_with_parent(['sleep', '600']))
if sys.argv[2] == 'thread':
    worker = threading.Thread(target=start)
    worker.start()
    worker.join()  # the thread that asked for it has exited
else:
    start()
pid = children[0].pid
sleep = os.path.realpath(shutil.which('sleep'))
while os.readlink(f'/proc/{pid}/exe') != sleep:  # setpriv has set it, then exec'd
    pass
print(pid, flush=True)
sys.stdin.readline()
"""
"""Starts ``sleep 600`` with ``die_with_parent`` (argv: setpriv|preexec, main|thread)."""


@pytest.mark.parametrize('thread', ['main', 'thread'])
@pytest.mark.parametrize('how', ['setpriv', 'preexec'])
def test_a_started_process_dies_with_the_process_that_started_it(how: str,
                                                                 thread: str) -> None:
    if how == 'setpriv' and processes.SETPRIV is None:
        pytest.skip('no setpriv (util-linux) here')
    parent = subprocess.Popen([sys.executable, '-c', PARENT, how, thread],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    child = 0
    try:
        assert parent.stdout is not None
        child = int(parent.stdout.readline())
        assert process_alive(child) and parent.poll() is None
        parent.kill()
        parent.wait()
        wait_for(lambda: not process_alive(child), timeout=5)
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        if child and process_alive(child):
            os.kill(child, signal.SIGKILL)


SHOW_ARGV = 'import json, os, sys; print(json.dumps([os.getpid(), sys.argv[1:]]), flush=True)'
"""A prefix that prints its pid and the command line it was given, then exits."""


def test_prefix_comes_first_then_the_executable_and_its_args(tmp_path: Path) -> None:
    proc = Process('bag_info', ['--help', 'x y'], dict(domain_env(1)), tmp_path,
                   prefix=[sys.executable, '-c', SHOW_ARGV])
    assert proc.wait(timeout=30) == 0, proc.output
    pid, argv = json.loads(proc.output.splitlines()[-1])
    assert pid == proc.popen.pid
    assert argv == [executable('bag_info'), '--help', 'x y']
    assert proc.argv == [sys.executable, '-c', SHOW_ARGV, executable('bag_info'), '--help',
                         'x y']
    assert proc.stop() == 0


def test_without_prefix_the_executable_is_the_command(tmp_path: Path) -> None:
    proc = Process('bag_info', ['--help'], dict(domain_env(1)), tmp_path)
    assert proc.argv == [executable('bag_info'), '--help']
    assert proc.wait(timeout=30) == 0, proc.output
    assert proc.output.startswith('usage: bag_info'), proc.output
    assert proc.stop() == 0


@pytest.mark.parametrize(('value', 'text'), [
    (True, 'true'), (False, 'false'), (3, '3'), (0.5, '0.5'), (-1e-9, '-1.0e-09'),
    (float('inf'), '.inf'), ('odom', 'odom'), ('1.0', "'1.0'"), ('true', "'true'"), ('', "''"),
    ([1.0, 2.0, -0.785], '[1.0, 2.0, -0.785]'), ((0, 0.5), '[0.0, 0.5]'), ([1, 2], '[1, 2]'),
    ([True, False], '[true, false]'), (['a', 'b c'], '[a, b c]'), (Path('/x/y z'), '/x/y z'),
])
def test_param_values_are_written_as_ros2_run_reads_them(value: object, text: str) -> None:
    assert param_value(value) == text


def test_ros_args_namespace_name_remaps_then_params() -> None:
    assert ros_args({'a': 1.0, 'b': True}, {'odom': '/r1/odom'}, '/robot1', 'sim') == [
        '--ros-args', '-r', '__ns:=/robot1', '-r', '__node:=sim', '-r', 'odom:=/r1/odom',
        '-p', 'a:=1.0', '-p', 'b:=true']
    assert ros_args() == [] and ros_args({}, {}) == []
