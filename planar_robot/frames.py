"""A small frame graph with time-stamped SE(2) links, as tf2 keeps them (numpy only, no ROS).

Each link is ``parent -> child`` and holds ``child2parent`` (the child's pose in the parent).
Frames form a tree; ``lookup(target, source, stamp)`` returns ``source2target`` composed
along the chain in either direction. A dynamic link is interpolated between its two samples
nearest the stamp (linear in x and y, shortest arc in yaw); a static link holds for all time.

Stamps are integer nanoseconds (ROS time), so interpolation at 1.7e9 s loses nothing.
"""

from __future__ import annotations

from bisect import bisect_left
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planar_robot._typing import SECOND_NS, Array
from planar_robot.se2 import check_pose, invert, pose_to_matrix, wrap_angle

__all__ = ['ExtrapolationError', 'FrameError', 'FrameGraph', 'FrameLoopError', 'UnknownFrameError']


class FrameError(ValueError):
    """Base of the frame graph's errors."""


class UnknownFrameError(FrameError):
    """A frame the graph has never heard of, or two frames in different trees."""


class FrameLoopError(FrameError):
    """A link that would close a loop (frames must form a tree)."""


class ExtrapolationError(FrameError):
    """A stamp outside a dynamic link's samples by more than the tolerance."""

    def __init__(self, message: str, parent: str, child: str) -> None:
        super().__init__(message)
        self.parent = parent
        self.child = child


@dataclass
class _Link:
    parent: str
    static: bool
    stamps: list[int] = field(default_factory=list)
    poses: list[Array] = field(default_factory=list)
    _cache: tuple[NDArray[np.int64], Array] | None = None
    matrix: Array | None = None
    """A static link's ``child2parent`` (3, 3), computed once."""

    def arrays(self) -> tuple[NDArray[np.int64], Array]:
        if self._cache is None:
            self._cache = (np.asarray(self.stamps, dtype=np.int64), np.vstack(self.poses))
        return self._cache


