"""The lab's figures: plain arrays in, PNG/GIF files out (matplotlib, Agg canvas, no pyplot).

Every function takes numpy arrays in a named frame and a file path, draws one figure on its
own ``Figure`` (no global pyplot state, safe to call from any thread), writes the file and
returns its path. Axes are equal (metres on both), gridded, labelled and titled; each
drawn element has a legend entry. Poses are ``[x, y, theta]`` (m, m, rad).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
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
from planar_robot.se2 import check_pose

__all__ = [
    'ARROW_COUNT', 'GIF_MAX_FRAMES', 'MapImage', 'animation_frames', 'map_rgb', 'motion_length',
    'render_animation', 'render_clouds', 'render_map', 'render_map_growth', 'render_positions',
    'render_scan_global', 'render_scan_laser', 'render_trajectories', 'render_trajectory',
]

PathLike = str | os.PathLike[str]

ROBOT_COLOR = 'tab:red'
LASER_COLOR = 'tab:green'
POINT_COLOR = 'tab:blue'
CLOSED_FORM_COLOR = 'tab:orange'
ROOM_COLOR = 'tab:brown'
MAP_UNKNOWN_COLOR = '#a9c4de'
"""Never observed cells (-1): light blue, apart from the grays of p = 0 (white) .. 1 (black)."""
TRAIL_COLOR = '0.75'
"""The points of the scans already swept, in the animation."""
SCAN_COLOR = 'tab:purple'
"""The latest scan, in the animation."""
TIME_MAP = 'viridis'
ARROW_COUNT = 16
"""Heading arrows drawn along a measured trajectory (evenly spaced along the motion)."""
GIF_MAX_FRAMES = 60
"""Upper bound on the animation's frames: the motion is subsampled to stay small."""
DPI = 100


def _figure(size: tuple[float, float] = (6.4, 5.6)) -> tuple[Figure, Axes]:
    fig = Figure(figsize=size, dpi=DPI, layout='constrained')
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(True, alpha=0.4)
    return fig, ax


def _labels(ax: Axes, frame: str, title: str) -> None:
    ax.set_xlabel(f'x [m] ({frame} frame)')
    ax.set_ylabel(f'y [m] ({frame} frame)')
    ax.set_title(title)


def _save(fig: Figure, path: PathLike) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out


def _points(points: ArrayLike, name: str) -> Array:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f'{name} must have shape (N, 2), got {p.shape}')
    return p


def _poses(poses: ArrayLike, name: str) -> Array:
    p = check_pose(poses, name)
    if p.ndim != 2 or p.shape[0] == 0:
        raise ValueError(f'{name} must have shape (M, 3) with M >= 1, got {p.shape}')
    return p


def _scatter_points(ax: Axes, points: Array, label: str) -> int:
    """Plot the finite points (NaN marks an invalid beam); return how many were drawn."""
    finite = np.all(np.isfinite(points), axis=1)
    ax.plot(points[finite, 0], points[finite, 1], 'o', ms=3.0, color=POINT_COLOR,
            label=f'{label} ({int(finite.sum())} points)')
    return int(finite.sum())


def _pose_marker(ax: Axes, pose: Array, color: str, label: str, arrow: float,
                 zorder: float = 3.0) -> None:
    """A filled marker at the pose's position and an arrow ``arrow`` m long along its heading."""
    ax.plot(pose[0], pose[1], 'o', ms=10.0, mfc=color, mec='k', label=label, zorder=zorder)
    ax.quiver(pose[0], pose[1], np.cos(pose[2]), np.sin(pose[2]), color=color,
              angles='xy', scale_units='xy', scale=1.0 / arrow, width=0.006, zorder=zorder)


def render_scan_laser(points_laser: ArrayLike, path: PathLike, *, laser_frame: str = 'laser',
                      title: str = 'Laser scan in the laser frame') -> Path:
    """Scan points ``(N, 2)`` (m, laser frame; NaN rows = invalid beams) with the sensor origin."""
    pts = _points(points_laser, 'points_laser')
    fig, ax = _figure()
    _scatter_points(ax, pts, 'scan')
    _pose_marker(ax, np.zeros(3), LASER_COLOR, f'{laser_frame} origin (x forward)', 0.5)
    _labels(ax, laser_frame, title)
    ax.legend(loc='best', fontsize='small')
    return _save(fig, path)


