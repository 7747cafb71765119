"""SE(2): planar poses and 3x3 homogeneous transforms (numpy only, no ROS).

The pose ``(x, y, theta)`` of frame B in frame A is the transform ``B2A = [[R(theta), t],
[0, 0, 1]]``. Poses are ``(..., 3)``, transforms ``(..., 3, 3)``, in m and rad; the ``*_one``
functions take Python floats.
"""

from __future__ import annotations

import math
from typing import Any
import warnings

import numpy as np
from numpy.typing import ArrayLike

from planar_robot._typing import Array

__all__ = [
    'INTERPOLATIONS', 'NonPlanarRotationError', 'ORTHONORMAL_TOLERANCE', 'RIGID_IDENTITY', 'Rigid',
    'SERIES_BELOW',
    'Segment', 'along_one', 'along_segments', 'check_pose', 'check_transform', 'compose',
    'compose_rigid', 'interpolate', 'invert', 'invert_rigid', 'matrix_to_pose', 'planar_yaw',
    'pose_to_matrix', 'quaternion_to_yaw', 'rigid', 'segment_one', 'segment_table', 'sinc',
    'transform_points', 'wrap_angle', 'yaw_to_quaternion',
]

ORTHONORMAL_TOLERANCE = 1e-6  # largest |R^T R - I| entry and |det R - 1| of a rotation
SERIES_BELOW = 1e-3  # |u| (rad) below which sinc uses its Taylor series (the straight-line branch)
INTERPOLATIONS = ('arc', 'linear')  # interpolate's rules: constant twist, or tf2's chord


def wrap_angle(angle: ArrayLike) -> Array:
    """Wrap angles (rad) to (-pi, pi]; angles already in it are returned to the bit."""
    a = np.asarray(angle, dtype=np.float64)
    wrapped = np.pi - np.mod(np.pi - a, 2.0 * np.pi)
    # mod may round up to exactly 2 pi for tiny negative arguments: map -pi back to +pi.
    wrapped = np.where(wrapped <= -np.pi, np.pi, wrapped)
    return np.where((a > -np.pi) & (a <= np.pi), a, wrapped)


def sinc(u: ArrayLike) -> Array:
    """``sin(u) / u``, with its series ``1 - u^2/6 + u^4/120`` below ``SERIES_BELOW``."""
    u = np.asarray(u, dtype=np.float64)
    small = np.abs(u) < SERIES_BELOW
    safe = np.where(small, 1.0, u)
    u2 = u * u
    return np.where(small, 1.0 - u2 / 6.0 + u2 * u2 / 120.0, np.sin(safe) / safe)


def check_pose(pose: ArrayLike, name: str = 'pose') -> Array:
    """Return ``pose`` as a ``(..., 3)`` float array; raise ``ValueError`` if not finite."""
    p = np.asarray(pose, dtype=np.float64)
    if p.ndim == 0 or p.shape[-1] != 3:
        raise ValueError(f'{name} must be [x, y, theta] (last axis of length 3), '
                         f'got shape {p.shape}')
    if not np.all(np.isfinite(p)):
        raise ValueError(f'{name} must be finite, got {p.tolist()}')
    return p


def check_transform(A2B: ArrayLike, strict: bool = True, name: str = 'transform') -> Array:
    """Return ``A2B`` as a ``(..., 3, 3)`` float array after checking it is rigid.

    Raises ``ValueError`` (``name`` in the message) for a wrong shape, non-finite entries or
    a bottom row other than ``[0, 0, 1]``; a rotation part off by more than
    ``ORTHONORMAL_TOLERANCE`` raises when ``strict``, else warns (``UserWarning``).
    """
    T = np.asarray(A2B, dtype=np.float64)
    if T.ndim < 2 or T.shape[-2:] != (3, 3):
        raise ValueError(f'{name} must be a 3x3 homogeneous transform (shape (..., 3, 3)), '
                         f'got shape {T.shape}')
    if T.ndim == 2:  # one transform: the same checks on Python floats, 10 times faster
        rows = T.tolist()
        if not all(math.isfinite(v) for row in rows for v in row):
            raise ValueError(f'{name} must be finite, got {rows}')
        if rows[2] != [0.0, 0.0, 1.0]:
            raise ValueError(f'{name} must have the bottom row [0, 0, 1], got {rows[2]}')
        error = max(_rotation_errors(rows[0][0], rows[0][1], rows[1][0], rows[1][1]))
    else:
        flat = T.reshape(-1, 3, 3)
        for bad, what in ((~np.isfinite(flat).all(axis=(1, 2)), 'be finite, got {}'),
                          ((flat[:, 2] != (0.0, 0.0, 1.0)).any(axis=1),
                           'have the bottom row [0, 0, 1], got {}')):
            if bad.any():
                first = int(np.argmax(bad))
                shown = flat[first, 2] if 'bottom' in what else flat[first]
                raise ValueError(f'{name} must {what.format(shown.tolist())} '
                                 f'(transform {first} of {len(flat)})')
        error = max(float(np.max(e)) for e in _rotation_errors(
            flat[:, 0, 0], flat[:, 0, 1], flat[:, 1, 0], flat[:, 1, 1]))
    if error > ORTHONORMAL_TOLERANCE:
        message = (f'{name} must have a rotation as its upper-left 2x2 block (orthonormal, '
                   f'determinant +1): off by {error:.3g} > {ORTHONORMAL_TOLERANCE:g}')
        if strict:
            raise ValueError(message)
        warnings.warn(message, stacklevel=2)
    return T


