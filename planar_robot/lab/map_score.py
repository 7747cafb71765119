"""A map's quality against the room it was made in: precision and recalls (lab evaluation).

*Precision*: the share of occupied cells (value > 50) whose centre is within one cell of a
segment. *Recall*: the share of the seen (value != -1) boundary cells (the segments'
``cell_chains``) that are occupied; ``recall_one_cell`` counts an occupied 3 x 3 neighbour
(a wall oblique to the grid crosses two cells per column, and the thin side may rightly be
free). ``recall_hits``: the share of the cells holding a true hit point (where beams really
met the walls, independent of the map and the ranges) that are occupied.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planar_robot._typing import Array
from planar_robot.cell_chains import chain_cells

__all__ = ['OCCUPIED_ABOVE', 'MapScore', 'RoomLike', 'score_map']

OCCUPIED_ABOVE = 50
"""A cell whose value exceeds this (p > 0.505) counts as occupied."""


class RoomLike(Protocol):
    """What ``score_map`` needs of a room (``planar_robot.room.Room``)."""

    @property
    def segments(self) -> Array:
        """``(K, 2, 2)`` wall segments, m."""

    def distance(self, points: ArrayLike) -> Array:
        """``(M,)`` distance (m) of ``(M, 2)`` points to the nearest segment."""


@dataclass(frozen=True)
class MapScore:
    """A map scored against a room (definitions in the module docstring)."""

    precision: float
    """nan when no cell is occupied (the recalls: none seen, no hit point)."""
    recall: float
    recall_one_cell: float
    occupied: int
    occupied_on_walls: int
    boundary: int
    boundary_seen: int
    boundary_seen_occupied: int
    boundary_seen_near_occupied: int
    recall_hits: float = math.nan
    hit_cells: int = 0
    """Distinct cells holding a true hit point, inside the grid or not."""
    hit_cells_occupied: int = 0


def score_map(values: ArrayLike, resolution: float, origin: ArrayLike, room: RoomLike,
              seen_points: ArrayLike | None = None) -> MapScore:
    """Precision and recalls of an occupancy grid against the room's segments.

    ``values`` ``(height, width)`` int8, row-major; ``resolution`` m; ``origin`` ``(2,)``
    corner of cell (0, 0), m; ``seen_points`` ``(M, 2)`` true hit points (NaN rows left out);
    all in the room's frame. ``ValueError`` for a bad grid.
    """
    grid = np.asarray(values)
    if grid.ndim != 2:
        raise ValueError(f'values must be a (height, width) array, got shape {grid.shape}')
    if not (math.isfinite(resolution) and resolution > 0.0):
        raise ValueError(f'resolution must be positive and finite, got {resolution}')
    corner = np.asarray(origin, dtype=np.float64)
    if corner.shape != (2,) or not np.all(np.isfinite(corner)):
        raise ValueError(f'origin must be two finite numbers, got {origin!r}')
    height, width = grid.shape
    occupied = grid > OCCUPIED_ABOVE
    j, i = np.nonzero(occupied)
    centres = corner + (np.stack([i, j], axis=1) + 0.5) * resolution
    near = room.distance(centres) <= resolution if i.size else np.zeros(0, dtype=bool)
    seg = np.asarray(room.segments, dtype=np.float64).reshape(-1, 2, 2)
    _, ci, cj = chain_cells((seg[:, 0] - corner) / resolution, (seg[:, 1] - corner) / resolution)
    inside = (ci >= 0) & (ci < width) & (cj >= 0) & (cj < height)
    flat = np.unique(cj[inside] * width + ci[inside])
    seen = grid.ravel()[flat] != -1
    seen_occupied = occupied.ravel()[flat] & seen
    padded = np.pad(occupied, 1)
    neighbourhood = np.zeros_like(occupied)
    for dj in range(3):
        for di in range(3):
            neighbourhood |= padded[dj:dj + height, di:di + width]
    seen_near = neighbourhood.ravel()[flat] & seen
    n_seen = int(seen.sum())
    recall_hits, hit_cells, hit_cells_occupied = _hit_cells(occupied, resolution, corner,
                                                            seen_points)
    return MapScore(
        precision=float(near.mean()) if near.size else math.nan,
        recall=float(seen_occupied.sum() / n_seen) if n_seen else math.nan,
        recall_one_cell=float(seen_near.sum() / n_seen) if n_seen else math.nan,
        occupied=int(occupied.sum()), occupied_on_walls=int(near.sum()),
        boundary=int(flat.size), boundary_seen=n_seen,
        boundary_seen_occupied=int(seen_occupied.sum()),
        boundary_seen_near_occupied=int(seen_near.sum()),
        recall_hits=recall_hits, hit_cells=hit_cells, hit_cells_occupied=hit_cells_occupied)


def _hit_cells(occupied: NDArray[np.bool_], resolution: float, corner: Array,
               seen_points: ArrayLike | None) -> tuple[float, int, int]:
    """``(recall_hits, hit cells, occupied hit cells)``; (nan, 0, 0) without points."""
    if seen_points is None:
        return math.nan, 0, 0
    points = np.asarray(seen_points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 2:
        raise ValueError(f'seen_points must have shape (M, 2), got {points.shape}')
    points = points[np.all(np.isfinite(points), axis=1)]
    cells = np.unique(np.floor((points - corner) / resolution).astype(np.int64), axis=0)
    height, width = occupied.shape
    i, j = cells[:, 0], cells[:, 1]
    inside = (i >= 0) & (i < width) & (j >= 0) & (j < height)
    hit = int(np.count_nonzero(occupied[j[inside], i[inside]]))
    count = int(cells.shape[0])
    return (hit / count if count else math.nan), count, hit
