"""How a process of the package stops: its signals, what it owns, a teardown with a bound.

One policy for every node (``nodes.common.run``) and the bag CLIs; README, "What a stop
guarantees", states it and its exit statuses. A watchdog thread, not the signal handlers,
enforces the bounds: Python runs a handler only in the main thread, between two bytecodes, and
the main thread may be stuck in C (eProsima/Fast-DDS#6513); the interpreter's C handler still
writes each signal's number to ``signal.set_wakeup_fd``, which the watchdog reads. A teardown
stuck in C that holds the GIL stops every Python thread: faulthandler's C watchdog
(``BACKSTOP``) then ends the process.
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
"""Every thread's Python stack to the log (``kill -USR1 <pid>``; registered by ``install``)."""
GRACE = 1.0
"""Seconds after the first signal in which another one is the same stop, not a second one."""
TEARDOWN_TIMEOUT = 3.0
"""Seconds the DDS teardown may take before the process leaves at once (``os._exit``)."""
STOP_TIMEOUT = 3.5
"""Seconds after the first signal by which the teardown must be over (at least
``MIN_TEARDOWN`` once it starts): with ``BACKSTOP``, before ``ros2 launch``'s SIGTERM at 5 s."""
MIN_TEARDOWN = 0.5
"""Seconds a teardown gets at least, however late its ``finish()`` ended."""
BACKSTOP = 0.5
"""Seconds after the teardown's deadline at which faulthandler's C thread ends the process."""
EXIT_BACKSTOP = 1
"""Exit status after the backstop (faulthandler's ``_exit(1)``, not chosen here)."""
STACK_FRAMES = 4
"""Innermost frames of the main thread that the forced-exit line names."""
_WAKE = 0
"""Byte written into the wakeup pipe to make the watchdog look again."""


def exit_interrupted(signum: int) -> int:
    """``EXIT_INTERRUPTED``: a forced exit that left something open, as a shell reports it."""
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
        """SIGINT or SIGTERM came since ``install`` (set in the main thread too: see it early)."""
        return self.signum is not None or self._seen

    def install(self) -> None:
        """Take SIGINT/SIGTERM over, register ``STACKS_SIGNAL``, start the watchdog (main only)."""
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

        Finalization restores their default action, and a signal then (``ros2 launch`` stopping
        a node that just ended) would turn the exit status into -2.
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

        The interpreter's own exit would only garbage-collect, which can outlast ``ros2
        launch``'s SIGTERM (docs/reliability.md, "Stopping"). Off the main thread: nothing.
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
        """The DDS teardown: the process leaves with ``status`` past its deadline.

        The deadline: ``TEARDOWN_TIMEOUT``, or ``STOP_TIMEOUT`` after the first signal (but
        ``MIN_TEARDOWN`` at least); also arms the backstop. Nested uses keep the first one.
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
        """The Python-level handler: the stop flag only; the watchdog decides the rest."""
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
