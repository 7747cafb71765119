"""A one-line progress status: rewritten in place on a TTY, logged periodically otherwise."""

from __future__ import annotations

import sys
import time
from typing import TextIO


def human_bytes(n: float) -> str:
    """``n`` bytes as B/KiB/MiB/GiB with 1 decimal."""
    for unit in ('B', 'KiB', 'MiB'):
        if abs(n) < 1024:
            return f'{n:.0f} {unit}' if unit == 'B' else f'{n:.1f} {unit}'
        n /= 1024
    return f'{n:.1f} GiB'


class StatusLine:
    """Show a status at most every ``period`` s (on a TTY every ``tty_period``, in place)."""

    def __init__(self, stream: TextIO | None = None, period: float = 5.0,
                 tty_period: float = 0.2) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, 'isatty', lambda: False)())
        self.period = tty_period if self.tty else period
        self._last = 0.0
        self._width = 0

    def due(self, now: float) -> bool:
        """True when the next ``show`` would print at ``time.monotonic()`` ``now``."""
        return now - self._last >= self.period

    def show(self, message: str, force: bool = False) -> None:
        """Print ``message`` (in place on a TTY) if due or ``force``."""
        now = time.monotonic()
        if not force and not self.due(now):
            return
        self._last = now
        if self.tty:
            pad = max(0, self._width - len(message))
            self.stream.write('\r' + message + ' ' * pad)
            self._width = len(message)
        else:
            self.stream.write(message + '\n')
        self.stream.flush()

    def end(self) -> None:
        """Finish the in-place line (newline on a TTY)."""
        if self.tty and self._width:
            self.stream.write('\n')
            self.stream.flush()
            self._width = 0