def _rotation_errors(a: Any, b: Any, c: Any, d: Any) -> tuple[Any, ...]:
    """``|R^T R - I|`` and ``|det R - 1|`` of ``R = [[a, b], [c, d]]`` (floats or arrays)."""
    return (abs(a * a + c * c - 1.0), abs(b * b + d * d - 1.0), abs(a * b + c * d),
            abs(a * d - b * c - 1.0))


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


def matrix_to_pose(A2B: ArrayLike, check: bool = True) -> Array:
    """Pose ``(..., 3)`` ``[x, y, theta]`` of frame A in B, theta in (-pi, pi]."""
    T = check_transform(A2B) if check else np.asarray(A2B, dtype=np.float64)
    theta = wrap_angle(np.arctan2(T[..., 1, 0], T[..., 0, 0]))
    return np.stack([T[..., 0, 2], T[..., 1, 2], theta], axis=-1)


def invert(A2B: ArrayLike, check: bool = True) -> Array:
    """``B2A = [[R^T, -R^T t], [0, 0, 1]]`` of rigid transforms ``A2B`` ``(..., 3, 3)``."""
    T = check_transform(A2B) if check else np.asarray(A2B, dtype=np.float64)
    Rt = np.swapaxes(T[..., :2, :2], -1, -2)
    out = np.zeros(T.shape)
    out[..., :2, :2] = Rt
    out[..., :2, 2] = -np.einsum('...ij,...j->...i', Rt, T[..., :2, 2])
    out[..., 2, 2] = 1.0
    return out


def compose(*Ts: ArrayLike) -> Array:
    """``Ts[0] @ Ts[1] @ ...`` (batches broadcast): ``compose(B2A, C2B)`` is ``C2A``."""
    out = np.eye(3)
    for T in Ts:
        out = out @ np.asarray(T, dtype=np.float64)
    return out


def interpolate(pose_a: ArrayLike, pose_b: ArrayLike, fraction: ArrayLike,
                rule: str = 'arc') -> Array:
    """Poses ``(..., 3)`` a ``fraction`` of the way from ``pose_a`` to ``pose_b`` (0 -> a, 1 -> b).

    ``'arc'``: along the constant body twist ``a @ exp(f log(a^-1 b))`` (exact for a
    differential drive at constant wheel speeds), in closed form ``[x, y] = a_xy + f sinc(f h)
    / sinc(h) R((f - 1) h) (b_xy - a_xy)``, ``h = d / 2``; ``'linear'``: tf2's chord. Theta is
    ``th_a + f d``, ``d = wrap(th_b - th_a)``, not wrapped: ``fraction = 0`` gives ``pose_a``.
    """
    return along_segments(segment_table(pose_a, pose_b), fraction, rule)


def segment_table(pose_a: ArrayLike, pose_b: ArrayLike) -> Array:
    """``(..., 7)`` rows ``[x_a, y_a, th_a, dx, dy, d, sinc(d / 2)]`` of pairs of poses (m, rad).

    ``[dx, dy] = b_xy - a_xy``, ``d = wrap(th_b - th_a)``: made once per pair of samples.
    """
    a = np.asarray(pose_a, dtype=np.float64)
    b = np.asarray(pose_b, dtype=np.float64)
    d = wrap_angle(b[..., 2] - a[..., 2])
    x, y, th = np.broadcast_arrays(a[..., 0], a[..., 1], a[..., 2])
    return np.stack([x, y, th, b[..., 0] - a[..., 0], b[..., 1] - a[..., 1], d,
                     sinc(0.5 * d)], axis=-1)


