"""The map as scan matching sees it: constraint lines on a grid over the map (numpy only).

Each cell holds a constraint line ``n . p = c`` and its centre's distance to the map. From a
room's segments: the lines of the two segments nearest to the cell's centre, a point using
the one it is nearer to (only in ``ambiguous`` cells can it be the second). From an
occupancy grid: the line fitted to the occupied cells around the nearest one (jump flooding).
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math
import os
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planar_robot import yaml_file
from planar_robot._typing import Array
from planar_robot.map_io import is_map_yaml, load_map
from planar_robot.room import load_room

__all__ = ['LINE_WINDOW', 'MatchField', 'field_from_file']


@dataclass(frozen=True)
class MatchField:
    """Constraint lines per cell of a grid over the map (module docstring)."""

    lo: Array  # (2,) lower-left corner of cell (0, 0), map frame, m
    resolution: float  # cell side, m
    normals: Array  # (H, W, 2, 2) two unit normals (or zeros) per cell, [j, i, line, xy]
    offsets: Array  # (H, W, 2) c of each line n . p = c, m
    distance: Array  # (H, W) distance (m) of each cell's centre to the map
    segments: Array | None = None  # a segment field's (K, 2, 2) segments, m
    candidates: NDArray[np.intp] | None = None  # (H, W, 2) two segments nearest each centre
    ambiguous: NDArray[np.bool_] | None = None
    """``(H, W)``: the candidates' distances differ by at most the cell's diagonal, so a point
    may be nearer to the second (elsewhere the first, by the triangle inequality)."""

    @functools.cached_property
    def flat_candidates(self) -> NDArray[np.intp]:
        """``(H W, 2)`` a segment field's candidates, cells flat."""
        if self.candidates is None:
            raise ValueError('a grid field has no candidate segments')
        return np.ascontiguousarray(self.candidates.reshape(-1, 2))

    @functools.cached_property
    def flat_normals(self) -> Array:
        """``(H W, 2)`` the first line's normal per cell, cells flat (row-major)."""
        return np.ascontiguousarray(self.normals[..., 0, :].reshape(-1, 2))

    @functools.cached_property
    def flat_offsets(self) -> Array:
        """``(H W,)`` the first line's offset per cell."""
        return np.ascontiguousarray(self.offsets[..., 0].reshape(-1))

    @functools.cached_property
    def flat_ambiguous(self) -> NDArray[np.bool_] | None:
        """``(H W,)`` ``ambiguous``, cells flat (None for a grid field)."""
        return None if self.ambiguous is None else np.ascontiguousarray(
            self.ambiguous.reshape(-1))

    @functools.cached_property
    def flat_distance(self) -> Array:
        """``(H W,)`` the cells' distances, flat."""
        return np.ascontiguousarray(self.distance.reshape(-1))

    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)``: cells along y, along x."""
        return (int(self.distance.shape[0]), int(self.distance.shape[1]))

    def centres(self) -> Array:
        """``(H, W, 2)`` the cells' centres, m."""
        h, w = self.shape
        jj, ii = np.mgrid[0:h, 0:w]
        return self.lo + (np.stack([ii, jj], axis=-1) + 0.5) * self.resolution

    @classmethod
    def from_segments(cls, segments: ArrayLike, resolution: float = 0.02,
                      margin: float = 1.0) -> MatchField:
        """A field over ``(K, 2, 2)`` segments (m), ``margin`` m beyond their bounding box."""
        seg = np.asarray(segments, dtype=np.float64).reshape(-1, 2, 2)
        if seg.shape[0] == 0 or not np.all(np.isfinite(seg)):
            raise ValueError('segments must be a non-empty finite (K, 2, 2) array')
        if not (resolution > 0.0 and math.isfinite(resolution)):
            raise ValueError(f'resolution must be positive, got {resolution}')
        lo = seg.reshape(-1, 2).min(axis=0) - margin
        hi = seg.reshape(-1, 2).max(axis=0) + margin
        w, h = (int(v) for v in np.ceil((hi - lo) / resolution))
        empty = cls(lo, float(resolution), np.zeros((h, w, 2, 2)), np.zeros((h, w, 2)),
                    np.zeros((h, w)))
        centres = empty.centres().reshape(-1, 2)
        e = seg[:, 1] - seg[:, 0]
        n = np.stack([-e[:, 1], e[:, 0]], axis=-1) / np.linalg.norm(e, axis=-1)[:, None]
        c = np.sum(n * seg[:, 0], axis=-1)
        best = np.zeros((centres.shape[0], 2), dtype=np.intp)
        dist2 = np.full((centres.shape[0], 2), np.inf)
        for k in range(seg.shape[0]):  # K passes over the cells: no (cells, K) temporaries
            d = centres - seg[k, 0]
            u = np.clip((d @ e[k]) / float(e[k] @ e[k]), 0.0, 1.0)
            d -= u[:, None] * e[k]
            d2 = np.einsum('ij,ij->i', d, d)
            first = d2 < dist2[:, 0]
            second = ~first & (d2 < dist2[:, 1])
            best[first, 1], dist2[first, 1] = best[first, 0], dist2[first, 0]
            best[first, 0], dist2[first, 0] = k, d2[first]
            best[second, 1], dist2[second, 1] = k, d2[second]
        if seg.shape[0] == 1:
            best[:, 1] = 0
        normals = n[best]                                    # (cells, 2, 2)
        offsets = c[best]
        dist = np.sqrt(dist2)
        ambiguous = dist[:, 1] - dist[:, 0] <= resolution * math.sqrt(2.0) * (1.0 + 1e-9)
        return cls(lo, float(resolution), normals.reshape(h, w, 2, 2), offsets.reshape(h, w, 2),
                   dist[:, 0].reshape(h, w), seg, best.reshape(h, w, 2),
                   ambiguous.reshape(h, w))

    @classmethod
    def from_grid(cls, values: ArrayLike, resolution: float, origin: ArrayLike,
                  occupied_above: int = 50) -> MatchField:
        """A field over the cells of a ``(H, W)`` grid (row 0 the bottom) above ``occupied_above``.

        ``origin`` ``[x, y, yaw]``: cell (0, 0)'s corner; a yaw other than 0 is refused.
        """
        v = np.asarray(values)
        o = np.asarray(origin, dtype=np.float64).reshape(-1)
        if v.ndim != 2 or v.size == 0:
            raise ValueError(f'grid values must be a non-empty (H, W) array, got {v.shape}')
        if o.size == 3 and o[2] != 0.0:
            raise ValueError(f'a map origin with a yaw ({o[2]} rad) is not supported')
        occupied = v > occupied_above
        if not occupied.any():
            raise ValueError('the map has no occupied cell to match against')
        nearest = _jump_flood(occupied)
        h, w = v.shape
        lo = o[:2]
        q = lo + (np.stack([nearest % w, nearest // w], axis=-1) + 0.5) * resolution
        empty = cls(lo, float(resolution), np.zeros((h, w, 2, 2)), np.zeros((h, w, 2)),
                    np.zeros((h, w)))
        distance = np.linalg.norm(empty.centres() - q, axis=-1)
        line_n, line_c = _local_lines(occupied, resolution, lo)
        normals = np.zeros((h, w, 2, 2))
        normals[..., 0, :] = line_n.reshape(-1, 2)[nearest]
        offsets = np.zeros((h, w, 2))
        offsets[..., 0] = line_c.reshape(-1)[nearest]
        return cls(lo, float(resolution), normals, offsets, distance)


LINE_WINDOW = 2
"""Cells on each side of an occupied cell whose occupied cells its local line is fitted to."""


def _local_lines(occupied: NDArray[np.bool_], resolution: float, lo: Array) -> tuple[Array,
                                                                                    Array]:
    """``(H, W, 2)`` normals and ``(H, W)`` offsets of the line fitted around each cell.

    The line through the centroid of the occupied cells' centres within ``LINE_WINDOW``
    cells, along their principal axis (the normal: the axis of least spread).
    """
    h, w = occupied.shape
    jj, ii = np.mgrid[0:h, 0:w].astype(np.float64)
    m = occupied.astype(np.float64)
    sums = np.zeros((6, h, w))                        # n, x, y, xx, xy, yy
    terms = np.stack([m, m * ii, m * jj, m * ii * ii, m * ii * jj, m * jj * jj])
    r = LINE_WINDOW
    for dj in range(-r, r + 1):
        for di in range(-r, r + 1):
            ys, yd = slice(max(dj, 0), h + min(dj, 0)), slice(max(-dj, 0), h + min(-dj, 0))
            xs, xd = slice(max(di, 0), w + min(di, 0)), slice(max(-di, 0), w + min(-di, 0))
            sums[:, yd, xd] += terms[:, ys, xs]
    count = np.maximum(sums[0], 1.0)
    mx, my = sums[1] / count, sums[2] / count
    sxx = sums[3] / count - mx * mx
    sxy = sums[4] / count - mx * my
    syy = sums[5] / count - my * my
    phi = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)      # the major axis
    normals = np.stack([-np.sin(phi), np.cos(phi)], axis=-1)
    centroid = lo + (np.stack([mx, my], axis=-1) + 0.5) * resolution
    return normals, np.sum(normals * centroid, axis=-1)


def _jump_flood(occupied: NDArray[np.bool_]) -> NDArray[np.intp]:
    """``(H, W)`` flat index of the nearest ``occupied`` cell to each cell (jump flooding)."""
    h, w = occupied.shape
    jj, ii = np.mgrid[0:h, 0:w]
    best = np.where(occupied, jj * w + ii, -1)
    top = max(int(math.ceil(math.log2(max(h, w)))) - 1, 0)
    for s in [1 << k for k in range(top, -1, -1)] + [1]:  # an extra 1 fixes most rare misses
        for dj in (-s, 0, s):
            for di in (-s, 0, s):
                if (dj == 0 and di == 0) or abs(dj) >= h or abs(di) >= w:
                    continue
                cand = np.full((h, w), -1)
                ys, yd = slice(max(dj, 0), h + min(dj, 0)), slice(max(-dj, 0), h + min(-dj, 0))
                xs, xd = slice(max(di, 0), w + min(di, 0)), slice(max(-di, 0), w + min(-di, 0))
                cand[yd, xd] = best[ys, xs]
                ok = cand >= 0
                d_cand = np.where(ok, (cand // w - jj) ** 2 + (cand % w - ii) ** 2, np.inf)
                d_best = np.where(best >= 0, (best // w - jj) ** 2 + (best % w - ii) ** 2,
                                  np.inf)
                best = np.where(d_cand < d_best, cand, best)
    return best


def field_from_file(path: str | os.PathLike[str], resolution: float = 0.02) -> tuple[
        MatchField, str]:
    """The field of a map_server YAML or a room file (at ``resolution`` m) and a line on it.

    Raises ``ValueError`` naming the file.
    """
    p = Path(path)
    if is_map_yaml(yaml_file.load(p)):
        grid = load_map(p)
        try:
            field = MatchField.from_grid(grid.values, grid.resolution, grid.origin)
        except ValueError as exc:
            raise ValueError(f'{p}: {exc}') from None
        return field, (f'map {p.name}: {grid.width} x {grid.height} cells of '
                       f'{grid.resolution:g} m, matched point to point')
    room = load_room(p)
    field = MatchField.from_segments(room.segments, resolution)
    return field, (f'room {room.name!r} ({p.name}): {room.segments.shape[0]} segments, '
                   f'matched point to line')
