"""Nodes spawned by a test run die with it: SIGKILL a pytest process that has nodes running."""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys

from planar_robot.testing.fixtures import wait_for

INNER = """
import os
from pathlib import Path
import threading

from nav_msgs.msg import Odometry

from planar_robot.qos import STATE
from planar_robot.testing.fixtures import collect, wait_for


def test_nodes_running_until_the_run_is_killed(spawn, node, spin):
    odoms = collect(node, Odometry, '/main/odom', STATE)
    odoms_of_worker = collect(node, Odometry, '/worker/odom', STATE)
    procs = [spawn('diffdrive_sim', namespace='/main')]
    worker = threading.Thread(target=lambda: procs.append(spawn('diffdrive_sim',
                                                                namespace='/worker')))
    worker.start()
    worker.join()  # the thread that started it has exited: the node runs on
    wait_for(lambda: odoms and odoms_of_worker, timeout=60, spin=spin)
    out = Path(os.environ['PIDS_FILE'])
    out.with_suffix('.tmp').write_text(' '.join(str(p.popen.pid) for p in procs))
    out.with_suffix('.tmp').rename(out)
    wait_for(lambda: False, timeout=600, spin=spin)  # until killed
"""
"""A user's test: two nodes (one spawned from a worker thread), their pids written, then wait."""
STARTUP = 60.0
DEATH = 5.0
"""Seconds within which the nodes must be gone once their pytest is killed."""


def alive(pid: int) -> bool:
    """Whether ``pid`` is a process that has not exited (a zombie has)."""
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except FileNotFoundError:
        return False
    return stat.rpartition(')')[2].split()[0] != 'Z'


def test_nodes_die_within_5_s_of_their_pytest_being_killed(tmp_path: Path) -> None:
    pkg = tmp_path / 'user_tests'
    (pkg / 'tests').mkdir(parents=True)
    (pkg / 'pyproject.toml').write_text('[tool.pytest.ini_options]\ntestpaths = ["tests"]\n')
    (pkg / 'tests' / 'test_inner.py').write_text(INNER)
    pids_file = tmp_path / 'pids.txt'
    env = {k: v for k, v in os.environ.items() if not k.startswith('PYTEST_')}
    env['PIDS_FILE'] = str(pids_file)
    log = tmp_path / 'inner.log'
    with open(log, 'w') as out:
        inner = subprocess.Popen([sys.executable, '-m', 'pytest', '-p', 'no:cacheprovider', '-q'],
                                 cwd=pkg, env=env, stdout=out, stderr=subprocess.STDOUT)
    pids: list[int] = []
    try:
        wait_for(lambda: pids_file.exists() or inner.poll() is not None, STARTUP)
        assert inner.poll() is None, log.read_text()
        pids = [int(p) for p in pids_file.read_text().split()]
        assert len(pids) == 2 and all(map(alive, pids)), log.read_text()
        inner.send_signal(signal.SIGKILL)
        inner.wait()
        try:
            wait_for(lambda: not any(map(alive, pids)), DEATH)
        except TimeoutError:
            raise AssertionError(f'alive {DEATH:g} s after their pytest was killed: '
                                 f'{[p for p in pids if alive(p)]} of {pids}') from None
    finally:
        if inner.poll() is None:
            inner.kill()
            inner.wait()
        for pid in pids:
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
