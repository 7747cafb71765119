"""A simulated clock's arithmetic (no ROS): pacing, keep-up gates, and wall -> sim mapping.

``ClockPacer``: ``start`` plus wall time times ``real_time_factor``, on a ``step`` grid, never
past the end or the lowest gate. A gate ``odom:0.05`` holds the clock at most 0.05 s ahead of
the newest stamp on ``odom``, ``wheel_cmd:-0.25`` 0.25 s behind it. Held back, the pacing
restarts where it stands: the clock never races to make up lost time. ``SimTimeline`` maps a
receive (wall) time to the sim time ``/clock`` showed then (``bag_record --use-sim-time``).
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
import math
import struct

from planar_robot._typing import SECOND_NS

__all__ = ['ClockPacer', 'Gate', 'GateSpecError', 'SimTimeline', 'gates_limit',
           'header_stamp_ns', 'parse_gate']


class GateSpecError(ValueError):
    """A ``keep_up_with`` entry that is not ``topic`` or ``topic:seconds``."""


@dataclass
class Gate:
    """One topic the clock keeps up with: at most ``lead_ns`` ahead of its newest stamp."""

    topic: str
    lead_ns: int  # signed: > 0 the clock may run ahead of the newest stamp, < 0 it stays behind it
    newest_ns: int | None = None  # newest header stamp seen (None: none yet)
    since_ns: int | None = None  # clock time when publishers appeared, before any message
    stalled_since: float | None = None  # wall time (s) since it held the clock still
    passed: bool = False  # held the clock too long: no limit until its next message

    def limit(self, active: bool, now_ns: int) -> int | None:
        """The highest time the clock may publish (None: no limit), ``active``: has publishers.

        Before the first message: where the clock stood when publishers appeared, plus a
        positive lead (a node that has yet to speak is not outrun).
        """
        if not active:
            self.since_ns = self.stalled_since = None
            self.passed = False
            return None
        if self.newest_ns is None:
            if self.since_ns is None:
                self.since_ns = now_ns
            return self.since_ns + max(self.lead_ns, 0)
        return self.newest_ns + self.lead_ns

    def saw(self, stamp_ns: int) -> None:
        """A message stamped ``stamp_ns`` arrived."""
        if self.newest_ns is None or stamp_ns > self.newest_ns:
            self.newest_ns = stamp_ns
            self.stalled_since, self.passed = None, False


def gates_limit(gates: Sequence[Gate], active: Sequence[bool], now_ns: int, wall_s: float,
                timeout_s: float = 0.0) -> tuple[int | None, list[Gate]]:
    """The lowest limit of ``gates`` (None: none holds) and the gates passed over just now.

    ``active[i]``: gate i's topic has publishers; ``wall_s`` monotonic. A gate that held the
    clock still for ``timeout_s`` (> 0) wall s without a new message is passed over until
    its next one, so a silent node stops holding the clock.
    """
    lowest: int | None = None
    passed: list[Gate] = []
    for gate, is_active in zip(gates, active, strict=True):
        limit = gate.limit(is_active, now_ns)
        if limit is None or gate.passed:
            continue
        if timeout_s > 0.0 and limit <= now_ns:
            if gate.stalled_since is None:
                gate.stalled_since = wall_s
            elif wall_s - gate.stalled_since >= timeout_s:
                gate.passed = True
                passed.append(gate)
                continue
        else:
            gate.stalled_since = None
        lowest = limit if lowest is None else min(lowest, limit)
    return lowest, passed


def parse_gate(spec: str) -> Gate:
    """``'odom'`` (lead 0) or ``'odom:0.05'`` / ``'wheel_cmd:-0.25'`` (lead in s) -> ``Gate``."""
    topic, sep, lead = spec.partition(':')
    topic = topic.strip()
    if not topic or any(c.isspace() for c in topic):
        raise GateSpecError(f'{spec!r}: expected topic or topic:seconds')
    try:
        seconds = float(lead) if sep else 0.0
    except ValueError:
        raise GateSpecError(f'{spec!r}: {lead!r} is not a number of seconds') from None
    if not math.isfinite(seconds) or abs(seconds) > 3600.0:
        raise GateSpecError(f'{spec!r}: the lead must be finite, within +-3600 s')
    return Gate(topic, round(seconds * SECOND_NS))


def header_stamp_ns(raw: bytes) -> int:
    """Stamp (ns) of a CDR message that starts with a ``Header`` or is a ``Clock``.

    Raises ``ValueError`` for fewer than 12 bytes.
    """
    if len(raw) < 12:
        raise ValueError(f'{len(raw)} bytes: too short for a stamp')
    order = '<' if raw[1] & 1 else '>'
    sec, nanosec = struct.unpack_from(order + 'iI', raw, 4)
    return sec * SECOND_NS + nanosec


class ClockPacer:
    """The times a clock source publishes from ``start_ns`` (``duration_ns`` 0: no end).

    ``factor`` 0: as fast as the gates allow (one step per publish without a gate).
    """

    def __init__(self, start_ns: int, step_ns: int, factor: float, duration_ns: int = 0,
                 ) -> None:
        if step_ns <= 0:
            raise ValueError(f'step must be > 0 ns, got {step_ns}')
        if not (math.isfinite(factor) and factor >= 0.0):
            raise ValueError(f'real_time_factor must be a finite number >= 0, got {factor}')
        if duration_ns < 0:
            raise ValueError(f'duration must be >= 0, got {duration_ns} ns')
        self.step_ns = int(step_ns)
        self.factor = float(factor)
        self.start_ns = int(start_ns)
        self.end_ns = self.start_ns + int(duration_ns) if duration_ns else None
        self.now_ns = self.start_ns
        self._anchor: tuple[int, int] | None = None  # (wall, sim) ns paced from; None: restart

    @property
    def finished(self) -> bool:
        """True once the clock stands at its end."""
        return self.end_ns is not None and self.now_ns >= self.end_ns

    def hold(self) -> None:
        """Paused: the pacing starts again from the current time at the next ``advance``."""
        self._anchor = None

    def advance(self, wall_ns: int, limit_ns: int | None = None) -> int:
        """The time to publish at wall time ``wall_ns`` (never back), at most ``limit_ns``."""
        if self._anchor is None:
            self._anchor = (wall_ns, self.now_ns)
        wall0, sim0 = self._anchor
        if self.factor > 0.0:
            target = sim0 + int((wall_ns - wall0) * self.factor)
        elif limit_ns is not None:  # as fast as the gates allow: straight to the limit
            target = limit_ns
        else:
            target = self.now_ns + self.step_ns
        target = self.start_ns + (target - self.start_ns) // self.step_ns * self.step_ns
        held = False
        for bound in (limit_ns, self.end_ns):
            if bound is not None and target > bound:
                target, held = bound, True
        if target <= self.now_ns:
            target, held = self.now_ns, held or target < self.now_ns
        self.now_ns = target
        if held:  # count again from here, from now
            self._anchor = (wall_ns, target)
        return self.now_ns


class SimTimeline:
    """Wall -> sim time from ``/clock`` messages and their receive (wall) times."""

    def __init__(self, keep: int = 100_000) -> None:
        self._wall: deque[int] = deque(maxlen=keep)
        self._sim: deque[int] = deque(maxlen=keep)

    def __len__(self) -> int:
        """Number of clock samples kept."""
        return len(self._wall)

    def add(self, wall_ns: int, sim_ns: int) -> None:
        """The clock showed ``sim_ns`` from ``wall_ns`` on (out-of-order samples are dropped)."""
        if self._wall and wall_ns < self._wall[-1]:
            return
        self._wall.append(wall_ns)
        self._sim.append(sim_ns)

    def sim_at(self, wall_ns: int) -> int | None:
        """The sim time the clock showed at ``wall_ns`` (None before the first sample)."""
        if self._wall and wall_ns >= self._wall[-1]:
            return self._sim[-1]
        k = bisect_right(self._wall, wall_ns) - 1
        return None if k < 0 else self._sim[k]

    def wall_at(self, sim_ns: int) -> int | None:
        """The wall time the clock first showed ``sim_ns`` or later (None: not yet)."""
        k = bisect_left(self._sim, sim_ns)
        return None if k == len(self._sim) else self._wall[k]

    def forget(self, before_wall_ns: int) -> None:
        """Drop the samples older than the one in effect at ``before_wall_ns``."""
        while len(self._wall) > 1 and self._wall[1] <= before_wall_ns:
            self._wall.popleft()
            self._sim.popleft()
