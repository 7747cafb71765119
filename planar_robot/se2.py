"""SE(2): planar poses and 3x3 homogeneous transforms (numpy only, no ROS).

A pose ``(x, y, theta)`` of frame B in frame A is the transform ``B2A`` (a point in B's
coordinates times ``B2A`` gives its coordinates in A)::

    B2A = [[cos th, -sin th, x],
           [sin th,  cos th, y],
           [0,       0,      1]]

Names say the direction: ``laser2odom = base2odom @ laser2base``. Every function accepts
batches: poses ``(..., 3)``, transforms ``(..., 3, 3)``. Units are metres and radians.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from planar_robot._typing import Array

__all__ = [
    'NonPlanarRotationError', 'check_pose', 'compose', 'invert', 'matrix_to_pose', 'planar_yaw',
    'pose_to_matrix', 'quaternion_to_yaw',
    'relative_pose', 'transform_points', 'wrap_angle', 'yaw_to_quaternion',
]


def wrap_angle(angle: ArrayLike) -> Array:
    """Wrap angles (rad) to (-pi, pi], the convention of ROS messages.

    ``pi - ((pi - a) mod 2 pi)``; the lab's ``mod(a, 2 pi)`` gives [0, 2 pi) instead.
    """
    a = np.asarray(angle, dtype=np.float64)
    wrapped = np.pi - np.mod(np.pi - a, 2.0 * np.pi)
    # mod may round up to exactly 2 pi for tiny negative arguments: map -pi back to +pi.
    return np.where(wrapped <= -np.pi, np.pi, wrapped)


def check_pose(pose: ArrayLike, name: str = 'pose') -> Array:
    """Return ``pose`` as a ``(..., 3)`` float array; raise ``ValueError`` if not finite."""
    p = np.asarray(pose, dtype=np.float64)
    if p.ndim == 0 or p.shape[-1] != 3:
        raise ValueError(f'{name} must be [x, y, theta] (last axis of length 3), '
                         f'got shape {p.shape}')
    if not np.all(np.isfinite(p)):
        raise ValueError(f'{name} must be finite, got {p.tolist()}')
    return p


def pose_to_matrix(x: ArrayLike, y: ArrayLike, theta: ArrayLike) -> Array:
    """Homogeneous transform ``(..., 3, 3)`` of the pose ``(x, y, theta)`` (m, m, rad)."""
    x, y, theta = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (x, y, theta)))
    c, s = np.cos(theta), np.sin(theta)
    T = np.zeros(x.shape + (3, 3))
    T[..., 0, 0] = c
    T[..., 0, 1] = -s
    T[..., 0, 2] = x
    T[..., 1, 0] = s
    T[..., 1, 1] = c
    T[..., 1, 2] = y
    T[..., 2, 2] = 1.0
    return T


def matrix_to_pose(T: ArrayLike) -> Array:
    """Pose ``(..., 3)`` = ``[x, y, theta]`` of a homogeneous transform; theta in (-pi, pi]."""
    T = np.asarray(T, dtype=np.float64)
    theta = wrap_angle(np.arctan2(T[..., 1, 0], T[..., 0, 0]))
    return np.stack([T[..., 0, 2], T[..., 1, 2], theta], axis=-1)


def invert(T: ArrayLike) -> Array:
    """Inverse of rigid transforms in closed form: ``[[R^T, -R^T t], [0 0 1]]``.

    (The lab text prints the bottom row as ``0 1 1``; it is ``0 0 1``.)
    """
    T = np.asarray(T, dtype=np.float64)
    R = T[..., :2, :2]
    t = T[..., :2, 2]
    Rt = np.swapaxes(R, -1, -2)
    out = np.zeros(T.shape)
    out[..., :2, :2] = Rt
    out[..., :2, 2] = -np.einsum('...ij,...j->...i', Rt, t)
    out[..., 2, 2] = 1.0
    return out


def compose(*Ts: ArrayLike) -> Array:
    """Product ``Ts[0] @ Ts[1] @ ...`` (batches broadcast); ``compose()`` is the identity."""
    out = np.eye(3)
    for T in Ts:
        out = out @ np.asarray(T, dtype=np.float64)
    return out


def relative_pose(pose_a: ArrayLike, pose_b: ArrayLike) -> Array:
    """Pose b expressed in frame a (``T_a^-1 T_b``), both given in a common frame.

    Closed form (the lab's printed T12 has wrong entries; this is the corrected one)::

        theta = th_b - th_a
        x =  cos th_a (x_b - x_a) + sin th_a (y_b - y_a)
        y = -sin th_a (x_b - x_a) + cos th_a (y_b - y_a)
    """
    a = check_pose(pose_a, 'pose_a')
    b = check_pose(pose_b, 'pose_b')
    dx = b[..., 0] - a[..., 0]
    dy = b[..., 1] - a[..., 1]
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[..., 2] - a[..., 2])],
                    axis=-1)


def transform_points(T: ArrayLike, points: ArrayLike) -> Array:
    """Apply ``T`` (3, 3) to ``(N, 2)`` points: ``T @ [px, py, 1]^T``, returned as ``(N, 2)``.

    ``T`` may also be a batch ``(N, 3, 3)``, one transform per point (per-beam projection).
    """
    T = np.asarray(T, dtype=np.float64)
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f'points must have shape (N, 2), got {pts.shape}')
    if T.ndim == 2:
        return pts @ T[:2, :2].T + T[:2, 2]
    return np.einsum('nij,nj->ni', T[..., :2, :2], pts) + T[..., :2, 2]


def yaw_to_quaternion(yaw: ArrayLike) -> Array:
    """Unit quaternion ``(..., 4)`` as ``[x, y, z, w]`` for a rotation of ``yaw`` about z."""
    half = 0.5 * np.asarray(yaw, dtype=np.float64)
    zeros = np.zeros_like(half)
    return np.stack([zeros, zeros, np.sin(half), np.cos(half)], axis=-1)


def quaternion_to_yaw(q: ArrayLike) -> Array:
    """Yaw (rad, (-pi, pi]) of quaternions ``(..., 4)`` ``[x, y, z, w]`` (need not be planar)."""
    q = np.asarray(q, dtype=np.float64)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return wrap_angle(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


class NonPlanarRotationError(ValueError):
    """A rotation that also rolls or pitches: it has no planar (yaw-only) form."""


PLANAR_TOLERANCE = 1e-6
"""Largest |x|, |y| of a unit quaternion still taken as a rotation about z alone."""


def planar_yaw(q: ArrayLike, tolerance: float = PLANAR_TOLERANCE) -> float:
    """Yaw (rad, (-pi, pi]) of a quaternion ``[x, y, z, w]`` that rotates about z only.

    Raises ``ValueError`` for a non-finite or zero quaternion, and its subclass
    ``NonPlanarRotationError`` for one that also rolls or pitches (``|x|`` or ``|y|`` of the
    normalized quaternion above ``tolerance``): such a 3D link (a wheel turning on its
    axle) has no planar pose.
    """
    v = np.asarray(q, dtype=np.float64)
    norm = float(np.linalg.norm(v)) if v.shape == (4,) else 0.0
    if not (np.isfinite(norm) and norm > 0.0):
        raise ValueError(f'quaternion must be 4 finite numbers, not all 0, got {v.tolist()}')
    x, y, z, w = v / norm
    if abs(x) > tolerance or abs(y) > tolerance:
        raise NonPlanarRotationError(
            f'rotation [{x:.3g}, {y:.3g}, {z:.3g}, {w:.3g}] is not about z alone '
            '(it rolls or pitches): not a planar link')
    return float(wrap_angle(2.0 * np.arctan2(z, w)))
