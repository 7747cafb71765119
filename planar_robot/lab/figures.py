"""The lab's still figures of scans and trajectories: arrays in, PNG files out.

Each function draws one figure of arrays in a named frame and returns the file's path.
"""

from __future__ import annotations

from pathlib import Path

from matplotlib.axes import Axes
from matplotlib.figure import Figure
import numpy as np
from numpy.typing import ArrayLike

from planar_robot._typing import Array
from planar_robot.lab import drawing
from planar_robot.lab.drawing import CLOSED_FORM_COLOR, LASER_COLOR, POINT_COLOR, ROBOT_COLOR

__all__ = [
    'ARROW_COUNT', 'motion_length', 'render_clouds', 'render_positions', 'render_scan_global',
    'render_scan_laser', 'render_trajectories', 'render_trajectory',
]

TIME_MAP = 'viridis'
ARROW_COUNT = 16
"""Heading arrows drawn along a measured trajectory (evenly spaced along the motion)."""
ARROW_M = 0.15


def _scatter_points(ax: Axes, points: Array, label: str) -> None:
    """Plot the finite points (NaN marks an invalid beam)."""
    finite = np.all(np.isfinite(points), axis=1)
    ax.plot(points[finite, 0], points[finite, 1], 'o', ms=3.0, color=POINT_COLOR,
            label=f'{label} ({int(finite.sum())} points)')


def _pose_marker(ax: Axes, pose: Array, color: str, label: str, arrow: float,
                 zorder: float = 3.0) -> None:
    """A filled marker at the pose's position and an arrow ``arrow`` m long along its heading."""
    ax.plot(pose[0], pose[1], 'o', ms=10.0, mfc=color, mec='k', label=label, zorder=zorder)
    ax.quiver(pose[0], pose[1], np.cos(pose[2]), np.sin(pose[2]), color=color,
              angles='xy', scale_units='xy', scale=1.0 / arrow, width=0.006, zorder=zorder)


def _finish(fig: Figure, ax: Axes, frame: str, title: str, path: drawing.PathLike) -> Path:
    """Label the axes in ``frame``, add the legend, write the file; its path."""
    drawing.labels(ax, frame, title)
    ax.legend(loc='best', fontsize='small')
    return drawing.save(fig, path)


def render_scan_laser(points_laser: ArrayLike, path: drawing.PathLike, *,
                      laser_frame: str = 'laser') -> Path:
    """Scan points ``(N, 2)`` (m, laser frame; NaN rows = invalid beams) with the sensor origin."""
    pts = drawing.check_points(points_laser, 'points_laser')
    fig, ax = drawing.figure()
    _scatter_points(ax, pts, 'scan')
    _pose_marker(ax, np.zeros(3), LASER_COLOR, f'{laser_frame} origin (x forward)', 0.5)
    return _finish(fig, ax, laser_frame, 'Laser scan in the laser frame', path)


def render_positions(base_pose: ArrayLike, laser_pose: ArrayLike, path: drawing.PathLike, *,
                     global_frame: str = 'odom', base_frame: str = 'base_link',
                     laser_frame: str = 'laser') -> Path:
    """Robot and laser poses (m, m, rad; both in the global frame), arrows along their x axes."""
    base = drawing.check_poses(np.atleast_2d(base_pose), 'base_pose')[0]
    laser = drawing.check_poses(np.atleast_2d(laser_pose), 'laser_pose')[0]
    fig, ax = drawing.figure()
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
    half = 0.5 + 0.5 * float(np.max(np.abs(laser[:2] - base[:2])))
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    drawing.labels(ax, global_frame, f'Robot and laser in the global frame ({global_frame})')
    ax.legend(loc='upper right', fontsize='small', title='arrows: x axis of each frame',
              title_fontsize='small')
    return drawing.save(fig, path)


def render_scan_global(points_global: ArrayLike, base_pose: ArrayLike, laser_pose: ArrayLike,
                       path: drawing.PathLike, *, global_frame: str = 'odom',
                       base_frame: str = 'base_link', laser_frame: str = 'laser',
                       points_label: str = 'scan', title: str = '') -> Path:
    """Scan points ``(N, 2)`` (m, global frame) with the robot and laser poses (global frame)."""
    pts = drawing.check_points(points_global, 'points_global')
    base = drawing.check_poses(np.atleast_2d(base_pose), 'base_pose')[0]
    laser = drawing.check_poses(np.atleast_2d(laser_pose), 'laser_pose')[0]
    fig, ax = drawing.figure()
    _scatter_points(ax, pts, points_label)
    _pose_marker(ax, base, ROBOT_COLOR, f'robot {base_frame}', 0.8)
    _pose_marker(ax, laser, LASER_COLOR, f'laser {laser_frame}', 0.8)
    return _finish(fig, ax, global_frame,
                   title or f'Scan in the global frame ({global_frame})', path)


