"""Occupancy grid mapping: log-odds cells that scans of beams update (numpy only, no ROS).

Lattice cell ``(I, J)`` is ``floor((p - MapConfig.origin) / resolution)``; the map holds a
window of the lattice, ``(height, width)`` arrays indexed ``[j, i]`` as
``nav_msgs/OccupancyGrid.data``. A growing map (no ``size``) grows by whole blocks, and a
cell keeps its lattice cell for ever. One ``integrate`` call is one scan of beams
(origin -> endpoint, world m). The rules (each one tested):

1. A beam's cells are its 4-connected chain (``cell_chains``), origin's cell to endpoint's.
2. A beam with a return marks its end cell a hit and the rest a miss; one without
   (free space up to ``range_max``) marks its whole chain a miss.
3. Each beam adds ``hit`` to its hit cell and ``miss`` to its miss cells, except that a hit
   cell of this scan gets no miss from it; the sum is clamped to ``[min_logodds,
   max_logodds]``.
4. A cell is observed from the first scan that gives it a hit or a miss on.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planar_robot._typing import Array, FieldError
from planar_robot.cell_chains import trace
from planar_robot.projection import project_scan

__all__ = [
    'MapConfig', 'MapConfigError', 'OccupancyMap', 'config_from', 'logodds_to_occupancy',
    'scan_rays',
]


class MapConfigError(FieldError):
    """An invalid map configuration; the message names the field."""


@dataclass(frozen=True)
class MapConfig:
    """Occupancy map parameters (m, log-odds). Defaults: OctoMap's sensor model."""

    resolution: float = 0.05  # cell side, m (> 0)
    hit: float = 0.85  # log-odds added to a beam's hit cell (> 0; 0.85 ~ p = 0.7)
    miss: float = -0.4  # log-odds added to each cell a beam passes through (< 0; -0.4 ~ p = 0.4)
    min_logodds: float = -2.0  # lower clamp of a cell's log-odds (< 0; -2 ~ p = 0.12)
    max_logodds: float = 3.5  # upper clamp of a cell's log-odds (> 0; 3.5 ~ p = 0.97)
    size: tuple[float, float] | None = None  # fixed (width, height), m; None: grows with the beams
    origin: tuple[float, float] = (0.0, 0.0)  # corner of lattice cell (0, 0), m
    block: int = 64  # a growing map grows by whole blocks of block x block cells (>= 1)
    max_cells: int = 10_000_000  # largest map (13 B a cell): a scan beyond is refused
    max_beam_cells: int = 20_000  # longest beam chain, cells: a longer beam is refused

    def __post_init__(self) -> None:
        """Validate every field; raise ``MapConfigError`` naming the first bad one."""
        _positive_finite('resolution', self.resolution)
        _positive_finite('hit', self.hit)
        _positive_finite('miss', -_number('miss', self.miss), 'must be negative')
        _positive_finite('min_logodds', -_number('min_logodds', self.min_logodds),
                         'must be negative (cells start at 0, p = 0.5)')
        _positive_finite('max_logodds', self.max_logodds,
                         'must be positive (cells start at 0, p = 0.5)')
        _pair('origin', self.origin)
        if self.size is not None:
            size = _pair('size', self.size)
            if np.any(size <= 0.0):
                raise MapConfigError('size', f'must be positive, got {size.tolist()}')
            cells = np.ceil(size / self.resolution - 1e-9)
            if cells[0] * cells[1] > self.max_cells:
                raise MapConfigError('size', f'{size.tolist()} m at {self.resolution} m is '
                                     f'{int(cells[0])} x {int(cells[1])} cells, more than '
                                     f'max_cells = {self.max_cells}')
        for name in ('block', 'max_cells', 'max_beam_cells'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise MapConfigError(name, f'must be an integer >= 1, got {value!r}')


def _number(field: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise MapConfigError(field, f'must be a number, got {value!r}')
    return float(value)


def _positive_finite(field: str, value: object, message: str = 'must be positive') -> None:
    v = _number(field, value)
    if not math.isfinite(v):
        raise MapConfigError(field, f'must be finite, got {value!r}')
    if v <= 0.0:
        raise MapConfigError(field, f'{message}, got {value!r}')


def _pair(field: str, value: object) -> Array:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise MapConfigError(field, f'expected two finite numbers, got {value!r}')
    return arr


def logodds_to_occupancy(logodds: ArrayLike, observed: ArrayLike) -> NDArray[np.int8]:
    """``nav_msgs/OccupancyGrid`` int8 values: -1 unobserved, else ``floor(100 p + 0.5)``."""
    lo = np.asarray(logodds, dtype=np.float64)
    seen = np.asarray(observed, dtype=bool)
    if lo.shape != seen.shape:
        raise ValueError(f'logodds {lo.shape} and observed {seen.shape} differ in shape')
    percent = np.floor(100.0 / (1.0 + np.exp(-lo)) + 0.5)
    return np.where(seen, percent, -1.0).astype(np.int8)


def config_from(values: Mapping[str, Any]) -> MapConfig:
    """A ``MapConfig`` from parameters named as its fields; a ``size`` of [0, 0] is growing."""
    d = MapConfig()
    size = [float(v) for v in values.get('size', (0.0, 0.0))]
    origin = [float(v) for v in values.get('origin', d.origin)]
    if len(size) != 2:
        raise MapConfigError('size', f'expected [width m, height m], got {size}')
    if len(origin) != 2:
        raise MapConfigError('origin', f'expected [x m, y m], got {origin}')
    return MapConfig(
        resolution=float(values.get('resolution', d.resolution)),
        hit=float(values.get('hit', d.hit)), miss=float(values.get('miss', d.miss)),
        min_logodds=float(values.get('min_logodds', d.min_logodds)),
        max_logodds=float(values.get('max_logodds', d.max_logodds)),
        size=None if size == [0.0, 0.0] else (size[0], size[1]),
        origin=(origin[0], origin[1]), max_cells=int(values.get('max_cells', d.max_cells)))


class OccupancyMap:
    """A log-odds occupancy grid in the global frame (module docstring: layout and rules)."""

    def __init__(self, config: MapConfig | None = None) -> None:
        self.config = config if config is not None else MapConfig()
        c = self.config
        self._anchor = np.array(c.origin, dtype=np.float64)
        self._fixed = c.size is not None
        if c.size is not None:
            width, height = (int(v) for v in
                             np.ceil(np.asarray(c.size, dtype=np.float64) / c.resolution - 1e-9))
        else:
            width = height = 0
        self._i0 = self._j0 = 0
        self._logodds = np.zeros((height, width), dtype=np.float64)
        self._observed = np.zeros((height, width), dtype=bool)
        self._hits = np.zeros((height, width), dtype=np.int32)

    @property
    def resolution(self) -> float:
        """Cell side, m."""
        return float(self.config.resolution)

    @property
    def width(self) -> int:
        """Cells along x."""
        return int(self._logodds.shape[1])

    @property
    def height(self) -> int:
        """Cells along y."""
        return int(self._logodds.shape[0])

    @property
    def origin(self) -> Array:
        """``(2,)`` world position (m) of grid cell (0, 0)'s lower-left corner."""
        return self._anchor + np.array([self._i0, self._j0], dtype=np.float64) * self.resolution

    @property
    def lattice_offset(self) -> tuple[int, int]:
        """Lattice cell ``(i0, j0)`` of grid cell (0, 0)."""
        return self._i0, self._j0

    @property
    def logodds(self) -> Array:
        """``(height, width)`` log-odds, read-only view (0 where never observed)."""
        view = self._logodds.view()
        view.setflags(write=False)
        return view

    @property
    def observed(self) -> NDArray[np.bool_]:
        """``(height, width)`` True where a scan gave the cell a hit or a miss (read-only)."""
        view = self._observed.view()
        view.setflags(write=False)
        return view

    @property
    def hits(self) -> NDArray[np.int32]:
        """``(height, width)`` number of beams that ended in each cell so far (read-only)."""
        view = self._hits.view()
        view.setflags(write=False)
        return view

    def occupancy(self) -> NDArray[np.int8]:
        """``(height, width)`` int8 ``nav_msgs/OccupancyGrid`` values (``.ravel()`` = data)."""
        return logodds_to_occupancy(self._logodds, self._observed)

    def lattice_coordinates(self, points: ArrayLike) -> Array:
        """``(..., 2)`` world points (m) in lattice cell units ``(p - origin) / res``."""
        return (np.asarray(points, dtype=np.float64) - self._anchor) / self.resolution

    def integrate(self, origins: ArrayLike, endpoints: ArrayLike,
                  hit: ArrayLike | None = None) -> None:
        """Add one scan of beams: ``(2,)`` or ``(N, 2)`` origins to ``(N, 2)`` ends (m, global).

        ``hit`` ``(N,)`` bool: the endpoint is a return (default: all). Raises ``ValueError``
        (map unchanged) for bad input, a beam over ``max_beam_cells`` or a map over ``max_cells``.
        """
        ends = np.asarray(endpoints, dtype=np.float64)
        if ends.ndim != 2 or ends.shape[1] != 2:
            raise ValueError(f'endpoints must have shape (N, 2), got {ends.shape}')
        count = ends.shape[0]
        starts = np.asarray(origins, dtype=np.float64)
        if starts.shape != (2,) and starts.shape != (count, 2):
            raise ValueError(f'origins must have shape (2,) or ({count}, 2) for {count} '
                             f'endpoints, got {starts.shape}')
        if hit is None:
            returns = np.ones(count, dtype=bool)
        else:
            returns = np.asarray(hit)
            if returns.dtype != np.bool_ or returns.shape != (count,):
                raise ValueError(f'hit must be a ({count},) bool array, got {returns.dtype} '
                                 f'{returns.shape}')
        q = np.empty((2, 2, count))                     # (2, 2, N): x, y; origin, endpoint
        q[:, 0] = starts.T if starts.ndim == 2 else starts[:, None]
        q[:, 1] = ends.T
        if not np.isfinite(q).all():
            bad = ~np.isfinite(q).all(axis=(0, 1))
            first = int(np.flatnonzero(bad)[0])
            origin = starts if starts.ndim == 1 else starts[first]
            raise ValueError(f'{int(bad.sum())} beams with a non-finite origin or endpoint '
                             f'(first: beam {first}, {origin.tolist()} -> '
                             f'{ends[first].tolist()}); drop invalid beams before integrating')
        if count == 0:
            return
        q -= self._anchor[:, None, None]                # lattice cell units, in place
        q /= self.resolution
        c = np.floor(q)
        span = np.abs(c[:, 1] - c[:, 0]).sum(axis=0)
        longest = int(span.argmax())
        if span[longest] + 1.0 > self.config.max_beam_cells:
            raise ValueError(f'beam {longest} is {int(span[longest]) + 1} cells long, more '
                             f'than max_beam_cells = {self.config.max_beam_cells}')
        cells = c.reshape(2, -1)
        lo = [int(v) for v in cells.min(axis=1).tolist()]
        hi = [int(v) + 1 for v in cells.max(axis=1).tolist()]
        if not self._fixed:
            self._grow_to(lo, hi)
        self._apply(q, c, returns, lo, hi)

    def _grow_to(self, lo: list[int], hi: list[int]) -> None:
        """Enlarge the window, by whole blocks, to hold lattice cells ``lo`` .. ``hi - 1``."""
        b = self.config.block
        if self.width:
            lo = [min(lo[0], self._i0), min(lo[1], self._j0)]
            hi = [max(hi[0], self._i0 + self.width), max(hi[1], self._j0 + self.height)]
        new_lo = [v // b * b for v in lo]
        new_hi = [-(-v // b) * b for v in hi]
        width, height = new_hi[0] - new_lo[0], new_hi[1] - new_lo[1]
        if width == self.width and height == self.height:
            return
        if width * height > self.config.max_cells:
            raise ValueError(f'the scan would grow the map to {width} x {height} cells, more '
                             f'than max_cells = {self.config.max_cells}')
        di, dj = self._i0 - new_lo[0], self._j0 - new_lo[1]
        for name, dtype in (('_logodds', np.float64), ('_observed', bool), ('_hits', np.int32)):
            old = getattr(self, name)
            new = np.zeros((height, width), dtype=dtype)
            new[dj:dj + old.shape[0], di:di + old.shape[1]] = old
            setattr(self, name, new)
        self._i0, self._j0 = new_lo

    def _apply(self, q: Array, c: Array, returns: NDArray[np.bool_], lo: list[int],
               hi: list[int]) -> None:
        """Trace all beams at once; add the scan to the map where it overlaps ``lo .. hi``."""
        map_width = self.width
        w_lo = [max(lo[0], self._i0), max(lo[1], self._j0)]
        w_hi = [min(hi[0], self._i0 + map_width), min(hi[1], self._j0 + self.height)]
        w_width, w_height = w_hi[0] - w_lo[0], w_hi[1] - w_lo[1]
        if w_width <= 0 or w_height <= 0:
            return  # a fixed map the scan does not reach
        width = hi[0] - lo[0]
        chains = trace(q, c, lo, width)
        flat, end = chains.flat, chains.end[returns]
        cells = w_width * w_height
        if w_lo != lo or w_hi != hi:                    # a fixed map crops the scan
            flat = _crop(flat, lo, width, w_lo, w_hi)
            end = _crop(end, lo, width, w_lo, w_hi)
            end = end[end < cells]
            counts = np.bincount(flat, minlength=cells + 1)[:cells]
        else:
            counts = np.bincount(flat, minlength=cells)  # chains through each cell
        wi, wj = w_lo[0] - self._i0, w_lo[1] - self._j0
        window = (slice(wj, wj + w_height), slice(wi, wi + w_width))
        observed = self._observed[window]
        np.logical_or(observed, counts.reshape(w_height, w_width), out=observed)
        delta = np.multiply(counts, self.config.miss)
        delta[end] = 0.0           # rule 3: the scan's hit cells get no miss from it
        np.add.at(delta, end, self.config.hit)
        logodds = self._logodds[window]
        logodds += delta.reshape(w_height, w_width)
        # clamp: misses only lower a cell, hits (this scan's end cells) only raise it
        np.maximum(logodds, self.config.min_logodds, out=logodds)
        # the end cells in the whole map's flat arrays (both C-contiguous, map_width rows)
        end += end // w_width * (map_width - w_width) + (wj * map_width + wi)
        flat_logodds = self._logodds.reshape(-1)
        flat_logodds[end] = np.minimum(flat_logodds[end], self.config.max_logodds)
        np.add.at(self._hits.reshape(-1), end, np.int32(1))  # int32: add.at's fast path


def _crop(flat: NDArray[np.int64], lo: Sequence[int], width: int, w_lo: Sequence[int],
          w_hi: Sequence[int]) -> NDArray[np.int64]:
    """Indices at lattice ``lo`` (rows ``width``) in window ``w_lo .. w_hi - 1``, out: size."""
    j, i = np.divmod(flat, width)
    i += lo[0] - w_lo[0]
    j += lo[1] - w_lo[1]
    w_width, w_height = w_hi[0] - w_lo[0], w_hi[1] - w_lo[1]
    inside = (i >= 0) & (i < w_width) & (j >= 0) & (j < w_height)
    return np.where(inside, j * w_width + i, w_width * w_height)


def scan_rays(ranges: ArrayLike, angle_min: float, angle_increment: float, range_min: float,
              range_max: float, laser2global: ArrayLike, free_no_return: bool = False,
              check: bool = True) -> tuple[Array, Array, NDArray[np.bool_]]:
    """A scan's beams as ``integrate`` arguments ``(origins, endpoints, hit)``, in beam order.

    Valid beams are returns; with ``free_no_return``, +inf beams (REP-117: no return) are
    free space to ``range_max``. ``laser2global`` as ``projection.project_scan``.
    """
    r = np.asarray(ranges, dtype=np.float64)
    no_return = np.isposinf(r) if free_no_return else np.zeros(r.shape, dtype=bool)
    if np.any(no_return):
        r = np.where(no_return, float(range_max), r)
    endpoints, index = project_scan(r, angle_min, angle_increment, range_min, range_max,
                                    laser2global, check=check)
    T = np.asarray(laser2global, dtype=np.float64)
    origins = T[:2, 2] if T.ndim == 2 else T[index, :2, 2]
    return origins, endpoints, ~no_return[index]
