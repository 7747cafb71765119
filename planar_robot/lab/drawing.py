"""The lab figures' shared drawing: one Agg figure, colours, labels, the file, checked arrays.

Each figure has its own ``Figure`` (no pyplot state: safe from any thread). Poses are
``[x, y, theta]`` (m, m, rad).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.quiver import Quiver
import numpy as np
from numpy.typing import ArrayLike, NDArray

from planar_robot._typing import Array
from planar_robot.se2 import check_pose

__all__ = [
    'CLOSED_FORM_COLOR', 'DPI', 'LASER_COLOR', 'POINT_COLOR', 'PathLike', 'ROBOT_COLOR',
    'ROOM_COLOR', 'arrows', 'check_points', 'check_poses', 'check_scans', 'check_segments',
    'draw_room', 'evenly', 'figure', 'labels', 'save',
]

PathLike = str | os.PathLike[str]

ROBOT_COLOR = 'tab:red'
LASER_COLOR = 'tab:green'
POINT_COLOR = 'tab:blue'
CLOSED_FORM_COLOR = 'tab:orange'
ROOM_COLOR = 'tab:brown'
DPI = 100


def figure(size: tuple[float, float] = (6.4, 5.6)) -> tuple[Figure, Axes]:
    """A new figure (Agg canvas, constrained layout) and its one axes: equal, gridded."""
    fig = Figure(figsize=size, dpi=DPI, layout='constrained')
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(True, alpha=0.4)
    return fig, ax


def labels(ax: Axes, frame: str, title: str) -> None:
    """Axis labels in metres of ``frame``, and the title."""
    ax.set_xlabel(f'x [m] ({frame} frame)')
    ax.set_ylabel(f'y [m] ({frame} frame)')
    ax.set_title(title)


def save(fig: Figure, path: PathLike) -> Path:
    """Write ``fig`` to ``path`` (its folders made); the path."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out


def arrows(ax: Axes, poses: Array, color: str, length: float, width: float = 0.004,
           **kwargs: Any) -> Quiver:
    """An arrow ``length`` m long along the heading of each of the ``(M, 3)`` poses."""
    return ax.quiver(poses[:, 0], poses[:, 1], np.cos(poses[:, 2]), np.sin(poses[:, 2]),
                     color=color, angles='xy', scale_units='xy', scale=1.0 / length,
                     width=width, **kwargs)


def check_points(points: ArrayLike, name: str) -> Array:
    """``points`` as an ``(N, 2)`` float array; ``ValueError`` naming ``name`` if not."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f'{name} must have shape (N, 2), got {p.shape}')
    return p


def check_poses(poses: ArrayLike, name: str) -> Array:
    """``poses`` as an ``(M, 3)`` float array, M >= 1, finite; ``ValueError`` if not."""
    p = check_pose(poses, name)
    if p.ndim != 2 or p.shape[0] == 0:
        raise ValueError(f'{name} must have shape (M, 3) with M >= 1, got {p.shape}')
    return p


def evenly(values: Array, count: int) -> NDArray[np.intp]:
    """Indices of about ``count`` samples evenly spaced in non-decreasing ``values``, ends in."""
    if values.size <= count:
        return np.arange(values.size)
    targets = np.linspace(values[0], values[-1], count)
    idx = np.clip(np.searchsorted(values, targets), 0, values.size - 1)
    return np.unique(idx)


def check_segments(segments: ArrayLike, name: str = 'segments') -> Array:
    """``segments`` as a ``(K, 2, 2)`` float array, K >= 1; ``ValueError`` if not."""
    seg = np.asarray(segments, dtype=np.float64)
    if seg.ndim != 3 or seg.shape[1:] != (2, 2) or seg.shape[0] == 0:
        raise ValueError(f'{name} must have shape (K, 2, 2) with K >= 1, got {seg.shape}')
    return seg


def draw_room(ax: Axes, segments: Array, lw: float = 1.0) -> None:
    """The room's segments as lines under everything else, one legend entry."""
    xs = np.column_stack([segments[:, :, 0], np.full(segments.shape[0], np.nan)]).ravel()
    ys = np.column_stack([segments[:, :, 1], np.full(segments.shape[0], np.nan)]).ravel()
    ax.plot(xs, ys, '-', color=ROOM_COLOR, lw=lw, zorder=1.0,
            label=f'room ({segments.shape[0]} segments)')


def check_scans(scans: list[tuple[float, ArrayLike]],
                name: str = 'scans') -> tuple[Array, list[Array]]:
    """``(K,)`` times (s, non-decreasing) and the ``(M_k, 2)`` points of each scan."""
    times = np.array([float(ts) for ts, _ in scans], dtype=np.float64)
    if times.size and np.any(np.diff(times) < 0):
        raise ValueError(f'{name} must be in time order')
    return times, [check_points(pts, f'{name}[{k}]') for k, (_, pts) in enumerate(scans)]
