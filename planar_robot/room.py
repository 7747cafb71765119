"""A planar room as wall segments, and a vectorized ray caster (numpy + PyYAML, no ROS).

A ray ``o + t d`` hits a segment ``a + s e`` (``0 <= s <= 1``) at ``t = c(w, e) / c(d, e)``,
``s = c(w, d) / c(d, e)``, with ``w = a - o`` and ``c(u, v) = u_x v_y - u_y v_x``; a ray
parallel to a segment never hits it. YAML layout (``data/room.yaml``), in the room's frame
placed at ``pose`` in the world (default: the identity)::

    name: lab_room
    frame: odom                 # the world frame's name
    pose: [5.0, -7.0, -0.785]   # [x m, y m, yaw rad]
    walls:                      # segments [[x1, y1], [x2, y2]], m
      - [[-9.55, 1.16], [2.0, 1.16]]
    boxes:                      # center [x, y] m, size [sx, sy] m, yaw rad
      - {center: [-1.5, -6.9], size: [0.8, 0.8], yaw: 0.0}
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planar_robot import yaml_file
from planar_robot._typing import Array
from planar_robot.se2 import pose_to_matrix, transform_points

__all__ = ['RayCaster', 'Room', 'box_segments', 'cast_rays', 'distance_to_segments',
           'load_room', 'segment_distances']


_PARALLEL_EPS = 1e-12  # |c(d, e)| / |e| below this: the ray is parallel to the segment (no hit)
CHUNK = 1 << 15  # rays x segments a RayCaster works on at once (temporaries in cache)
CULL_ABOVE = 64  # segments above which RayCaster.cast with a finite max_range culls the far ones


@dataclass(frozen=True)
class Room:
    """A room: ``segments`` ``(K, 2, 2)`` (segment k from ``[k, 0]`` to ``[k, 1]``, world m)."""

    segments: Array
    name: str = 'room'
    frame: str = 'odom'

    def cast(self, laser2world: ArrayLike, angles: ArrayLike) -> Array:
        """``(N,)`` ranges (m, ``inf``: no hit) of beams at ``angles`` from ``laser2world``."""
        T = np.asarray(laser2world, dtype=np.float64)
        if T.shape != (3, 3):
            raise ValueError(f'laser2world must be a (3, 3) transform, got shape {T.shape}')
        a = np.asarray(angles, dtype=np.float64).reshape(-1) + np.arctan2(T[1, 0], T[0, 0])
        return self.caster.cast(T[:2, 2], np.stack([np.cos(a), np.sin(a)], axis=-1))

    @functools.cached_property
    def caster(self) -> RayCaster:
        """A ``RayCaster`` over the room's segments (made once)."""
        return RayCaster(self.segments)

    def distance(self, points: ArrayLike) -> Array:
        """``(M,)`` distance (m) of ``(M, 2)`` world points to the nearest segment."""
        return distance_to_segments(self.segments, points)

    def hit_points(self, laser2world: ArrayLike, angles: ArrayLike, range_min: float = 0.0,
                   range_max: float = math.inf) -> Array:
        """``(N, 2)`` points (m, world) where beams at ``angles`` (rad) meet the walls.

        ``laser2world`` (3, 3) or one per beam; no hit within ``[range_min, range_max]``: NaN.
        """
        T = np.asarray(laser2world, dtype=np.float64)
        a = np.atleast_1d(np.asarray(angles, dtype=np.float64))
        if T.shape != (3, 3) and T.shape != (a.size, 3, 3):
            raise ValueError(f'laser2world must be (3, 3) or ({a.size}, 3, 3) for {a.size} '
                             f'angles, got shape {T.shape}')
        origins = T[..., :2, 2]
        heading = np.arctan2(T[..., 1, 0], T[..., 0, 0]) + a
        r = cast_rays(self.segments, origins, heading)
        r = np.where(np.isfinite(r) & (r >= range_min) & (r <= range_max), r, np.nan)
        return origins + r[:, None] * np.stack([np.cos(heading), np.sin(heading)], axis=-1)


def box_segments(center: ArrayLike, size: ArrayLike, yaw: float = 0.0) -> Array:
    """The four sides ``(4, 2, 2)`` of a [sx, sy] (m) rectangle at ``center`` turned by ``yaw``."""
    c = np.asarray(center, dtype=np.float64)
    sx, sy = np.asarray(size, dtype=np.float64)
    half = 0.5 * np.array([[-sx, -sy], [sx, -sy], [sx, sy], [-sx, sy]])
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    corners = half @ rot.T + c
    return np.stack([corners, np.roll(corners, -1, axis=0)], axis=1)


