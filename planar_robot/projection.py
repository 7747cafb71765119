"""Laser scans to world points and point-cloud records (numpy only, no ROS).

Beam ``i`` at angle ``a_i = angle_min + i * angle_increment`` with range ``r_i`` is the laser
point ``p_i = [r_i cos a_i, r_i sin a_i, 1]``; its world point is ``laser2global_i @ p_i``,
where ``laser2global_i = base2global(t_i) @ laser2base`` is looked up at the beam's time
``t_i = stamp + i * time_increment`` (one transform for the whole scan when the scan is
instantaneous, ``time_increment == 0``). Only valid beams (``scan.valid_mask``) become points;
each keeps its beam index. No per-beam Python loop anywhere.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planar_robot._typing import SECOND_NS, Array
from planar_robot.scan import scan_points
from planar_robot.se2 import transform_points

__all__ = ['INDEX_DTYPE', 'beam_stamps', 'cloud_array', 'cloud_dtype', 'project_scan']

INDEX_DTYPE = np.dtype('<u4')
"""Beam index field type in cloud records (uint32)."""


def beam_stamps(stamp_ns: int, beams: int, time_increment: float) -> NDArray[np.int64]:
    """``(beams,)`` acquisition times (int ns) ``stamp + round(i * time_increment * 1e9)``.

    ``stamp_ns`` is the time of beam 0 (sensor_msgs/LaserScan: the header stamp is the
    acquisition time of the first ray); ``time_increment`` (s) may be negative.
    """
    if not np.isfinite(time_increment):
        raise ValueError(f'time_increment must be finite, got {time_increment}')
    offsets = np.rint(np.arange(beams, dtype=np.float64) * (time_increment * SECOND_NS))
    return np.int64(stamp_ns) + offsets.astype(np.int64)


def project_scan(ranges: ArrayLike, angle_min: float, angle_increment: float,
                 range_min: float, range_max: float,
                 laser2global: ArrayLike) -> tuple[Array, NDArray[np.intp]]:
    """World points of a scan's valid beams.

    ``ranges`` ``(N,)`` m; ``laser2global`` one ``(3, 3)`` transform for the scan or
    ``(N, 3, 3)``, one per beam. Returns ``(M, 2)`` points (m, global frame) and the
    ``(M,)`` indices of the valid beams they come from, in beam order. Raises ``ValueError``
    for non-finite angles or transforms of the wrong shape.
    """
    if not (math.isfinite(angle_min) and math.isfinite(angle_increment)):
        raise ValueError(f'angle_min and angle_increment must be finite, got {angle_min} '
                         f'and {angle_increment}')
    points, mask = scan_points(ranges, angle_min, angle_increment, range_min, range_max)
    T = np.asarray(laser2global, dtype=np.float64)
    index = np.flatnonzero(mask)
    valid = points.take(index, axis=0)  # take: several times faster than points[index]
    if T.shape == (3, 3):
        return transform_points(T, valid), index
    if T.shape != (mask.size, 3, 3):
        raise ValueError(f'laser2global must be (3, 3) or ({mask.size}, 3, 3) for '
                         f'{mask.size} beams, got shape {T.shape}')
    return transform_points(T.take(index, axis=0), valid), index


def cloud_dtype(intensity: bool = False) -> np.dtype:
    """Record of one cloud point: x, y, z float32 (m)[, intensity float32], index uint32.

    Packed little-endian, 16 bytes (20 with intensity); field offsets follow the order.
    """
    names = ['x', 'y', 'z'] + (['intensity'] if intensity else []) + ['index']
    formats = ['<f4'] * (len(names) - 1) + [INDEX_DTYPE.str]
    return np.dtype({'names': names, 'formats': formats})


def cloud_array(points: ArrayLike, index: ArrayLike, intensities: ArrayLike | None = None,
                z: float = 0.0) -> np.ndarray:
    """Structured ``(M,)`` cloud records from ``(M, 2)`` points (m) and ``(M,)`` beam indices.

    ``intensities`` is the scan's full ``(N,)`` array (picked by ``index``) or None; ``z`` is
    the height given to every point (planar world).
    """
    pts = np.asarray(points, dtype=np.float64)
    idx = np.asarray(index)
    if pts.ndim != 2 or pts.shape[1] != 2 or idx.shape != (pts.shape[0],):
        raise ValueError(f'need (M, 2) points and (M,) indices, got {pts.shape} and {idx.shape}')
    out = np.empty(pts.shape[0], dtype=cloud_dtype(intensities is not None))
    out['x'] = pts[:, 0]
    out['y'] = pts[:, 1]
    out['z'] = z
    if intensities is not None:
        out['intensity'] = np.asarray(intensities, dtype=np.float64)[idx]
    out['index'] = idx
    return out