def render_positions(base_pose: ArrayLike, laser_pose: ArrayLike, path: PathLike, *,
                     global_frame: str = 'odom', base_frame: str = 'base_link',
                     laser_frame: str = 'laser', margin: float = 0.5,
                     title: str | None = None) -> Path:
    """Robot and laser poses (m, m, rad; both in the global frame), arrows along their x axes."""
    base = _poses(np.atleast_2d(base_pose), 'base_pose')[0]
    laser = _poses(np.atleast_2d(laser_pose), 'laser_pose')[0]
    fig, ax = _figure()
    ax.set_aspect('equal', adjustable='box')
    ax.plot([base[0], laser[0]], [base[1], laser[1]], '-', color='0.5', lw=1.0,
            label=f'mount {base_frame} -> {laser_frame}')
    _pose_marker(ax, base, ROBOT_COLOR,
                 f'robot {base_frame} ({base[0]:.2f}, {base[1]:.2f}, {base[2]:.3f} rad)', 0.3)
    # The lab's laser looks back at the robot: a shorter arrow on top keeps both visible.
    _pose_marker(ax, laser, LASER_COLOR,
                 f'laser {laser_frame} ({laser[0]:.2f}, {laser[1]:.2f}, {laser[2]:.3f} rad)',
                 0.15, zorder=4.0)
    centre = 0.5 * (base[:2] + laser[:2])
    half = margin + 0.5 * float(np.max(np.abs(laser[:2] - base[:2])))
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    _labels(ax, global_frame, title or f'Robot and laser in the global frame ({global_frame})')
    ax.legend(loc='upper right', fontsize='small', title='arrows: x axis of each frame',
              title_fontsize='small')
    return _save(fig, path)


def render_scan_global(points_global: ArrayLike, base_pose: ArrayLike, laser_pose: ArrayLike,
                       path: PathLike, *, global_frame: str = 'odom',
                       base_frame: str = 'base_link', laser_frame: str = 'laser',
                       points_label: str = 'scan', title: str | None = None) -> Path:
    """Scan points ``(N, 2)`` (m, global frame) with the robot and laser poses (global frame)."""
    pts = _points(points_global, 'points_global')
    base = _poses(np.atleast_2d(base_pose), 'base_pose')[0]
    laser = _poses(np.atleast_2d(laser_pose), 'laser_pose')[0]
    fig, ax = _figure()
    _scatter_points(ax, pts, points_label)
    _pose_marker(ax, base, ROBOT_COLOR, f'robot {base_frame}', 0.8)
    _pose_marker(ax, laser, LASER_COLOR, f'laser {laser_frame}', 0.8)
    _labels(ax, global_frame, title or f'Scan in the global frame ({global_frame})')
    ax.legend(loc='best', fontsize='small')
    return _save(fig, path)


def _evenly(values: Array, count: int) -> NDArray[np.intp]:
    """Indices of about ``count`` samples evenly spaced in non-decreasing ``values``.

    The first and last samples are included; repeated values (a robot at rest) give one.
    """
    if values.size <= count:
        return np.arange(values.size)
    targets = np.linspace(values[0], values[-1], count)
    idx = np.clip(np.searchsorted(values, targets), 0, values.size - 1)
    return np.unique(idx)


def motion_length(poses: Array, turn_radius: float = 0.1) -> Array:
    """(M,) cumulative motion along ``poses``: path length plus ``turn_radius`` * |turn| (m).

    Turning in place counts as the arc a point ``turn_radius`` m from the centre travels, so
    arrows spread over turns in place too, and none pile up while the robot stands still.
    """
    step = np.hypot(np.diff(poses[:, 0]), np.diff(poses[:, 1]))
    turn = np.abs(np.diff(np.unwrap(poses[:, 2])))
    return np.concatenate([[0.0], np.cumsum(step + turn_radius * turn)])


def _boundary_labels(boundary: Array, tol: float = 1e-3) -> list[tuple[str, Array]]:
    """Number the boundary poses (0 = start, k = after action k); coinciding ones share a label.

    A turn in place leaves the position unchanged: its two poses get one label ``'5,6'``.
    """
    groups: list[tuple[list[int], Array]] = []
    for i, xy in enumerate(boundary[:, :2]):
        for members, at in groups:
            if np.hypot(*(xy - at)) < tol:
                members.append(i)
                break
        else:
            groups.append(([i], xy))
    return [(','.join(map(str, members)), at) for members, at in groups]