class RayCaster:
    """Casts rays against fixed segments ``(K, 2, 2)`` (m); per-segment terms made once."""

    def __init__(self, segments: ArrayLike) -> None:
        seg = np.asarray(segments, dtype=np.float64).reshape(-1, 2, 2)
        if seg.shape[0] == 0 or not np.all(np.isfinite(seg)):
            raise ValueError(f'segments must be a non-empty finite (K, 2, 2) array, '
                             f'got shape {seg.shape}')
        self.segments = seg
        a = seg[:, 0, :]
        e = seg[:, 1, :] - a
        self._e_perp = np.stack([e[:, 1], -e[:, 0]], axis=-1)  # (K, 2): d @ e_perp = c(d, e)
        self._a_perp = np.stack([-a[:, 1], a[:, 0]], axis=-1)  # (K, 2): d @ a_perp = c(a, d)
        self._c_ae = (a[:, 0] * e[:, 1] - a[:, 1] * e[:, 0])[:, None]
        self._parallel = (_PARALLEL_EPS * np.linalg.norm(e, axis=-1))[:, None]

    def cast(self, origins: ArrayLike, directions: ArrayLike,
             max_range: float = math.inf) -> Array:
        """``(N,)`` distance (m) along each ray to the first segment it hits (``inf``: none).

        ``origins`` ``(2,)`` or ``(N, 2)``, ``directions`` ``(N, 2)`` unit vectors. Above
        ``CULL_ABOVE`` segments a hit beyond a finite ``max_range`` may come back ``inf``.
        """
        d = np.asarray(directions, dtype=np.float64)
        if d.ndim != 2 or d.shape[1] != 2:
            raise ValueError(f'directions must have shape (N, 2), got {d.shape}')
        o = np.asarray(origins, dtype=np.float64)
        if o.shape != (2,) and o.shape != d.shape:
            raise ValueError(f'origins must be (2,) or {d.shape}, got {o.shape}')
        keep = self._near(o, max_range)
        if keep is not None and keep.size == 0:
            return np.full(d.shape[0], np.inf)
        out = np.empty(d.shape[0])
        k = self._c_ae.shape[0] if keep is None else keep.size
        step = max(CHUNK // k, 1)
        for lo in range(0, d.shape[0], step):
            hi = min(lo + step, d.shape[0])
            out[lo:hi] = self._cast(o if o.ndim == 1 else o[lo:hi], d[lo:hi], keep)
        return out

    def _near(self, o: Array, max_range: float) -> NDArray[np.intp] | None:
        """Indices of the segments within ``max_range`` of some origin; None: all of them."""
        if not math.isfinite(max_range) or self.segments.shape[0] <= CULL_ABOVE:
            return None
        points = o.reshape(-1, 2)
        centre = points.mean(axis=0)
        spread = float(np.max(np.linalg.norm(points - centre, axis=1)))
        near = segment_distances(self.segments, centre[None])[0]
        return np.flatnonzero(near <= max_range + spread)

    def _cast(self, o: Array, d: Array, keep: NDArray[np.intp] | None) -> Array:
        """The formula for one chunk: ``(K, n)`` arrays, min over the segments."""
        e_perp, a_perp, c_ae, parallel = self._e_perp, self._a_perp, self._c_ae, self._parallel
        if keep is not None:
            e_perp, a_perp, c_ae, parallel = (e_perp[keep], a_perp[keep], c_ae[keep],
                                              parallel[keep])
        c_od = o[..., 0] * d[:, 1] - o[..., 1] * d[:, 0]           # c(o, d): (n,) or ()
        denom = e_perp @ d.T                                        # c(d, e): (K, n)
        with np.errstate(divide='ignore', invalid='ignore'):
            if o.ndim == 2:
                t = e_perp @ o.T
                np.subtract(c_ae, t, out=t)                         # c(w, e)
                t /= denom
            else:
                t = (c_ae - (e_perp @ o)[:, None]) / denom
            s = a_perp @ d.T                                        # c(a, d)
            s -= c_od                                               # c(w, d)
            s /= denom
        s -= 0.5
        np.abs(s, out=s)
        miss = s > 0.5                                              # outside 0 <= s <= 1
        miss |= t <= 0.0
        np.abs(denom, out=denom)
        miss |= denom <= parallel
        t[miss] = np.inf                                            # t is NaN only on a miss
        return t.min(axis=0)


def cast_rays(segments: ArrayLike, origins: ArrayLike, angles: ArrayLike) -> Array:
    """``RayCaster(segments).cast`` from ``origins`` ``(2,)`` or ``(N, 2)`` at ``angles`` (rad)."""
    ang = np.atleast_1d(np.asarray(angles, dtype=np.float64))
    o = np.asarray(origins, dtype=np.float64)
    if o.shape != (2,):
        o = np.broadcast_to(o, (ang.size, 2))
    return RayCaster(segments).cast(o, np.stack([np.cos(ang), np.sin(ang)], axis=-1))


def distance_to_segments(segments: ArrayLike, points: ArrayLike) -> Array:
    """``(M,)`` Euclidean distance (m) of ``(M, 2)`` points to the nearest of ``(K, 2, 2)``."""
    return np.min(segment_distances(segments, points), axis=1)


def segment_distances(segments: ArrayLike, points: ArrayLike) -> Array:
    """``(M, K)`` Euclidean distance (m) of each of ``(M, 2)`` points to each of ``(K, 2, 2)``."""
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 2, 2)
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f'points must have shape (M, 2), got {p.shape}')
    a = seg[None, :, 0, :]
    e = seg[None, :, 1, :] - a
    length2 = np.maximum(np.sum(e * e, axis=-1), np.finfo(np.float64).tiny)
    s = np.clip(np.sum((p[:, None, :] - a) * e, axis=-1) / length2, 0.0, 1.0)
    nearest = a + s[..., None] * e
    return np.linalg.norm(p[:, None, :] - nearest, axis=-1)


