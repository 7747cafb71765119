"""The lab's occupancy map figures: one map as a PNG, the map growing as a GIF.

Free cells white, occupied black (gray ``1 - v / 100`` between), never observed light blue.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.image import AxesImage
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.transforms import Affine2D
import numpy as np
from numpy.typing import ArrayLike, NDArray

from planar_robot._typing import Array
from planar_robot.lab import drawing
from planar_robot.lab.animation import GIF_MAX_FRAMES, animation_frames
from planar_robot.lab.drawing import ROOM_COLOR, PathLike

__all__ = ['MAP_UNKNOWN_COLOR', 'MapImage', 'map_rgb', 'render_map', 'render_map_growth']

MAP_UNKNOWN_COLOR = '#a9c4de'
"""Never observed cells (-1): apart from the grays."""


class MapImage(NamedTuple):
    """An occupancy grid to draw, as ``bagdata.GridMap`` (in the global frame), stamped in s."""

    values: NDArray[np.int8]
    resolution: float
    origin: Array
    yaw: float = 0.0
    stamp_s: float = 0.0

    def corners(self) -> Array:
        """``(4, 2)`` corners of the grid (m, global frame)."""
        height, width = np.shape(self.values)
        local = np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return local * self.resolution @ np.array([[c, s], [-s, c]]) + np.asarray(self.origin)


def map_rgb(values: ArrayLike) -> Array:
    """``(height, width, 3)`` colours of int8 map values: gray ``1 - v / 100``, unknown blue."""
    v = np.asarray(values)
    if v.ndim != 2:
        raise ValueError(f'values must be a (height, width) array, got shape {v.shape}')
    gray = 1.0 - np.clip(v, 0, 100).astype(np.float64) / 100.0
    rgb = np.repeat(gray[..., None], 3, axis=-1)
    rgb[v < 0] = to_rgb(MAP_UNKNOWN_COLOR)
    return rgb


def _place(ax: Axes, image: AxesImage, grid: MapImage) -> None:
    height, width = np.shape(grid.values)
    image.set_data(map_rgb(grid.values))
    image.set_extent((0.0, width * grid.resolution, 0.0, height * grid.resolution))
    image.set_transform(Affine2D().rotate(grid.yaw).translate(*np.asarray(grid.origin))
                        + ax.transData)


def _map_legend(ax: Axes, segments: Array | None, room_label: str) -> None:
    handles = [Patch(facecolor='black', edgecolor='0.5', label='occupied (100)'),
               Patch(facecolor='white', edgecolor='0.5', label='free (0)'),
               Patch(facecolor=MAP_UNKNOWN_COLOR, edgecolor='0.5', label='unknown (-1)')]
    if segments is not None:
        handles.append(Line2D([], [], color=ROOM_COLOR, lw=1.0, label=room_label))
    ax.legend(handles=handles, loc='upper right', fontsize='x-small', framealpha=0.9)


def _room(ax: Axes, segments: ArrayLike | None, label: str) -> Array | None:
    if segments is None:
        return None
    seg = drawing.check_segments(segments)
    ax.add_collection(LineCollection(seg, colors=ROOM_COLOR, linewidths=1.0, alpha=0.9,
                                     label=label))
    return seg


def _limits(ax: Axes, grids: list[MapImage], segments: Array | None,
            margin: float = 0.2) -> None:
    pts = [g.corners() for g in grids] + ([segments.reshape(-1, 2)] if segments is not None
                                          else [])
    allpts = np.concatenate(pts)
    lo, hi = allpts.min(axis=0) - margin, allpts.max(axis=0) + margin
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])


def _map_image(grid: MapImage) -> MapImage:
    values = np.asarray(grid.values)
    if values.ndim != 2:
        raise ValueError(f'map values must be a (height, width) array, got {values.shape}')
    if not (np.isfinite(grid.resolution) and grid.resolution > 0.0):
        raise ValueError(f'map resolution must be positive, got {grid.resolution}')
    origin = np.asarray(grid.origin, dtype=np.float64)
    if origin.shape != (2,) or not np.all(np.isfinite(origin)):
        raise ValueError(f'map origin must be two finite numbers, got {grid.origin!r}')
    return grid._replace(values=values, origin=origin)


def _map_axes(size: tuple[float, float], shown: MapImage, grids: list[MapImage],
              segments: ArrayLike | None, room_label: str, global_frame: str,
              title: str) -> tuple[Figure, Axes, AxesImage]:
    """A figure of ``shown`` and the segments, its view holding every one of ``grids``."""
    fig, ax = drawing.figure(size)
    ax.set_aspect('equal', adjustable='box')
    image = ax.imshow(np.zeros((1, 1, 3)), origin='lower', interpolation='nearest')
    _place(ax, image, shown)  # the data, extent and pose of the grid
    seg = _room(ax, segments, room_label)
    _limits(ax, grids, seg)
    drawing.labels(ax, global_frame, title)
    _map_legend(ax, seg, room_label)
    return fig, ax, image


def render_map(grid: MapImage, path: PathLike, *, segments: ArrayLike | None = None,
               global_frame: str = 'odom', room_label: str = 'room walls') -> Path:
    """The occupancy grid as an image, ``segments`` ``(K, 2, 2)`` over it (m, global frame)."""
    g = _map_image(grid)
    height, width = g.values.shape
    fig, _, _ = _map_axes((7.0, 6.4), g, [g], segments, room_label, global_frame,
                          f'Occupancy map in {global_frame} ({width} x {height} cells of '
                          f'{g.resolution:g} m)')
    return drawing.save(fig, path)


def render_map_growth(grids: list[MapImage], path: PathLike, *,
                      segments: ArrayLike | None = None, global_frame: str = 'odom',
                      room_label: str = 'room walls', max_frames: int = GIF_MAX_FRAMES) -> Path:
    """Animated GIF of successive maps, at most ``max_frames`` evenly spaced in ``stamp_s``."""
    from matplotlib.animation import PillowWriter

    if not grids:
        raise ValueError('no maps to animate')
    gs = [_map_image(g) for g in grids]
    frames = animation_frames(np.array([g.stamp_s for g in gs]), max_frames)
    title = 'Occupancy map'
    fig, ax, image = _map_axes((5.0, 5.0), gs[frames[0]], gs, segments, room_label,
                               global_frame, title)
    fig.set_dpi(80)
    t0 = gs[0].stamp_s
    ax.set_title(f'{title}, t = {gs[-1].stamp_s - t0:6.2f} s')
    fig.canvas.draw()
    fig.set_layout_engine('none')
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    writer = PillowWriter(fps=5.0)
    with writer.saving(fig, str(out), dpi=80):
        for i in frames:
            _place(ax, image, gs[i])
            ax.set_title(f'{title}, t = {gs[i].stamp_s - t0:6.2f} s')
            writer.grab_frame()
    return out
