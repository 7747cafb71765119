"""How a process of the package stops: its signals, what it owns, a teardown with a bound.

One policy for every node (``nodes.common.run``) and the bag CLIs (``bag_record``,
``bag_play``), in this order:

1. The first SIGINT or SIGTERM asks the process to stop (``STOP.requested``); its main loop
   notices within one spin period. Nothing is raised from a handler, so no stop can be cut
   half way by a ``KeyboardInterrupt``.
2. What the process owns that must not be lost (a bag being written, a map file: a node's
   ``finish()``) is finished while ``STOP.holding()`` says so, before any DDS teardown.
3. The DDS teardown (``destroy_node``, rclpy's shutdown) runs under ``STOP.teardown(status)``:
   if it has not ended within ``TEARDOWN_TIMEOUT``, or ``STOP_TIMEOUT`` after the first signal,
   the process leaves at once.
4. A further signal within ``GRACE`` of the first is the same stop (``ros2 launch`` forwards
   the terminal's Ctrl-C to a process that got it already; an impatient user presses twice);
   one later than that makes the process leave at once, in any phase.

"Leaving at once" is ``os._exit`` after one line on stderr that says why and where the main
thread was (its innermost Python frames). The status then is the one the process was about to
return (0 after a signal) when nothing it owns was still open, else ``128 + signal``
(``EXIT_INTERRUPTED``: 130 after Ctrl-C, 143 after SIGTERM; README, "What a stop
guarantees").

A watchdog thread does this, not the signal handlers: Python runs a handler only in the main
thread, between two bytecodes, and the main thread may be stuck in C (Fast DDS's participant
teardown spinning in ``DomainParticipant::set_listener``; eProsima/Fast-DDS#6513). The
interpreter's C handler still writes each signal's number to ``signal.set_wakeup_fd``, which
the watchdog reads. When the stuck C code holds the GIL (rclpy's ``Node.destroy`` does not
release it, and one such teardown was met in a subscription's ``destroy``), no Python thread
runs at all: ``BACKSTOP`` later, faulthandler's C watchdog prints every thread's stack and
exits 1 (``EXIT_BACKSTOP``).
"""

from __future__ import annotations

from collections.abc import Iterator
import contextlib
import faulthandler
import os
from pathlib import Path
import select
import signal
import sys
import threading
import time
import traceback
from types import FrameType

SIGNALS = (signal.SIGINT, signal.SIGTERM)
"""The signals that stop a process of the package."""
STACKS_SIGNAL = signal.SIGUSR1
"""The package's executables print every thread's Python stack to their log on this signal
(``faulthandler``, registered by ``STOP.install``): ``kill -USR1 <pid>`` shows where one is.
``processes.Process.stop`` sends it to a process that does not exit in time."""
GRACE = 1.0
"""Seconds after the first signal in which another one is the same stop, not a second one."""
TEARDOWN_TIMEOUT = 3.0
"""Seconds the DDS teardown may take before the process leaves at once (``os._exit``)."""
STOP_TIMEOUT = 3.5
"""Seconds after the first signal by which the teardown must be over (never less than
``MIN_TEARDOWN`` once it starts): with ``BACKSTOP``, the process is gone 4 s after the signal
unless what it owns took longer to finish, before ``ros2 launch``'s SIGTERM (5 s after its
SIGINT, then SIGKILL 5 s later)."""
MIN_TEARDOWN = 0.5
"""Seconds a teardown gets at least, however late its ``finish()`` ended."""
BACKSTOP = 0.5
"""Seconds after the teardown's deadline at which faulthandler's C thread ends the process,
for a teardown stuck in C code that holds the GIL (then the watchdog thread cannot run)."""
EXIT_BACKSTOP = 1
"""Exit status after the backstop (faulthandler's ``_exit(1)``, not chosen here)."""
STACK_FRAMES = 4
"""Innermost frames of the main thread that the forced-exit line names."""
_WAKE = 0
"""Byte the process writes into its own wakeup pipe to make the watchdog look again."""