def _pair(value: Any, where: str) -> Array:
    arr = _floats(value)
    if arr is None or arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f'{where}: expected two finite numbers [a, b], got {value!r}')
    return arr


def _floats(value: Any) -> Array | None:
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return None


def load_room(path: str | os.PathLike[str]) -> Room:
    """Read a room YAML file; ``ValueError`` names the file and entry (``walls[2]``, ...)."""
    p = Path(path)
    doc = yaml_file.load(p)
    if not isinstance(doc, dict):
        raise ValueError(f'{p}: expected a mapping with walls and boxes')
    segments: list[Array] = []
    for i, wall in enumerate(doc.get('walls') or []):
        where = f'{p}: walls[{i}]'
        if not isinstance(wall, list) or len(wall) != 2:
            raise ValueError(f'{where}: expected [[x1, y1], [x2, y2]], got {wall!r}')
        a, b = _pair(wall[0], where), _pair(wall[1], where)
        if np.array_equal(a, b):
            raise ValueError(f'{where}: zero-length wall')
        segments.append(np.stack([a, b])[None])
    for i, box in enumerate(doc.get('boxes') or []):
        where = f'{p}: boxes[{i}]'
        if not isinstance(box, dict) or 'center' not in box or 'size' not in box:
            raise ValueError(f'{where}: expected {{center: [x, y], size: [sx, sy], yaw: rad}}')
        size = _pair(box['size'], f'{where}.size')
        if np.any(size <= 0.0):
            raise ValueError(f'{where}.size: must be positive, got {size.tolist()}')
        yaw = box.get('yaw', 0.0)
        if not isinstance(yaw, int | float) or not np.isfinite(yaw):
            raise ValueError(f'{where}.yaw: expected a finite number (rad), got {yaw!r}')
        segments.append(box_segments(_pair(box['center'], f'{where}.center'), size, float(yaw)))
    if not segments:
        raise ValueError(f'{p}: no walls and no boxes')
    room2world = np.eye(3)
    if 'pose' in doc:
        pose = _floats(doc['pose'])
        if pose is None or pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise ValueError(f'{p}: pose: expected [x, y, yaw], got {doc["pose"]!r}')
        room2world = pose_to_matrix(*pose)
    room_segments = np.concatenate(segments)
    world = transform_points(room2world, room_segments.reshape(-1, 2)).reshape(-1, 2, 2)
    return Room(segments=world, name=str(doc.get('name', p.stem)),
                frame=str(doc.get('frame', 'odom')))
