"""Scans and the frame chain: the lookup at a scan's beam times, and scans waiting for it.

A scan the chain does not cover yet waits in a bounded ``FrameQueue``, tried again when the
caller asks, dropped after ``wait_ns`` or at once when no frame can ever cover it.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Generic, TypeVar

from planar_robot._typing import Array, IntArray
from planar_robot.frames import ExtrapolationError, FrameError, FrameGraph
from planar_robot.projection import beam_stamps

__all__ = ['BAD', 'EXPIRED', 'FULL', 'TOO_OLD', 'FrameQueue', 'NeverReady', 'lookup_scan',
           'scan_stamps']

T = TypeVar('T')
R = TypeVar('R')

TOO_OLD = 'too old'  # drop kind: stamped before every sample of its chain
EXPIRED = 'no transform'  # drop kind: the chain did not cover it within the wait
FULL = 'queue full'  # drop kind: pushed out of a full queue (the oldest goes)
BAD = 'bad'  # drop kind: NeverReady, the item can never be used


class NeverReady(ValueError):
    """An item no frame will ever make ready (bad fields); the message says why."""


def scan_stamps(stamp_ns: int, beams: int, time_increment: float) -> int | IntArray:
    """The stamp (``time_increment`` 0) or the ``(beams,)`` beam times a scan is looked up at."""
    return beam_stamps(stamp_ns, beams, time_increment) if time_increment != 0.0 else stamp_ns


def lookup_scan(graph: FrameGraph, target: str, source: str, stamp_ns: int, beams: int,
                time_increment: float) -> Array:
    """``source2target`` for a scan: ``(3, 3)`` at its stamp, or ``(beams, 3, 3)`` per beam.

    Raises ``FrameError`` while the chain does not cover it, ``ValueError`` for a bad increment.
    """
    return graph.lookup(target, source, scan_stamps(stamp_ns, beams, time_increment))


@dataclass
class _Entry(Generic[T]):
    item: T
    since_ns: int  # the wait starts here (node clock, ns): the item goes wait_ns after it
    error: str = ''  # why the last try failed


class FrameQueue(Generic[T]):
    """Items waiting for the frame chain, oldest first: at most ``size``, each ``wait_ns``.

    ``process`` tries each in order: ``attempt(item)``'s result goes to ``ready``; a
    ``FrameError`` keeps it waiting (``EXPIRED`` after ``wait_ns``, ``TOO_OLD`` at once for an
    ``ExtrapolationError.before``), ``NeverReady`` drops it as ``BAD``.
    """

    def __init__(self, size: int, wait_ns: int) -> None:
        if size < 1:
            raise ValueError(f'size must be >= 1, got {size}')
        self.size = int(size)
        self.wait_ns = int(wait_ns)
        self._entries: deque[_Entry[T]] = deque()

    def __len__(self) -> int:
        """Items waiting."""
        return len(self._entries)

    def clear(self) -> None:
        """Forget every waiting item (a clock jump: their times are of another time line)."""
        self._entries.clear()

    def push(self, item: T, since_ns: int) -> tuple[T, str] | None:
        """Queue ``item``, waiting from ``since_ns``; the oldest and its last error if full."""
        self._entries.append(_Entry(item, int(since_ns)))
        if len(self._entries) <= self.size:
            return None
        old = self._entries.popleft()
        return old.item, old.error

    def process(self, now_ns: int, attempt: Callable[[T], R], ready: Callable[[T, R], None],
                drop: Callable[[T, str, Exception], None]) -> None:
        """Try every waiting item (see the class); the ones still waiting stay, in order."""
        waiting: deque[_Entry[T]] = deque()
        entries, self._entries = self._entries, waiting
        for entry in entries:
            try:
                result = attempt(entry.item)
            except NeverReady as exc:
                drop(entry.item, BAD, exc)
                continue
            except FrameError as exc:
                if isinstance(exc, ExtrapolationError) and exc.before:
                    drop(entry.item, TOO_OLD, exc)
                elif now_ns - entry.since_ns >= self.wait_ns:
                    drop(entry.item, EXPIRED, exc)
                else:
                    entry.error = str(exc)
                    waiting.append(entry)
                continue
            ready(entry.item, result)