def motion_length(poses: Array, turn_radius: float = 0.1) -> Array:
    """(M,) cumulative motion along ``poses``: path length plus ``turn_radius`` * |turn| (m).

    So heading arrows spread over turns in place too, and none pile up at rest.
    """
    step = np.hypot(np.diff(poses[:, 0]), np.diff(poses[:, 1]))
    turn = np.abs(np.diff(np.unwrap(poses[:, 2])))
    return np.concatenate([[0.0], np.cumsum(step + turn_radius * turn)])


def _boundary_labels(boundary: Array, tol: float = 1e-3) -> list[tuple[str, Array]]:
    """Number the boundary poses (0 = start, k = after action k); coinciding ones share ``5,6``."""
    groups: list[tuple[list[int], Array]] = []
    for i, xy in enumerate(boundary[:, :2]):
        for members, at in groups:
            if np.hypot(*(xy - at)) < tol:
                members.append(i)
                break
        else:
            groups.append(([i], xy))
    return [(','.join(map(str, members)), at) for members, at in groups]


def render_trajectory(poses: ArrayLike, path: drawing.PathLike, *,
                      boundary_poses: ArrayLike | None = None, global_frame: str = 'odom') -> Path:
    """Measured trajectory ``(M, 3)`` (global frame) with start/end markers and heading arrows.

    ``boundary_poses`` ``(K + 1, 3)``: the closed-form poses at the action boundaries.
    """
    p = drawing.check_poses(poses, 'poses')
    fig, ax = drawing.figure()
    ax.plot(p[:, 0], p[:, 1], '-', color=POINT_COLOR, lw=1.5,
            label=f'measured ({p.shape[0]} poses)')
    drawing.arrows(ax, p[drawing.evenly(motion_length(p), ARROW_COUNT)], 'k', ARROW_M,
                   label='heading (measured)')
    if boundary_poses is not None:
        b = drawing.check_poses(boundary_poses, 'boundary_poses')
        ax.plot(b[:, 0], b[:, 1], 'o', ms=11.0, mfc='none', mec=CLOSED_FORM_COLOR, mew=2.0,
                label='closed form, action boundaries')
        drawing.arrows(ax, b, CLOSED_FORM_COLOR, ARROW_M)
        for label, (x, y) in _boundary_labels(b):
            ax.annotate(label, (x, y), textcoords='offset points', xytext=(8, -12),
                        fontsize='small', color=CLOSED_FORM_COLOR, weight='bold')
    ax.plot(p[0, 0], p[0, 1], 'o', ms=10.0, mfc='tab:green', mec='k', label='start')
    ax.plot(p[-1, 0], p[-1, 1], 'o', ms=10.0, mfc=ROBOT_COLOR, mec='k', label='end')
    return _finish(fig, ax, global_frame, 'Robot trajectory', path)


def render_trajectories(trajectories: dict[str, ArrayLike], path: drawing.PathLike, *,
                        global_frame: str = 'odom') -> Path:
    """Several robots' trajectories ``name -> (M, 3)`` in one figure, a colour each."""
    if not trajectories:
        raise ValueError('trajectories must name at least one robot')
    fig, ax = drawing.figure()
    colors = ['tab:blue', 'tab:red', 'tab:green', 'tab:purple', 'tab:cyan', 'tab:olive',
              'tab:pink', 'tab:gray']
    for k, (name, poses) in enumerate(sorted(trajectories.items())):
        p = drawing.check_poses(poses, f'trajectories[{name!r}]')
        color = colors[k % len(colors)]
        ax.plot(p[:, 0], p[:, 1], '-', color=color, lw=1.5, label=f'{name} ({p.shape[0]} poses)')
        drawing.arrows(ax, p[drawing.evenly(motion_length(p), ARROW_COUNT)], color, ARROW_M)
        ax.plot(p[0, 0], p[0, 1], 'o', ms=9.0, mfc=color, mec='k')
        ax.plot(p[-1, 0], p[-1, 1], 's', ms=9.0, mfc=color, mec='k')
        ax.annotate(name, (p[0, 0], p[0, 1]), textcoords='offset points', xytext=(8, 6),
                    fontsize='small', color=color, weight='bold')
    return _finish(fig, ax, global_frame, 'Robot trajectories (start: circle, end: square)', path)


def render_clouds(scans: list[tuple[float, ArrayLike]], poses: ArrayLike,
                  path: drawing.PathLike, *, segments: ArrayLike | None = None,
                  global_frame: str = 'odom') -> Path:
    """Every cloud's points over the room plan, coloured by their time, with the trajectory.

    ``scans``: ``(t s, (M, 2) points)`` in time order; ``poses`` ``(P, 3)``; ``segments``
    ``(K, 2, 2)`` m; all in the global frame.
    """
    times, clouds = drawing.check_scans(scans)
    p = drawing.check_poses(poses, 'poses')
    fig, ax = drawing.figure((7.0, 6.0))
    if segments is not None:
        drawing.draw_room(ax, drawing.check_segments(segments))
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
    return _finish(fig, ax, global_frame, 'Clouds over the room, coloured by time', path)