def render_trajectory(poses: ArrayLike, path: PathLike, *,
                      boundary_poses: ArrayLike | None = None, global_frame: str = 'odom',
                      arrows: int = ARROW_COUNT, arrow_length: float = 0.15,
                      title: str = 'Robot trajectory') -> Path:
    """Measured trajectory ``(M, 3)`` (global frame) with start/end markers and heading arrows.

    ``arrows`` heading arrows are spaced evenly along the motion (``motion_length``).
    ``boundary_poses`` ``(K + 1, 3)``: the closed-form poses at the action boundaries,
    drawn as numbered open circles with their own arrows.
    """
    p = _poses(poses, 'poses')
    fig, ax = _figure()
    ax.plot(p[:, 0], p[:, 1], '-', color=POINT_COLOR, lw=1.5,
            label=f'measured ({p.shape[0]} poses)')
    idx = _evenly(motion_length(p), arrows)
    ax.quiver(p[idx, 0], p[idx, 1], np.cos(p[idx, 2]), np.sin(p[idx, 2]), color='k',
              angles='xy', scale_units='xy', scale=1.0 / arrow_length, width=0.004,
              label='heading (measured)')
    if boundary_poses is not None:
        b = _poses(boundary_poses, 'boundary_poses')
        ax.plot(b[:, 0], b[:, 1], 'o', ms=11.0, mfc='none', mec=CLOSED_FORM_COLOR, mew=2.0,
                label='closed form, action boundaries')
        ax.quiver(b[:, 0], b[:, 1], np.cos(b[:, 2]), np.sin(b[:, 2]), color=CLOSED_FORM_COLOR,
                  angles='xy', scale_units='xy', scale=1.0 / arrow_length, width=0.004)
        for label, (x, y) in _boundary_labels(b):
            ax.annotate(label, (x, y), textcoords='offset points', xytext=(8, -12),
                        fontsize='small', color=CLOSED_FORM_COLOR, weight='bold')
    ax.plot(p[0, 0], p[0, 1], 'o', ms=10.0, mfc='tab:green', mec='k', label='start')
    ax.plot(p[-1, 0], p[-1, 1], 'o', ms=10.0, mfc=ROBOT_COLOR, mec='k', label='end')
    _labels(ax, global_frame, title)
    ax.legend(loc='best', fontsize='small')
    return _save(fig, path)



def render_trajectories(trajectories: dict[str, ArrayLike], path: PathLike, *,
                        global_frame: str = 'odom', arrow_length: float = 0.15,
                        title: str = 'Robot trajectories') -> Path:
    """Several robots' trajectories ``name -> (M, 3)`` in one figure, a colour each.

    Each starts at a circle and ends at a square, with its name; ``global_frame`` labels the
    axes (the robots' odometry frames share its origin).
    """
    if not trajectories:
        raise ValueError('trajectories must name at least one robot')
    fig, ax = _figure()
    colors = ['tab:blue', 'tab:red', 'tab:green', 'tab:purple', 'tab:cyan', 'tab:olive',
              'tab:pink', 'tab:gray']
    for k, (name, poses) in enumerate(sorted(trajectories.items())):
        p = _poses(poses, f'trajectories[{name!r}]')
        color = colors[k % len(colors)]
        ax.plot(p[:, 0], p[:, 1], '-', color=color, lw=1.5, label=f'{name} ({p.shape[0]} poses)')
        idx = _evenly(motion_length(p), ARROW_COUNT)
        ax.quiver(p[idx, 0], p[idx, 1], np.cos(p[idx, 2]), np.sin(p[idx, 2]), color=color,
                  angles='xy', scale_units='xy', scale=1.0 / arrow_length, width=0.004)
        ax.plot(p[0, 0], p[0, 1], 'o', ms=9.0, mfc=color, mec='k')
        ax.plot(p[-1, 0], p[-1, 1], 's', ms=9.0, mfc=color, mec='k')
        ax.annotate(name, (p[0, 0], p[0, 1]), textcoords='offset points', xytext=(8, 6),
                    fontsize='small', color=color, weight='bold')
    _labels(ax, global_frame, title + ' (start: circle, end: square)')
    ax.legend(loc='best', fontsize='small')
    return _save(fig, path)

