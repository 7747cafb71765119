"""Ctrl-C under ``ros2 launch``: SIGINT to the process group, then another one (issue 15).

The terminal sends SIGINT to the whole group and launch forwards one more about 50 ms later,
so the second signal lands anywhere in the node's shutdown (``destroy_node``, rclpy's
shutdown, the interpreter's exit). Every node must still exit 0, with no traceback.
"""

from __future__ import annotations

import os
import signal
import time
from typing import Any

import pytest
from sensor_msgs.msg import JointState

from planar_robot.qos import COMMAND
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
    'drive_script': (['-p', 'start_delay:=0.0'], 't0_ns='),  # streaming to the test node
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
