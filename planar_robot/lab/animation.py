"""The lab's motion GIF: the robot's path, heading and scans frame by frame (blitted)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planar_robot.lab import drawing
from planar_robot.lab.drawing import CLOSED_FORM_COLOR, POINT_COLOR, ROBOT_COLOR, PathLike

__all__ = ['GIF_MAX_FRAMES', 'SCAN_COLOR', 'TRAIL_COLOR', 'animation_frames', 'render_animation']

GIF_MAX_FRAMES = 60
TRAIL_COLOR = '0.75'
"""The points of the scans already swept."""
SCAN_COLOR = 'tab:purple'
"""The latest scan."""
ARROW_M = 0.4


def animation_frames(times: ArrayLike, max_frames: int = GIF_MAX_FRAMES) -> NDArray[np.intp]:
    """Sample indices of at most ``max_frames`` frames evenly spaced in time, last included."""
    t = np.asarray(times, dtype=np.float64)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f'times must be a non-empty 1-D array, got shape {t.shape}')
    if max_frames < 2:
        raise ValueError(f'max_frames must be >= 2, got {max_frames}')
    return drawing.evenly(t, max_frames)


def render_animation(times: ArrayLike, poses: ArrayLike, path: PathLike, *,
                     boundary_poses: ArrayLike | None = None, global_frame: str = 'odom',
                     max_frames: int = GIF_MAX_FRAMES, fps: float = 10.0,
                     scans: list[tuple[float, ArrayLike]] | None = None,
                     segments: ArrayLike | None = None) -> Path:
    """Animated GIF of the motion: the path so far, the robot and its heading, time in the title.

    ``times`` ``(M,)`` s, ``poses`` ``(M, 3)``, ``scans`` ``(t s, (N, 2) points)`` in time
    order on the clock of ``times``, ``segments`` ``(K, 2, 2)`` m; all in the global frame.
    """
    from PIL import Image

    p = drawing.check_poses(poses, 'poses')
    t = np.asarray(times, dtype=np.float64)
    if t.shape != (p.shape[0],):
        raise ValueError(f'times must have shape ({p.shape[0]},), got {t.shape}')
    scan_t, clouds = drawing.check_scans(scans or [])
    frames = animation_frames(t, max_frames)
    fig, ax = drawing.figure((4.5, 4.5))
    fig.set_dpi(80)
    # Fixed limits: the view does not jump.
    extent = [p[:, :2], *(c for c in clouds if c.size)]
    if segments is not None:
        room = drawing.check_segments(segments)
        drawing.draw_room(ax, room)
        extent.append(room.reshape(-1, 2))
    every = np.concatenate(extent)
    lo = every.min(axis=0) - ARROW_M - 0.1
    hi = every.max(axis=0) + ARROW_M + 0.1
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
        b = drawing.check_poses(boundary_poses, 'boundary_poses')
        ax.plot(b[:, 0], b[:, 1], 'o', ms=8.0, mfc='none', mec=CLOSED_FORM_COLOR, mew=1.5,
                label='closed form, action boundaries')
    ax.plot(p[0, 0], p[0, 1], 'o', ms=8.0, mfc='tab:green', mec='k', label='start')
    (trail,) = ax.plot([], [], '-', color=POINT_COLOR, lw=1.5, label='path so far')
    (robot,) = ax.plot([], [], 'o', ms=9.0, mfc=ROBOT_COLOR, mec='k', label='robot')
    heading = drawing.arrows(ax, p[:1], 'k', ARROW_M, width=0.008)
    title = 'Robot motion'
    drawing.labels(ax, global_frame, title)
    fig.legend(loc='outside lower center', ncols=2, fontsize='x-small')
    # Lay the figure out once for the longest title; per-frame constrained layout is slow.
    ax.set_title(f'{title}, t = {t[-1] - t[0]:5.2f} s')
    fig.canvas.draw()
    fig.set_layout_engine('none')
    # Blitting: what stays is drawn once, each frame only what moves (in a full draw's order:
    # by zorder, then as added). FuncAnimation saved with PillowWriter draws the whole figure
    # for every frame (bench/bench_figures.py).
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
