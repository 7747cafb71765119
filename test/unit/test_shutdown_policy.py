"""``planar_robot.shutdown`` without ROS: the stop flag, the grace, the forced exit's line."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

from planar_robot.shutdown import GRACE

LOOP = """\
import sys
import time

from planar_robot import shutdown

if sys.argv[1] == 'starved':  # the watchdog never reads a signal (as when starved of the GIL)
    shutdown.StopPolicy._watch = lambda self, fd: time.sleep(3600)
shutdown.STOP.install()
print('ready', flush=True)
while not shutdown.STOP.requested:
    time.sleep(0.01)
print('stopping', flush=True)
time.sleep(float(sys.argv[2]))  # a stop that takes this long (a further signal may come)
shutdown.STOP.done()
"""


def run_loop(mode: str, stop_takes: float, signals: list[tuple[float, int]]) -> tuple[int, str]:
    """Run ``LOOP``; send ``signals`` (delay after ready, signal); its status and output."""
    proc = subprocess.Popen([sys.executable, '-c', LOOP, mode, str(stop_takes)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline() == 'ready\n'
        start = time.monotonic()
        for delay, sig in signals:
            time.sleep(max(0.0, start + delay - time.monotonic()))  # the stimulus' timing
            proc.send_signal(sig)
        out, _ = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, out


def test_the_main_loop_sees_a_stop_even_when_the_watchdog_cannot_run() -> None:
    status, out = run_loop('starved', 0.0, [(0.0, signal.SIGINT)])
    assert status == 0 and 'stopping' in out, out


def test_a_repeated_signal_within_the_grace_is_the_same_stop() -> None:
    status, out = run_loop('normal', GRACE + 0.5, [(0.0, signal.SIGINT), (0.05, signal.SIGINT)])
    assert status == 0 and 'leaving at once' not in out, out


def test_a_signal_after_the_grace_leaves_at_once_naming_it() -> None:
    status, out = run_loop('normal', 30.0, [(0.0, signal.SIGINT),
                                            (GRACE + 0.3, signal.SIGTERM)])
    assert status == 0, out
    lines = [line for line in out.splitlines() if 'leaving at once' in line]
    assert len(lines) == 1 and '(os._exit 0): SIGTERM 1.' in lines[0] \
        and 'after SIGINT; main thread in <string>:' in lines[0], out