def along_segments(table: ArrayLike, fraction: ArrayLike, rule: str = 'arc') -> Array:
    """Poses ``(..., 3)`` at ``fraction`` along ``segment_table`` rows, as ``interpolate``."""
    if rule not in INTERPOLATIONS:
        raise ValueError(f'rule must be one of {INTERPOLATIONS}, got {rule!r}')
    t = np.asarray(table, dtype=np.float64)
    f = np.asarray(fraction, dtype=np.float64)
    xa, ya, tha, dx, dy, d = (t[..., i] for i in range(6))
    theta = tha + f * d
    if rule == 'linear':
        x, y = xa + f * dx, ya + f * dy
    else:
        h = 0.5 * d
        fh = f * h
        k = f * sinc(fh) / t[..., 6]
        phi = fh - h
        c, s = np.cos(phi), np.sin(phi)
        x = xa + k * (c * dx - s * dy)
        y = ya + k * (s * dx + c * dy)
    x, y, theta = np.broadcast_arrays(x, y, theta)
    return np.stack([x, y, theta], axis=-1)


Segment = tuple[float, float, float, float, float, float, float]
"""One row of ``segment_table`` as Python floats: ``(x_a, y_a, th_a, dx, dy, d, sinc(d/2))``."""


def segment_one(pose_a: tuple[float, float, float],
                pose_b: tuple[float, float, float]) -> Segment:
    """``segment_table`` of one pair of poses, on Python floats."""
    xa, ya, tha = pose_a
    d = pose_b[2] - tha
    if not -math.pi < d <= math.pi:
        d = float(wrap_angle(d))
    return xa, ya, tha, pose_b[0] - xa, pose_b[1] - ya, d, _sinc_one(0.5 * d)


def along_one(segment: Segment, fraction: float,
              rule: str = 'arc') -> tuple[float, float, float]:
    """``along_segments`` of one ``segment_one`` row, on Python floats."""
    xa, ya, tha, dx, dy, d, sinc_h = segment
    theta = tha + fraction * d
    if rule == 'linear':
        return xa + fraction * dx, ya + fraction * dy, theta
    if rule != 'arc':
        raise ValueError(f'rule must be one of {INTERPOLATIONS}, got {rule!r}')
    h = 0.5 * d
    fh = fraction * h
    k = fraction * _sinc_one(fh) / sinc_h
    phi = fh - h
    c, s = math.cos(phi), math.sin(phi)
    return xa + k * (c * dx - s * dy), ya + k * (s * dx + c * dy), theta


def _sinc_one(u: float) -> float:
    """``sinc`` of one Python float, same branches."""
    if abs(u) < SERIES_BELOW:
        u2 = u * u
        return 1.0 - u2 / 6.0 + u2 * u2 / 120.0
    return math.sin(u) / u


Rigid = tuple[Any, Any]
"""A rigid transform as complex ``(q, t) = (e^(i th), x + iy)``: point ``p`` maps to ``q p + t``.

Python complex for one transform, ``(M,)`` complex arrays for M: one code for both."""
RIGID_IDENTITY: Rigid = (1.0 + 0.0j, 0.0j)


def rigid(x: float, y: float, theta: float) -> Rigid:
    """The ``Rigid`` of one pose (m, m, rad)."""
    return complex(math.cos(theta), math.sin(theta)), complex(x, y)


def compose_rigid(B2C: Rigid, A2B: Rigid) -> Rigid:
    """``A2C = B2C @ A2B``: ``(q1 q2, q1 t2 + t1)``."""
    q1, t1 = B2C
    q2, t2 = A2B
    return q1 * q2, q1 * t2 + t1


def invert_rigid(A2B: Rigid) -> Rigid:
    """``B2A``: ``(conj q, -conj(q) t)``, the complex form of ``[R^T, -R^T t]``."""
    q, t = A2B
    qi = q.conjugate()
    return qi, -(qi * t)


def transform_points(A2B: ArrayLike, points_A: ArrayLike, check: bool = True) -> Array:
    """``(N, 2)`` points in frame B of ``points_A`` ``(N, 2)``; ``A2B`` (3, 3) or one per point."""
    T = check_transform(A2B) if check else np.asarray(A2B, dtype=np.float64)
    pts = np.asarray(points_A, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f'points must have shape (N, 2), got {pts.shape}')
    if T.ndim == 2:
        return pts @ T[:2, :2].T + T[:2, 2]
    if T.shape != (pts.shape[0], 3, 3):
        raise ValueError(f'need one (3, 3) transform or one per point ({pts.shape[0]}, 3, 3), '
                         f'got shape {T.shape}')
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


PLANAR_TOLERANCE = 1e-6  # largest |x|, |y| of a unit quaternion taken as a rotation about z


def planar_yaw(q: ArrayLike, tolerance: float = PLANAR_TOLERANCE) -> float:
    """Yaw (rad, (-pi, pi]) of a quaternion ``[x, y, z, w]`` that rotates about z only.

    Raises ``ValueError`` for a non-finite or zero quaternion, ``NonPlanarRotationError``
    when the normalized ``|x|`` or ``|y|`` exceeds ``tolerance`` (a wheel turning on its axle).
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