def exit_interrupted(signum: int) -> int:
    """``EXIT_INTERRUPTED``: the status of a forced exit that left something open, 128 + signal.

    What a shell reports for a process ended by that signal (130 for SIGINT, 143 for SIGTERM).
    """
    return 128 + signum


def main_thread_stack(limit: int = STACK_FRAMES) -> str:
    """The innermost ``limit`` Python frames of the main thread, innermost first, one line."""
    frame: FrameType | None = sys._current_frames().get(threading.main_thread().ident or 0)
    if frame is None:
        return '(no Python frame)'
    frames = traceback.extract_stack(frame)[-limit:]
    return ' < '.join(f'{Path(f.filename).name}:{f.lineno} {f.name}' for f in reversed(frames))


class StopPolicy:
    """The process's stop: first signal, grace, what is held open, the teardown's deadline."""

    def __init__(self) -> None:
        self.signum: int | None = None
        """The first SIGINT/SIGTERM since ``install``, or None."""
        self.repeats = 0
        """Further signals within ``GRACE`` (the same stop)."""
        self._first_at = 0.0
        self._held = 0
        self._status = 0
        self._deadline: float | None = None
        self._teardown_at = 0.0
        self._seen = False
        self._leaving = threading.Lock()
        self._wake_fd = -1
        self._installed = False

    @property
    def requested(self) -> bool:
        """Whether a stop was asked for (SIGINT or SIGTERM since ``install``).

        Set by the watchdog, and by the Python-level handler in the main thread too, so that a
        main loop sees its stop even while the watchdog waits for the GIL.
        """
        return self.signum is not None or self._seen

    def install(self) -> None:
        """Take SIGINT/SIGTERM over and start the watchdog (main thread only; else nothing).

        Also registers ``STACKS_SIGNAL``: every thread's stack to stderr, on demand.
        """
        if threading.current_thread() is not threading.main_thread():
            return
        faulthandler.register(STACKS_SIGNAL, all_threads=True)
        self.signum, self.repeats, self._held, self._status = None, 0, 0, 0
        self._seen = False
        self._deadline = None
        if not self._installed:
            read_fd, self._wake_fd = os.pipe()
            os.set_blocking(self._wake_fd, False)
            threading.Thread(target=self._watch, args=(read_fd,), name='stop-watchdog',
                             daemon=True).start()
            self._installed = True
        # The C handler behind any Python one writes the signal's number to the wakeup fd.
        for sig in SIGNALS:
            signal.signal(sig, self._on_python_signal)
        signal.set_wakeup_fd(self._wake_fd, warn_on_full_buffer=False)

    def done(self) -> None:
        """At the end of ``main``: SIGINT/SIGTERM ignored until the process exits.

        The interpreter's finalization would restore their default action, and a signal
        then (``ros2 launch`` stopping a node that just ended by itself) would turn its exit
        status into -2. The backstop covers that exit if it was armed.
        """
        if threading.current_thread() is threading.main_thread() and self._installed:
            for sig in SIGNALS:
                signal.signal(sig, signal.SIG_IGN)

    def hold(self) -> None:
        """From now on the process owns something open (a bag): a forced exit says so."""
        self._held += 1

    def release(self) -> None:
        """What ``hold`` announced is closed (one ``release`` per ``hold``)."""
        self._held = max(0, self._held - 1)

    def exit(self, status: int) -> None:
        """End the process now with ``status``, its stop done: stdio flushed, then ``os._exit``.

        Called once what it owns is finished and the DDS teardown is over. The interpreter's
        own exit would then only garbage-collect (rclpy's context, Fast DDS's singletons),
        which with several nodes stopping at once took seconds, past ``ros2 launch``'s SIGTERM
        on a loaded machine (docs/reliability.md, "Stopping"). From a thread other than the
        main one (an in-process caller): nothing, the caller returns.
        """
        if threading.current_thread() is not threading.main_thread() or not self._installed:
            return
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(OSError, ValueError, AttributeError):
                stream.flush()
        os._exit(status)

    @contextlib.contextmanager
    def holding(self) -> Iterator[None]:
        """``hold`` for the block, ``release`` after it."""
        self.hold()
        try:
            yield
        finally:
            self.release()

    @contextlib.contextmanager
    def teardown(self, status: int) -> Iterator[None]:
        """The DDS teardown: the process leaves with ``status`` if it lasts too long.

        Too long: ``TEARDOWN_TIMEOUT``, or past ``STOP_TIMEOUT`` after the first signal (but
        ``MIN_TEARDOWN`` at least). Also arms faulthandler's backstop (``BACKSTOP`` later,
        exit 1). Nested uses keep the first deadline.
        """
        if self._deadline is not None or not self._installed:
            yield
            return
        self._status = status
        now = time.monotonic()
        deadline = now + TEARDOWN_TIMEOUT
        if self.signum is not None:
            deadline = min(deadline, max(self._first_at + STOP_TIMEOUT, now + MIN_TEARDOWN))
        self._deadline = deadline
        self._teardown_at = now
        faulthandler.dump_traceback_later(deadline - now + BACKSTOP, exit=True)
        self._wake()
        try:
            yield
        finally:
            faulthandler.cancel_dump_traceback_later()
            self._deadline = None
            self._wake()

    # -- the watchdog thread -----------------------------------------------------------------

    def _wake(self) -> None:
        with contextlib.suppress(BlockingIOError):
            os.write(self._wake_fd, bytes([_WAKE]))

    def _watch(self, read_fd: int) -> None:
        while True:
            deadline = self._deadline
            timeout = None if deadline is None else max(0.0, deadline - time.monotonic())
            ready, _, _ = select.select([read_fd], [], [], timeout)
            if ready:
                for signum in os.read(read_fd, 64):
                    if signum != _WAKE:
                        self._on_signal(signum)
            elif deadline is not None and self._deadline == deadline:
                self._leave(f'the DDS teardown did not end in time ({self._bound(deadline)})')

    def _bound(self, deadline: float) -> str:
        """Which bound ``deadline`` was, for the forced-exit line."""
        if self.signum is not None and abs(deadline - self._first_at - STOP_TIMEOUT) < 1e-6:
            return f'{STOP_TIMEOUT:g} s after {signal.Signals(self.signum).name}'
        return f'it began {deadline - self._teardown_at:.1f} s before'

    def _on_python_signal(self, _signum: int, _frame: FrameType | None) -> None:
        """The Python-level handler (main thread): the stop flag, nothing more.

        The watchdog, which reads every signal from the wakeup fd, decides the rest.
        """
        self._seen = True

    def _on_signal(self, signum: int) -> None:
        now = time.monotonic()
        if self.signum is None:
            self._first_at = now
            self.signum = signum
            return
        if now - self._first_at < GRACE:
            self.repeats += 1
            return
        self._leave(f'{signal.Signals(signum).name} {now - self._first_at:.1f} s after '
                    f'{signal.Signals(self.signum).name}')

    def _leave(self, why: str) -> None:
        """One line on stderr, then ``os._exit``: nothing after this runs."""
        if not self._leaving.acquire(blocking=False):
            return
        status = self._status if self._held == 0 else exit_interrupted(
            self.signum or signal.SIGTERM)
        held = '' if self._held == 0 else ', with what it owns still open'
        line = (f'[{Path(sys.argv[0]).name or "python"}] leaving at once (os._exit {status}'
                f'{held}): {why}; main thread in {main_thread_stack()}\n')
        with contextlib.suppress(OSError):
            os.write(sys.__stderr__.fileno() if sys.__stderr__ else 2, line.encode())
        os._exit(status)


STOP = StopPolicy()
"""The process's one instance (signals are per process)."""
