"""Exact differential-drive kinematics (numpy only, no ROS).

``v = (v_r + v_l) / 2``, ``w = (v_r - v_l) / l`` (the lab text halves twice). The ICC arc
``x' = x - R sin th + R sin(th + w t)`` (R = v / w) is written with the half-angle identity,
``x' = x + v t cos(th + w t / 2) sinc(w t / 2)`` (and sin for y), exact as ``w -> 0``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from planar_robot._typing import Array
from planar_robot.se2 import SERIES_BELOW, check_pose, wrap_angle
from planar_robot.se2 import sinc as _sinc

__all__ = [
    'SERIES_BELOW', 'Trajectory', 'body_to_wheels', 'check_actions', 'diffdrive', 'pose_at',
    'simulate', 'wheel_linear_speed', 'wheels_to_body',
]


def wheel_linear_speed(phi_dot: ArrayLike, wheel_radius: float) -> Array:
    """Linear rim speed ``r * phi_dot`` (m/s) of wheels spinning at ``phi_dot`` (rad/s)."""
    if not wheel_radius > 0.0:
        raise ValueError(f'wheel_radius must be > 0 m, got {wheel_radius}')
    return wheel_radius * np.asarray(phi_dot, dtype=np.float64)


def wheels_to_body(v_left: ArrayLike, v_right: ArrayLike,
                   wheel_separation: float) -> tuple[Array, Array]:
    """Body twist ``(v, w)`` (m/s, rad/s) from linear wheel speeds (m/s)."""
    _check_separation(wheel_separation)
    vl = np.asarray(v_left, dtype=np.float64)
    vr = np.asarray(v_right, dtype=np.float64)
    return 0.5 * (vr + vl), (vr - vl) / wheel_separation


def body_to_wheels(v: ArrayLike, w: ArrayLike, wheel_separation: float) -> tuple[Array, Array]:
    """Linear wheel speeds ``(v_left, v_right)`` (m/s) for a body twist ``(v, w)``."""
    _check_separation(wheel_separation)
    v = np.asarray(v, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)
    half = 0.5 * wheel_separation * w
    return v - half, v + half


def diffdrive(pose: ArrayLike, v_left: ArrayLike, v_right: ArrayLike, t: ArrayLike,
              wheel_separation: float) -> Array:
    """Pose ``(..., 3)`` after ``t`` s at wheel speeds (m/s) from ``pose``: the exact ICC arc.

    Arguments broadcast against ``pose[..., 0]``; theta is wrapped to (-pi, pi].
    """
    p = check_pose(pose)
    v, w = wheels_to_body(v_left, v_right, wheel_separation)
    t = np.asarray(t, dtype=np.float64)
    half = 0.5 * w * t
    chord = v * t * _sinc(half)
    heading = p[..., 2] + half
    x = p[..., 0] + chord * np.cos(heading)
    y = p[..., 1] + chord * np.sin(heading)
    theta = wrap_angle(p[..., 2] + w * t)
    x, y, theta = np.broadcast_arrays(x, y, theta)
    return np.stack([x, y, theta], axis=-1)


def check_actions(actions: ArrayLike) -> Array:
    """``(K, 3)`` rows (v_left m/s, v_right m/s, duration s); ``ValueError`` names a bad row."""
    a = np.asarray(actions, dtype=np.float64)
    if a.ndim == 1 and a.size == 3:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError('actions must be rows of (v_left, v_right, duration), '
                         f'got shape {a.shape}')
    bad = ~np.all(np.isfinite(a), axis=1) | (a[:, 2] < 0.0)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f'action row {i} is invalid: {a[i].tolist()} '
                         '(values must be finite and the duration >= 0)')
    return a


class Trajectory(NamedTuple):
    """Sampled motion: ``times`` (M,) s from the start and ``poses`` (M, 3) [x, y, theta]."""

    times: Array
    poses: Array


def simulate(pose0: ArrayLike, actions: ArrayLike, wheel_separation: float,
             dt: float | None = None) -> Trajectory:
    """Drive through ``actions`` from ``pose0``: the K+1 boundary poses, or every ``dt`` s.

    With ``dt`` each action's end is sampled too (the lab's ``round(t/dt)`` drops it).
    """
    p = check_pose(pose0, 'pose0')
    if p.ndim != 1:
        raise ValueError(f'pose0 must be one pose [x, y, theta], got shape {p.shape}')
    a = check_actions(actions)
    if dt is not None and not (np.isfinite(dt) and dt > 0.0):
        raise ValueError(f'dt must be a finite number > 0 s, got {dt}')
    times = [np.zeros(1)]
    poses = [p[None, :]]
    t0 = 0.0
    for vl, vr, duration in a:
        if dt is None:
            offsets = np.array([duration])
        else:
            k = int(np.floor(duration / dt + 1e-9))
            offsets = np.arange(1, k + 1) * dt
            offsets = offsets[offsets < duration - 1e-12]
            offsets = np.append(offsets, duration)
        poses.append(diffdrive(p, vl, vr, offsets, wheel_separation))
        times.append(t0 + offsets)
        # The next action starts from this one's exact end pose, not from a sampled one.
        p = poses[-1][-1]
        t0 += duration
    return Trajectory(np.concatenate(times), np.concatenate(poses))


def pose_at(pose0: ArrayLike, actions: ArrayLike, wheel_separation: float,
            t: ArrayLike) -> Array:
    """Poses at times ``t`` (s from the start, any shape); still before 0 and after the end."""
    a = check_actions(actions)
    boundary = simulate(pose0, a, wheel_separation).poses
    starts = np.concatenate([[0.0], np.cumsum(a[:, 2])])
    t = np.asarray(t, dtype=np.float64)
    idx = np.clip(np.searchsorted(starts, t, side='right') - 1, 0, len(a))
    padded = np.vstack([a, [[0.0, 0.0, np.inf]]])
    elapsed = np.clip(t - starts[idx], 0.0, None)
    return diffdrive(boundary[idx], padded[idx, 0], padded[idx, 1], elapsed, wheel_separation)


def _check_separation(wheel_separation: float) -> None:
    if not (np.isfinite(wheel_separation) and wheel_separation > 0.0):
        raise ValueError(f'wheel_separation must be a finite number > 0 m, got {wheel_separation}')
