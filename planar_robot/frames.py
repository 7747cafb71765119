"""A small frame graph with time-stamped SE(2) links, as tf2 keeps them (numpy only, no ROS).

Each link ``parent -> child`` holds ``child2parent``; frames form a tree. A static link holds
for all time, a dynamic one is interpolated between the samples around the stamp
(``se2.interpolate``, ``'arc'`` or tf2's ``'linear'``). Stamps are int ns. One stamp runs on
Python floats, an array of stamps is vectorized; chains compose as ``se2.Rigid``.
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planar_robot._typing import SECOND_NS, Array, seconds
from planar_robot.se2 import (
    INTERPOLATIONS,
    RIGID_IDENTITY,
    Rigid,
    Segment,
    along_one,
    along_segments,
    check_pose,
    compose_rigid,
    invert_rigid,
    rigid,
    segment_one,
)

__all__ = [
    'ConnectivityError', 'ExtrapolationError', 'FrameError', 'FrameGraph', 'FrameLoopError',
    'UnknownFrameError',
]


class FrameError(ValueError):
    """Base of the frame graph's errors."""


class UnknownFrameError(FrameError):
    """A frame the graph has never heard of."""


class ConnectivityError(FrameError):
    """Two known frames in different trees: no chain joins them (tf2's ConnectivityException)."""


class FrameLoopError(FrameError):
    """A link that would close a loop (frames must form a tree)."""


class ExtrapolationError(FrameError):
    """A stamp outside a dynamic link's samples by more than the tolerance.

    ``before``: it precedes the first sample, so the history will never cover it.
    """

    def __init__(self, message: str, parent: str, child: str, before: bool = False) -> None:
        super().__init__(message)
        self.parent = parent
        self.child = child
        self.before = before


@dataclass
class _Link:
    parent: str
    child: str
    static: bool
    stamps: list[int] = field(default_factory=list)
    poses: list[tuple[float, float, float]] = field(default_factory=list)
    """``child2parent`` as (x, y, theta) at each stamp, in stamp order."""
    segments: list[Segment] = field(default_factory=list)
    """``se2.segment_one`` of samples i and i + 1, made once when either arrives."""


_Step = _Link | Rigid  # a dynamic link, or a run of static links composed once (lower2upper)
_Plan = tuple[tuple[_Step, ...], tuple[_Step, ...]]
"""The steps up from the source and from the target to their common ancestor, bottom first."""


