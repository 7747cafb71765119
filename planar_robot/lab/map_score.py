"""A map's quality against the room it was made in: precision and recalls (lab evaluation).

*Precision* is the share of occupied cells (value > 50) whose centre is within one cell
(``resolution``) of a room segment. The room's *boundary cells* are the cells of the segments'
chains (``cell_chains``); a boundary cell is *seen* when it was observed (value
!= -1). *Recall* is the share of seen boundary cells that are occupied; ``recall_one_cell`` the
share that have an occupied cell in their 3 x 3 neighbourhood (the one-cell tolerance precision
has: a wall oblique to the grid crosses two cells per column, and the thin side of such a cell
is crossed by beams that end on the wall in the next cell, so it may rightly end up free).
Given the *true hit points* (``seen_points``: where the beams really met the walls, e.g.
``Room.hit_points`` ray-cast from the laser's true pose at each beam's time, independent of the
map and of the measured ranges), ``recall_hits`` is the share of the cells holding at least one
true hit point that are occupied: the cells the laser saw of the walls, however thin the sliver
of wall they hold (a cell outside the grid counts as not occupied).

Cells and values are ``planar_robot.occupancy``'s, a segment's chain ``planar_robot.cell_chains``'.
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
        """``(K, 2, 2)`` wall segments, m, global frame."""
        ...

    def distance(self, points: ArrayLike) -> Array:
        """``(M,)`` distance (m) of ``(M, 2)`` points to the nearest segment."""
        ...


@dataclass(frozen=True)
class MapScore:
    """A map scored against a room (definitions in the module docstring)."""

    precision: float
    """Occupied cells within one cell of a segment / occupied cells (nan: none occupied)."""
    recall: float
    """Occupied seen boundary cells / seen boundary cells (nan: none seen)."""
    recall_one_cell: float
    """Seen boundary cells with an occupied cell in their 3 x 3 neighbourhood / seen boundary
    cells (nan: none seen): recall with the one-cell tolerance precision has."""
    occupied: int
    """Cells with a value above ``OCCUPIED_ABOVE``."""
    occupied_on_walls: int
    """Of those, cells whose centre is within ``resolution`` of a segment."""
    boundary: int
    """Grid cells on the chains of the room's segments."""
    boundary_seen: int
    """Of those, cells observed (value != -1)."""
    boundary_seen_occupied: int
    """Of those, cells occupied."""
    boundary_seen_near_occupied: int
    """Seen boundary cells with an occupied cell in their 3 x 3 neighbourhood."""
    recall_hits: float = math.nan
    """Occupied hit cells / hit cells (the cells holding a true hit point; nan: no
    ``seen_points`` given, or none)."""
    hit_cells: int = 0
    """Distinct cells holding at least one true hit point (inside the grid or not)."""
    hit_cells_occupied: int = 0
    """Of those, cells occupied."""


def score_map(values: ArrayLike, resolution: float, origin: ArrayLike, room: RoomLike,
              seen_points: ArrayLike | None = None) -> MapScore:
    """Precision and recall of an occupancy grid against the room's segments.

    ``values``: ``(height, width)`` int8 ``nav_msgs/OccupancyGrid`` values (row-major, x
    fastest); ``resolution`` m; ``origin`` ``(2,)`` lower-left corner (m) of cell (0, 0) in the
    room's frame. Works on a map read back from a bag as well as on ``OccupancyMap``.
    ``seen_points``: ``(M, 2)`` true hit points (m, room's frame; rows with NaN are beams
    that saw no wall and are left out) for ``recall_hits``.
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
    """``(recall_hits, hit cells, occupied hit cells)`` of the true hit points (or nan, 0, 0)."""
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