def animation_frames(times: ArrayLike, max_frames: int = GIF_MAX_FRAMES) -> NDArray[np.intp]:
    """Sample indices of at most ``max_frames`` frames evenly spaced in time, last included."""
    t = np.asarray(times, dtype=np.float64)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f'times must be a non-empty 1-D array, got shape {t.shape}')
    if max_frames < 2:
        raise ValueError(f'max_frames must be >= 2, got {max_frames}')
    return _evenly(t, max_frames)


def _segments(segments: ArrayLike, name: str = 'segments') -> Array:
    seg = np.asarray(segments, dtype=np.float64)
    if seg.ndim != 3 or seg.shape[1:] != (2, 2) or seg.shape[0] == 0:
        raise ValueError(f'{name} must have shape (K, 2, 2) with K >= 1, got {seg.shape}')
    return seg


def _draw_room(ax: Axes, segments: Array, lw: float = 1.0) -> None:
    """The room's segments as lines under everything else, one legend entry."""
    xs = np.column_stack([segments[:, :, 0], np.full(segments.shape[0], np.nan)]).ravel()
    ys = np.column_stack([segments[:, :, 1], np.full(segments.shape[0], np.nan)]).ravel()
    ax.plot(xs, ys, '-', color=ROOM_COLOR, lw=lw, zorder=1.0,
            label=f'room ({segments.shape[0]} segments)')


def _scans(scans: list[tuple[float, ArrayLike]], name: str = 'scans') -> tuple[Array, list[Array]]:
    """``(K,)`` times (s, non-decreasing) and the ``(M_k, 2)`` points of each scan."""
    times = np.array([float(ts) for ts, _ in scans], dtype=np.float64)
    if times.size and np.any(np.diff(times) < 0):
        raise ValueError(f'{name} must be in time order')
    return times, [_points(pts, f'{name}[{k}]') for k, (_, pts) in enumerate(scans)]


def render_clouds(scans: list[tuple[float, ArrayLike]], poses: ArrayLike, path: PathLike, *,
                  segments: ArrayLike | None = None, global_frame: str = 'odom',
                  title: str = 'Clouds over the room, coloured by time') -> Path:
    """Every cloud's points over the room plan, coloured by their time, with the trajectory.

    ``scans``: ``(t s, (M, 2) points)`` in time order (global frame); ``poses`` ``(P, 3)``
    the trajectory (global frame); ``segments`` ``(K, 2, 2)`` the room (global frame, m).
    """
    times, clouds = _scans(scans)
    p = _poses(poses, 'poses')
    fig, ax = _figure((7.0, 6.0))
    if segments is not None:
        _draw_room(ax, _segments(segments))
    if clouds:
        pts = np.concatenate(clouds)
        when = np.repeat(times, [c.shape[0] for c in clouds])
        dots = ax.scatter(pts[:, 0], pts[:, 1], c=when, s=4.0, cmap=TIME_MAP, lw=0,
                          rasterized=True, zorder=2.0,
                          label=f'{len(clouds)} clouds ({pts.shape[0]} points)')
        fig.colorbar(dots, ax=ax, label='time [s]', shrink=0.8)
    ax.plot(p[:, 0], p[:, 1], '-', color=ROBOT_COLOR, lw=1.5, label='trajectory (base_link)')
    ax.plot(p[0, 0], p[0, 1], 'o', ms=8.0, mfc='tab:green', mec='k', label='start')
    ax.plot(p[-1, 0], p[-1, 1], 'o', ms=8.0, mfc=ROBOT_COLOR, mec='k', label='end')
    _labels(ax, global_frame, title)
    ax.legend(loc='best', fontsize='small')
    return _save(fig, path)