class FrameGraph:
    """Time-stamped links between named frames, each keeping ``history_ns`` of samples.

    Looked up to ``tolerance_ns`` past its first/last sample (holding it). A sample older
    than ``history_ns`` before the newest (a bag looped) restarts the link's history.
    """

    def __init__(self, history_ns: int = 10 * SECOND_NS, tolerance_ns: int = 0,
                 interpolation: str = 'arc') -> None:
        if history_ns <= 0:
            raise ValueError(f'history_ns must be > 0, got {history_ns}')
        if tolerance_ns < 0:
            raise ValueError(f'tolerance_ns must be >= 0, got {tolerance_ns}')
        if interpolation not in INTERPOLATIONS:
            raise ValueError(f'interpolation must be one of {INTERPOLATIONS}, '
                             f'got {interpolation!r}')
        self.history_ns = int(history_ns)
        self.tolerance_ns = int(tolerance_ns)
        self.interpolation = interpolation
        self._links: dict[str, _Link] = {}
        self._plans: dict[tuple[str, str], _Plan] = {}
        """(target, source) -> its chains; cleared when the tree or a static value changes."""

    @property
    def frames(self) -> set[str]:
        """Every frame named by a link, as parent or child."""
        return set(self._links) | {link.parent for link in self._links.values()}

    def parent_of(self, child: str) -> str | None:
        """The parent frame of ``child``, or None for a root or unknown frame."""
        link = self._links.get(child)
        return None if link is None else link.parent

    def set_transform(self, parent: str, child: str, stamp_ns: int, pose: ArrayLike,
                      static: bool = False) -> bool:
        """Add ``child``'s pose [x, y, theta] in ``parent``; True if it restarted the history.

        Raises ``FrameLoopError`` for a loop, ``ValueError`` for a bad pose or frame id.
        """
        if not parent or not child:
            raise ValueError(f'frame ids must be non-empty, got {parent!r} -> {child!r}')
        if parent == child:
            raise FrameLoopError(f'a frame cannot be its own parent: {parent!r}')
        p = check_pose(pose)
        if p.shape != (3,):
            raise ValueError(f'pose must be one [x, y, theta], got shape {p.shape}')
        sample = (float(p[0]), float(p[1]), float(p[2]))
        link = self._links.get(child)
        if link is None or link.parent != parent or link.static != static:
            self._check_no_loop(parent, child)
            link = _Link(parent=parent, child=child, static=static)
            self._links[child] = link
            self._plans.clear()
        if static:
            if link.poses != [sample]:
                self._plans.clear()
            link.stamps, link.poses = [int(stamp_ns)], [sample]
            return False
        return self._insert(link, int(stamp_ns), sample)

    def _insert(self, link: _Link, stamp: int, pose: tuple[float, float, float]) -> bool:
        restarted = False
        if link.stamps and stamp < link.stamps[-1] - self.history_ns:
            link.stamps, link.poses, link.segments = [], [], []
            restarted = True
        if not link.stamps or stamp > link.stamps[-1]:  # the usual case: a newer sample
            link.stamps.append(stamp)
            link.poses.append(pose)
            if len(link.poses) > 1:
                link.segments.append(segment_one(link.poses[-2], pose))
        else:
            i = bisect_left(link.stamps, stamp)
            if link.stamps[i] == stamp:
                link.poses[i] = pose
            else:
                link.stamps.insert(i, stamp)
                link.poses.insert(i, pose)
                link.segments.insert(i, segment_one(pose, pose))  # made just below
            for k in (i - 1, i):  # the segments on either side of sample i
                if 0 <= k < len(link.poses) - 1:
                    link.segments[k] = segment_one(link.poses[k], link.poses[k + 1])
        if link.stamps[0] < link.stamps[-1] - self.history_ns:
            cut = bisect_left(link.stamps, link.stamps[-1] - self.history_ns)
            del link.stamps[:cut], link.poses[:cut], link.segments[:cut]
        return restarted

    def clear(self, keep_static: bool = False) -> None:
        """Forget every link (``keep_static``: the dynamic ones only, as after a time jump)."""
        if keep_static:
            for child in [c for c, link in self._links.items() if not link.static]:
                del self._links[child]
        else:
            self._links.clear()
        self._plans.clear()

    def _check_no_loop(self, parent: str, child: str) -> None:
        frame: str | None = parent
        while frame is not None:
            if frame == child:
                raise FrameLoopError(f'link {parent!r} -> {child!r} would close a loop')
            frame = self.parent_of(frame)

    def _path_to_root(self, frame: str) -> list[str]:
        if frame not in self.frames:
            known = ', '.join(sorted(self.frames)) or 'none yet'
            raise UnknownFrameError(f'unknown frame {frame!r} (known: {known})')
        path = [frame]
        while (parent := self.parent_of(path[-1])) is not None:
            path.append(parent)
        return path

    def time_range(self, child: str) -> tuple[int, int] | None:
        """(first, last) sample stamps of ``child``'s dynamic link; None for static or unknown."""
        link = self._links.get(child)
        if link is None or link.static or not link.stamps:
            return None
        return link.stamps[0], link.stamps[-1]

    def _plan(self, target: str, source: str) -> _Plan:
        """The chains up from ``source`` and from ``target`` to their common ancestor."""
        key = (target, source)
        plan = self._plans.get(key)
        if plan is None:
            up = self._path_to_root(source)
            down = self._path_to_root(target)
            if up[-1] != down[-1]:
                raise ConnectivityError(f'{source!r} and {target!r} are not connected '
                                        f'(roots {up[-1]!r} and {down[-1]!r})')
            common = next(f for f in up if f in set(down))
            plan = (self._steps(up[:up.index(common)]), self._steps(down[:down.index(common)]))
            self._plans[key] = plan
        return plan

    def _steps(self, children: list[str]) -> tuple[_Step, ...]:
        """The links of ``children`` (bottom first), each run of static ones composed once."""
        steps: list[_Step] = []
        run: Rigid | None = None
        for child in children:
            link = self._links[child]
            if not link.static:
                if run is not None:
                    steps.append(run)
                    run = None
                steps.append(link)
                continue
            link2parent = rigid(*link.poses[0])
            run = link2parent if run is None else compose_rigid(link2parent, run)
        if run is not None:
            steps.append(run)
        return tuple(steps)

    def lookup(self, target: str, source: str, stamp_ns: ArrayLike) -> Array:
        """``source2target`` at ``stamp_ns``: (3, 3) for one stamp, (M, 3, 3) for an array.

        Raises ``UnknownFrameError``, ``ConnectivityError`` or ``ExtrapolationError``.
        """
        up, down = self._plan(target, source)
        if isinstance(stamp_ns, (int, np.integer)) or np.ndim(stamp_ns) == 0:
            stamp = int(stamp_ns)  # type: ignore[arg-type]
            q, t = self._relative(up, down, self._rigid_one, stamp)
            c, s = q.real, q.imag
            return np.array((c, -s, t.real, s, c, t.imag, 0.0, 0.0, 1.0)).reshape(3, 3)
        stamps = np.asarray(stamp_ns, dtype=np.int64)
        if stamps.ndim != 1 or stamps.size == 0:
            raise ValueError(f'stamps must be one stamp or a non-empty (M,) array, '
                             f'got shape {stamps.shape}')
        q, t = self._relative(up, down, self._rigids, stamps)
        out = np.zeros((stamps.size, 3, 3))
        out[:, 0, 0] = out[:, 1, 1] = np.real(q)
        out[:, 1, 0] = np.imag(q)
        out[:, 0, 1] = -out[:, 1, 0]
        out[:, 0, 2] = np.real(t)
        out[:, 1, 2] = np.imag(t)
        out[:, 2, 2] = 1.0
        return out

    def _relative(self, up: tuple[_Step, ...], down: tuple[_Step, ...],
                  at: Callable[[_Link, Any], Rigid], stamps: Any) -> Rigid:
        """``source2target = target2common^-1 source2common``: dynamic links ``at(stamps)``."""
        source2common = _chain(up, at, stamps)
        if not down:
            return source2common
        return compose_rigid(invert_rigid(_chain(down, at, stamps)), source2common)

    def _rigid_one(self, link: _Link, stamp: int) -> Rigid:
        """``child2parent`` of a dynamic link at one stamp, as Python complex numbers."""
        stamps = link.stamps
        j = bisect_right(stamps, stamp)
        if 0 < j < len(stamps):
            t0 = stamps[j - 1]
            return rigid(*along_one(link.segments[j - 1], (stamp - t0) / (stamps[j] - t0),
                                    self.interpolation))
        self._check_covered(link, stamp, stamp)
        return rigid(*(link.poses[0] if j == 0 else link.poses[-1]))

    def _rigids(self, link: _Link, stamps: NDArray[np.int64]) -> Rigid:
        """``child2parent`` of a dynamic link at each stamp, as ``(M,)`` complex arrays."""
        first, last = int(stamps.min()), int(stamps.max())
        self._check_covered(link, first, last)
        # Only the samples around [first, last]: a scan's beams span a few of them.
        lo = max(bisect_right(link.stamps, first) - 1, 0)
        hi = min(bisect_left(link.stamps, last) + 1, len(link.stamps))
        if hi - lo == 1:
            pose = np.broadcast_to(np.array(link.poses[lo]), (stamps.size, 3))
        else:
            times = np.array(link.stamps[lo:hi], dtype=np.int64)
            s = np.minimum(np.maximum(stamps, times[0]), times[-1])
            # s >= times[0]: j (the segment of each stamp) is in 0 .. W - 2.
            j = np.minimum(np.searchsorted(times, s, side='right'), hi - lo - 1) - 1
            t0 = times.take(j)
            table = np.array(link.segments[lo:hi - 1])
            pose = along_segments(table.take(j, axis=0), (s - t0) / (times.take(j + 1) - t0),
                                  self.interpolation)
        q = np.empty(stamps.size, dtype=np.complex128)
        q.real = np.cos(pose[:, 2])
        q.imag = np.sin(pose[:, 2])
        t = np.empty(stamps.size, dtype=np.complex128)
        t.real = pose[:, 0]
        t.imag = pose[:, 1]
        return q, t

    def _check_covered(self, link: _Link, first: int, last: int) -> None:
        """Raise ``ExtrapolationError`` if [first, last] leaves the samples + tolerance."""
        lo, hi = link.stamps[0], link.stamps[-1]
        if first >= lo - self.tolerance_ns and last <= hi + self.tolerance_ns:
            return
        bad = first if first < lo - self.tolerance_ns else last
        side = 'before the first' if bad < lo else 'after the last'
        raise ExtrapolationError(
            f'{link.parent!r} -> {link.child!r} is unknown at {seconds(bad)} s: '
            f'{seconds(abs(bad - (lo if bad < lo else hi)))} s {side} sample '
            f'(samples cover {seconds(lo)} s .. {seconds(hi)} s)', link.parent, link.child,
            before=first < lo)


def _chain(steps: tuple[_Step, ...], at: Callable[[_Link, Any], Rigid], stamps: Any) -> Rigid:
    """``bottom2top`` of a chain (steps bottom first), dynamic links ``at(link, stamps)``."""
    out = RIGID_IDENTITY
    for step in steps:
        out = compose_rigid(at(step, stamps) if isinstance(step, _Link) else step, out)
    return out
