"""A planar room as wall segments, and a vectorized ray caster (numpy + PyYAML, no ROS).

The room is a set of line segments in the world frame (``odom``, metres): walls given as
segments, and boxes (rectangles, possibly rotated) expanded to their four sides. It is the
ground truth the project's ``data/laserscan.dat`` is generated from, so tests can check that
world points land on the walls.

Ray casting, for a ray ``o + t d`` (``|d| = 1``, ``t >= 0``) and a segment ``a + s e``
(``e = b - a``, ``0 <= s <= 1``), with ``w = a - o`` and ``c(u, v) = u_x v_y - u_y v_x``::

    t = c(w, e) / c(d, e)        s = c(w, d) / c(d, e)

A ray hits the segment iff ``c(d, e) != 0``, ``t > 0`` and ``0 <= s <= 1``; its range is the
smallest such ``t`` over all segments (``inf`` when it hits nothing). Rays parallel to a
segment never hit it (a grazing ray sees the segment's end through the adjoining side).

YAML layout (see ``data/room.yaml``); walls and boxes are given in the room's own frame,
placed at ``pose`` in the world frame (default: the identity)::

    name: lab_room
    frame: odom                 # the world frame's name
    pose: [5.0, -7.0, -0.785]   # the room's frame in the world: [x m, y m, yaw rad]
    walls:                      # segments [[x1, y1], [x2, y2]], m
      - [[-9.55, 1.16], [2.0, 1.16]]
    boxes:                      # rectangles: center [x, y] m, size [sx, sy] m, yaw rad
      - {center: [-1.5, -6.9], size: [0.8, 0.8], yaw: 0.0}
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
import yaml

from planar_robot._typing import Array
from planar_robot.se2 import pose_to_matrix, transform_points

__all__ = ['Room', 'box_segments', 'cast_rays', 'distance_to_segments', 'load_room']


_PARALLEL_EPS = 1e-12
"""|c(d, e)| / |e| below this: the ray is parallel to the segment (no hit)."""


@dataclass(frozen=True)
class Room:
    """A room: ``segments`` ``(K, 2, 2)`` (segment k from ``[k, 0]`` to ``[k, 1]``, world m)."""

    segments: Array
    name: str = 'room'
    frame: str = 'odom'

    def cast(self, laser2world: ArrayLike, angles: ArrayLike) -> Array:
        """``(N,)`` ranges (m) of beams at ``angles`` (rad, laser frame).

        The laser is at ``laser2world`` (3, 3); a beam that hits nothing gets ``inf``.
        """
        T = np.asarray(laser2world, dtype=np.float64)
        if T.shape != (3, 3):
            raise ValueError(f'laser2world must be a (3, 3) transform, got shape {T.shape}')
        a = np.asarray(angles, dtype=np.float64)
        yaw = np.arctan2(T[1, 0], T[0, 0])
        return cast_rays(self.segments, T[:2, 2], yaw + a)

    def distance(self, points: ArrayLike) -> Array:
        """``(M,)`` distance (m) of ``(M, 2)`` world points to the nearest segment."""
        return distance_to_segments(self.segments, points)

    def hit_points(self, laser2world: ArrayLike, angles: ArrayLike, range_min: float = 0.0,
                   range_max: float = math.inf) -> Array:
        """``(N, 2)`` exact points (m, world frame) where beams at ``angles`` meet the walls.

        ``laser2world``: the laser's pose, ``(3, 3)`` for all beams or ``(N, 3, 3)``, one per
        beam (a moving laser: its pose at each beam's time); ``angles`` ``(N,)`` rad, laser
        frame. A beam that hits nothing, or whose true range is outside ``[range_min,
        range_max]`` (the laser does not see that far), gets a row of NaN.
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


def _cross(u: Array, v: Array) -> Array:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def cast_rays(segments: ArrayLike, origins: ArrayLike, angles: ArrayLike) -> Array:
    """``(N,)`` distance (m) along each ray to the first segment it hits (``inf``: none).

    ``segments`` ``(K, 2, 2)``; ``origins`` ``(2,)`` or ``(N, 2)``; ``angles`` ``(N,)`` rad,
    all in one frame. Vectorized over rays x segments (an ``(N, K)`` problem).
    """
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 2, 2)
    ang = np.atleast_1d(np.asarray(angles, dtype=np.float64))
    o = np.broadcast_to(np.asarray(origins, dtype=np.float64), (ang.size, 2))
    d = np.stack([np.cos(ang), np.sin(ang)], axis=-1)[:, None, :]       # (N, 1, 2)
    a = seg[None, :, 0, :]                                               # (1, K, 2)
    e = seg[None, :, 1, :] - a                                           # (1, K, 2)
    w = a - o[:, None, :]                                                # (N, K, 2)
    denom = _cross(d, e)                                                 # (N, K)
    hit_possible = np.abs(denom) > _PARALLEL_EPS * np.linalg.norm(e, axis=-1)
    safe = np.where(hit_possible, denom, 1.0)
    t = _cross(w, e) / safe
    s = _cross(w, d) / safe
    hit = hit_possible & (t > 0.0) & (s >= 0.0) & (s <= 1.0)
    return np.min(np.where(hit, t, np.inf), axis=1, initial=np.inf)


def distance_to_segments(segments: ArrayLike, points: ArrayLike) -> Array:
    """``(M,)`` Euclidean distance (m) of ``(M, 2)`` points to the nearest of ``(K, 2, 2)``."""
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 2, 2)
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f'points must have shape (M, 2), got {p.shape}')
    a = seg[None, :, 0, :]
    e = seg[None, :, 1, :] - a
    length2 = np.maximum(np.sum(e * e, axis=-1), np.finfo(np.float64).tiny)
    s = np.clip(np.sum((p[:, None, :] - a) * e, axis=-1) / length2, 0.0, 1.0)
    nearest = a + s[..., None] * e
    return np.min(np.linalg.norm(p[:, None, :] - nearest, axis=-1), axis=1)


def _pair(value: Any, where: str) -> Array:
    arr = np.asarray(value, dtype=np.float64) if _is_numeric(value) else None
    if arr is None or arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f'{where}: expected two finite numbers [a, b], got {value!r}')
    return arr


def _is_numeric(value: Any) -> bool:
    try:
        np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return True


def load_room(path: str | os.PathLike[str]) -> Room:
    """Read a room YAML file (layout in the module docstring).

    Raises ``ValueError`` naming the file and the offending entry (``walls[2]``, ...).
    """
    p = Path(path)
    try:
        doc = yaml.safe_load(p.read_text(encoding='utf-8'))
    except OSError as exc:
        raise ValueError(f'{p}: cannot be read: {exc.strerror or exc}') from None
    except yaml.YAMLError as exc:
        raise ValueError(f'{p}: not valid YAML: {exc}') from None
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
        pose = np.asarray(doc['pose'], dtype=np.float64) if _is_numeric(doc['pose']) else None
        if pose is None or pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise ValueError(f'{p}: pose: expected [x, y, yaw], got {doc["pose"]!r}')
        room2world = pose_to_matrix(*pose)
    room_segments = np.concatenate(segments)
    world = transform_points(room2world, room_segments.reshape(-1, 2)).reshape(-1, 2, 2)
    return Room(segments=world, name=str(doc.get('name', p.stem)),
                frame=str(doc.get('frame', 'odom')))