def render_animation(times: ArrayLike, poses: ArrayLike, path: PathLike, *,
                     boundary_poses: ArrayLike | None = None, global_frame: str = 'odom',
                     max_frames: int = GIF_MAX_FRAMES, fps: float = 10.0,
                     arrow_length: float = 0.4, size: float = 4.5,
                     title: str = 'Robot motion',
                     scans: list[tuple[float, ArrayLike]] | None = None,
                     segments: ArrayLike | None = None) -> Path:
    """Animated GIF of the motion: the path so far, the robot and its heading, time in the title.

    ``times`` ``(M,)`` s and ``poses`` ``(M, 3)`` (global frame); at most ``max_frames``
    frames, evenly spaced in time (Pillow writer, ``fps`` frames per second). With ``scans``
    (``(t s, (M, 2) points)`` in time order, on the clock of ``times``, global frame) each
    frame shows the latest scan at its time and, in grey, the scans swept before it; with
    ``segments`` ``(K, 2, 2)`` the room is drawn.
    """
    from PIL import Image

    p = _poses(poses, 'poses')
    t = np.asarray(times, dtype=np.float64)
    if t.shape != (p.shape[0],):
        raise ValueError(f'times must have shape ({p.shape[0]},), got {t.shape}')
    scan_t, clouds = _scans(scans or [])
    frames = animation_frames(t, max_frames)
    fig, ax = _figure((size, size))
    fig.set_dpi(80)
    # Fixed limits (the path, the scans and the room, plus an arrow's length): the view does
    # not jump.
    extent = [p[:, :2], *(c for c in clouds if c.size)]
    if segments is not None:
        room = _segments(segments)
        _draw_room(ax, room)
        extent.append(room.reshape(-1, 2))
    every = np.concatenate(extent)
    lo = every.min(axis=0) - arrow_length - 0.1
    hi = every.max(axis=0) + arrow_length + 0.1
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect('equal', adjustable='box')
    swept = np.concatenate(clouds) if clouds else np.zeros((0, 2))
    ends = np.cumsum([c.shape[0] for c in clouds])
    (trail_pts,) = ax.plot([], [], '.', ms=1.5, color=TRAIL_COLOR, label='swept before')
    (scan,) = ax.plot([], [], '.', ms=2.5, color=SCAN_COLOR, label='latest scan')
    if not clouds:
        trail_pts.remove()
        scan.remove()
    if boundary_poses is not None:
        b = _poses(boundary_poses, 'boundary_poses')
        ax.plot(b[:, 0], b[:, 1], 'o', ms=8.0, mfc='none', mec=CLOSED_FORM_COLOR, mew=1.5,
                label='closed form, action boundaries')
    ax.plot(p[0, 0], p[0, 1], 'o', ms=8.0, mfc='tab:green', mec='k', label='start')
    (trail,) = ax.plot([], [], '-', color=POINT_COLOR, lw=1.5, label='path so far')
    (robot,) = ax.plot([], [], 'o', ms=9.0, mfc=ROBOT_COLOR, mec='k', label='robot')
    heading = ax.quiver([p[0, 0]], [p[0, 1]], [np.cos(p[0, 2])], [np.sin(p[0, 2])], color='k',
                        angles='xy', scale_units='xy', scale=1.0 / arrow_length, width=0.008)
    _labels(ax, global_frame, title)
    fig.legend(loc='outside lower center', ncols=2, fontsize='x-small')
    # Lay the figure out once for the longest title; per-frame constrained layout is slow.
    ax.set_title(f'{title}, t = {t[-1] - t[0]:5.2f} s')
    fig.canvas.draw()
    fig.set_layout_engine('none')
    # Blitting: everything that stays is drawn once; each frame draws only what moves on
    # a copy of it, the same pixels. Ours and not matplotlib's FuncAnimation: saved with
    # PillowWriter it draws the whole figure for every frame (bench/bench_figures.py).
    # (in the order a full draw takes them: by zorder, then as added)
    moving = sorted([*([trail_pts, scan] if clouds else []), trail, robot, heading],
                    key=lambda a: a.get_zorder()) + [ax.title]
    for artist in moving:
        artist.set_animated(True)
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)
    images = []
    for i in frames:
        if clouds:
            k = int(np.searchsorted(scan_t, t[i], side='right')) - 1
            shown = clouds[k] if k >= 0 else swept[:0]
            scan.set_data(shown[:, 0], shown[:, 1])
            before = swept[: ends[k - 1]] if k >= 1 else swept[:0]
            trail_pts.set_data(before[:, 0], before[:, 1])
        trail.set_data(p[: i + 1, 0], p[: i + 1, 1])
        robot.set_data([p[i, 0]], [p[i, 1]])
        heading.set_offsets([[p[i, 0], p[i, 1]]])
        heading.set_UVC([np.cos(p[i, 2])], [np.sin(p[i, 2])])
        ax.set_title(f'{title}, t = {t[i] - t[0]:5.2f} s')
        fig.canvas.restore_region(background)
        for artist in moving:
            fig.draw_artist(artist)
        buffer = fig.canvas.buffer_rgba()
        images.append(Image.frombuffer('RGBA', (buffer.shape[1], buffer.shape[0]),
                                       bytes(buffer), 'raw', 'RGBA', 0, 1))
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    # One palette for every frame, from the last (which has every colour): no flicker.
    palette = images[-1].convert('RGB').quantize(colors=256)
    frames_p = [im.convert('RGB').quantize(palette=palette, dither=Image.Dither.NONE)
                for im in images]
    frames_p[0].save(out, save_all=True, append_images=frames_p[1:],
                     duration=int(1000 / fps), loop=0)
    return out