class FrameGraph:
    """Time-stamped links between named frames, with bounded history.

    ``history_ns``: how far back a dynamic link keeps samples (default 10 s).
    ``tolerance_ns``: how far past its first/last sample a link may be looked up, holding
    that sample (default 0: no extrapolation at all).
    A sample older than the newest by more than ``history_ns`` means time went backwards
    (a bag looped, /clock was reset): the link's history restarts from it.
    """

    def __init__(self, history_ns: int = 10 * SECOND_NS, tolerance_ns: int = 0) -> None:
        if history_ns <= 0:
            raise ValueError(f'history_ns must be > 0, got {history_ns}')
        if tolerance_ns < 0:
            raise ValueError(f'tolerance_ns must be >= 0, got {tolerance_ns}')
        self.history_ns = int(history_ns)
        self.tolerance_ns = int(tolerance_ns)
        self._links: dict[str, _Link] = {}
        self._paths: dict[tuple[str, str], tuple[list[str], list[str]]] = {}
        """(target, source) -> the links (children) up from each to their common ancestor."""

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
        """Add ``child``'s pose [x, y, theta] in ``parent`` at ``stamp_ns``.

        Returns True when the sample restarted the link's history (time went backwards).
        Raises ``FrameLoopError`` for a link that would make a loop, ``ValueError`` for a
        non-finite pose or an empty or self-referencing frame id.
        """
        if not parent or not child:
            raise ValueError(f'frame ids must be non-empty, got {parent!r} -> {child!r}')
        if parent == child:
            raise FrameLoopError(f'a frame cannot be its own parent: {parent!r}')
        p = check_pose(pose)
        if p.shape != (3,):
            raise ValueError(f'pose must be one [x, y, theta], got shape {p.shape}')
        link = self._links.get(child)
        if link is None or link.parent != parent or link.static != static:
            self._check_no_loop(parent, child)
            link = _Link(parent=parent, static=static)
            self._links[child] = link
            self._paths.clear()
        link._cache = None
        if static:
            link.stamps, link.poses = [int(stamp_ns)], [p]
            link.matrix = pose_to_matrix(*p)
            return False
        return self._insert(link, int(stamp_ns), p)

    def _insert(self, link: _Link, stamp: int, pose: Array) -> bool:
        restarted = False
        if link.stamps and stamp < link.stamps[-1] - self.history_ns:
            link.stamps, link.poses = [], []
            restarted = True
        i = bisect_left(link.stamps, stamp)
        if i < len(link.stamps) and link.stamps[i] == stamp:
            link.poses[i] = pose
        else:
            link.stamps.insert(i, stamp)
            link.poses.insert(i, pose)
        cut = bisect_left(link.stamps, link.stamps[-1] - self.history_ns)
        if cut:
            del link.stamps[:cut], link.poses[:cut]
        return restarted

    def clear(self) -> None:
        """Forget every link."""
        self._links.clear()
        self._paths.clear()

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

    def _link_matrix(self, child: str, stamps: NDArray[np.int64]) -> Array:
        """``child2parent`` at each stamp: ``(M, 3, 3)``, or ``(3, 3)`` for a static link."""
        link = self._links[child]
        if link.matrix is not None:
            return link.matrix
        times, poses = link.arrays()
        lo, hi = int(times[0]), int(times[-1])
        first, last = int(stamps.min()), int(stamps.max())
        if first < lo - self.tolerance_ns or last > hi + self.tolerance_ns:
            bad = first if first < lo - self.tolerance_ns else last
            side = 'before the first' if bad < lo else 'after the last'
            raise ExtrapolationError(
                f'{link.parent!r} -> {child!r} is unknown at {_fmt(bad)}: '
                f'{_fmt(abs(bad - (lo if bad < lo else hi)))} {side} sample '
                f'(samples cover {_fmt(lo)} .. {_fmt(hi)})', link.parent, child)
        if len(times) == 1:
            pose = np.broadcast_to(poses[0], (stamps.size, 3))
        else:
            s = np.minimum(np.maximum(stamps, lo), hi)
            j = np.searchsorted(times, s, side='right')
            j = np.minimum(np.maximum(j, 1), len(times) - 1)
            t0, t1 = times[j - 1], times[j]
            frac = (s - t0) / (t1 - t0)
            p0, p1 = poses[j - 1], poses[j]
            pose = p0 + frac[:, None] * (p1 - p0)
            pose[:, 2] = p0[:, 2] + frac * wrap_angle(p1[:, 2] - p0[:, 2])
        return pose_to_matrix(pose[:, 0], pose[:, 1], pose[:, 2])

    def _chains(self, target: str, source: str) -> tuple[list[str], list[str]]:
        """The links up from ``source`` and from ``target`` to their common ancestor."""
        key = (target, source)
        if key not in self._paths:
            up = self._path_to_root(source)
            down = self._path_to_root(target)
            if up[-1] != down[-1]:
                raise UnknownFrameError(f'{source!r} and {target!r} are not connected '
                                        f'(roots {up[-1]!r} and {down[-1]!r})')
            common = next(f for f in up if f in set(down))
            self._paths[key] = (up[:up.index(common)], down[:down.index(common)])
        return self._paths[key]

    def lookup(self, target: str, source: str, stamp_ns: ArrayLike) -> Array:
        """``source2target`` at ``stamp_ns``: (3, 3) for one stamp, (M, 3, 3) for an array.

        Raises ``UnknownFrameError`` or ``ExtrapolationError`` (both ``FrameError``).
        """
        stamps = np.atleast_1d(np.asarray(stamp_ns, dtype=np.int64))
        up, down = self._chains(target, source)
        source2common: Array = np.eye(3)
        for child in up:
            source2common = self._link_matrix(child, stamps) @ source2common
        target2common: Array = np.eye(3)
        for child in down:
            target2common = self._link_matrix(child, stamps) @ target2common
        out = invert(target2common) @ source2common if down else source2common
        if np.ndim(stamp_ns) == 0:
            return out if out.ndim == 2 else out[0]
        return np.broadcast_to(out, (stamps.size, 3, 3)).copy() if out.ndim == 2 else out

    def can_transform(self, target: str, source: str, stamp_ns: ArrayLike) -> bool:
        """True when ``lookup`` would succeed."""
        try:
            self.lookup(target, source, stamp_ns)
        except FrameError:
            return False
        return True


def _fmt(ns: int) -> str:
    return f'{ns / SECOND_NS:.9f} s'
