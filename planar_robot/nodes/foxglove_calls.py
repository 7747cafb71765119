"""Work the Foxglove SDK's threads hand to the ROS executor's thread, and the answers awaited.

rclpy 7.1's EventsExecutor holds each entity while it spins: from another thread,
``create_client``, ``Executor.create_task`` and ``Client.call_async`` block for good, and it
runs no guard condition. So a request to another node is queued here, run by a timer on the
executor's thread, and waited for by the SDK's thread up to a timeout. No rclpy issue reports
this yet; once ``call_async`` from another thread works there, call the clients directly and
delete this module.
"""

from __future__ import annotations

from collections.abc import Callable
import queue
import threading
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future

POLL = 0.1
"""Seconds between two looks at the queue (the latency a call adds, at most)."""


NOT_YET = object()
"""What a queued ``work`` returns to be called again at the next poll (a client not ready)."""


class CallTimeout(TimeoutError):
    """A call did not complete in time; the text names what was called."""


class RosCalls:
    """Runs queued work on ``node``'s executor thread (a steady-clock timer every ``POLL`` s)."""

    def __init__(self, node: Node) -> None:
        self._queue: queue.SimpleQueue[Callable[[], None]] = queue.SimpleQueue()
        self._thread: int | None = None
        self._later: list[Callable[[], None]] = []
        """Jobs to run again at the next poll (``NOT_YET``), on the executor thread only."""
        node.create_timer(POLL, self._drain, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _drain(self) -> None:
        self._thread = threading.get_ident()
        later, self._later = self._later, []
        while True:
            try:
                job = self._queue.get_nowait()
            except queue.Empty:
                break
            job()
        for job in later:
            job()

    def call(self, work: Callable[[], Any], timeout: float, what: str) -> Any:
        """``work()`` on the executor thread; its value, or raise.

        ``work`` returns a value, a ``Future`` (its result is returned), a list of them (each one's
        result or exception; ``CallTimeout`` if not done), or ``NOT_YET`` (called again at the next
        poll). Its exception is raised here; ``CallTimeout`` names ``what`` after ``timeout`` s.
        """
        done = threading.Event()
        box: dict[str, Any] = {}
        waiting: list[Future] = []

        def finish(_: Future) -> None:
            if all(f.done() for f in waiting):
                done.set()

        def job() -> None:
            try:
                value = work()
            except Exception as exc:  # noqa: BLE001 - handed to the waiting thread, raised there
                box['error'] = exc
                done.set()
                return
            if value is NOT_YET:
                self._later.append(job)
                return
            futures = [value] if isinstance(value, Future) else value
            if isinstance(futures, list) and futures and all(
                    isinstance(f, Future) for f in futures):
                waiting.extend(futures)
                box['single'] = isinstance(value, Future)
                for future in futures:
                    future.add_done_callback(finish)
                return
            box['value'] = value
            done.set()

        if threading.get_ident() == self._thread:
            raise RuntimeError('RosCalls.call on the executor thread would wait for itself')
        self._queue.put(job)
        if not done.wait(timeout) and not waiting:
            raise CallTimeout(f'{what} did not answer within {timeout:g} s')
        if 'error' in box:
            raise box['error']
        if not waiting:
            return box['value']
        results = [_outcome(f, what, timeout) for f in waiting]
        if box.get('single'):
            if isinstance(results[0], BaseException):
                raise results[0]
            return results[0]
        return results


def _outcome(future: Future, what: str, timeout: float) -> Any:
    if not future.done():
        future.cancel()
        return CallTimeout(f'{what} did not answer within {timeout:g} s')
    error = future.exception()
    return error if error is not None else future.result()