class MapImage(NamedTuple):
    """An occupancy grid to draw: ``values`` (height, width) int8 (-1, 0..100), row-major.

    Cell ``(i, j)`` = ``values[j, i]`` covers ``[i, i + 1) x [j, j + 1)`` x ``resolution`` m
    in the grid frame, placed at ``origin`` (m) turned by ``yaw`` (rad) in the global frame.
    """

    values: NDArray[np.int8]
    resolution: float
    origin: Array
    yaw: float = 0.0
    stamp_s: float = 0.0
    """Time of the map (s, for the animation's titles)."""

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


def _map_artist(ax: Axes, grid: MapImage) -> AxesImage:
    height, width = np.shape(grid.values)
    image = ax.imshow(map_rgb(grid.values), origin='lower', interpolation='nearest',
                      extent=(0.0, width * grid.resolution, 0.0, height * grid.resolution))
    _place(ax, image, grid)
    return image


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
    seg = np.asarray(segments, dtype=np.float64)
    if seg.ndim != 3 or seg.shape[1:] != (2, 2):
        raise ValueError(f'segments must have shape (K, 2, 2), got {seg.shape}')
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


def render_map(grid: MapImage, path: PathLike, *, segments: ArrayLike | None = None,
               global_frame: str = 'odom', room_label: str = 'room walls',
               title: str | None = None) -> Path:
    """The occupancy grid as an image (m, global frame), the room's segments over it.

    Free cells white, occupied black (gray in between, ``1 - v / 100``), unknown light blue;
    ``segments`` ``(K, 2, 2)`` (m, global frame) drawn as lines.
    """
    g = _map_image(grid)
    fig, ax = _figure((7.0, 6.4))
    ax.set_aspect('equal', adjustable='box')
    _map_artist(ax, g)
    seg = _room(ax, segments, room_label)
    _limits(ax, [g], seg)
    height, width = g.values.shape
    _labels(ax, global_frame, title or f'Occupancy map in {global_frame} ({width} x {height} '
            f'cells of {g.resolution:g} m)')
    _map_legend(ax, seg, room_label)
    return _save(fig, path)


def render_map_growth(grids: list[MapImage], path: PathLike, *,
                      segments: ArrayLike | None = None, global_frame: str = 'odom',
                      room_label: str = 'room walls', max_frames: int = GIF_MAX_FRAMES,
                      fps: float = 5.0, size: float = 5.0,
                      title: str = 'Occupancy map') -> Path:
    """Animated GIF of successive maps (the map growing), at most ``max_frames`` of them.

    Frames are evenly spaced in the maps' ``stamp_s`` (last included); the view holds every
    map and the segments, so it does not jump.
    """
    from matplotlib.animation import PillowWriter

    if not grids:
        raise ValueError('no maps to animate')
    gs = [_map_image(g) for g in grids]
    frames = animation_frames(np.array([g.stamp_s for g in gs]), max_frames)
    fig, ax = _figure((size, size))
    fig.set_dpi(80)
    ax.set_aspect('equal', adjustable='box')
    image = _map_artist(ax, gs[frames[0]])
    seg = _room(ax, segments, room_label)
    _limits(ax, gs, seg)
    _labels(ax, global_frame, title)
    _map_legend(ax, seg, room_label)
    t0 = gs[0].stamp_s
    ax.set_title(f'{title}, t = {gs[-1].stamp_s - t0:6.2f} s')
    fig.canvas.draw()
    fig.set_layout_engine('none')
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    writer = PillowWriter(fps=fps)
    with writer.saving(fig, str(out), dpi=80):
        for i in frames:
            _place(ax, image, gs[i])
            ax.set_title(f'{title}, t = {gs[i].stamp_s - t0:6.2f} s')
            writer.grab_frame()
    return out
