"""Laser scans to world points and point-cloud records (numpy only, no ROS).

A valid beam's world point is ``laser2global_i @ [r_i cos a_i, r_i sin a_i, 1]``, with one
transform per scan or one per beam time; each point keeps its beam index.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planar_robot._typing import SECOND_NS, Array
from planar_robot.scan import beam_phasors, check_ranges, valid_mask
from planar_robot.se2 import check_transform

__all__ = [
    'INDEX_DTYPE', 'beam_stamps', 'cloud_array', 'cloud_dtype', 'project_scan', 'scan_cloud',
]

INDEX_DTYPE = np.dtype('<u4')  # beam index field type in cloud records (uint32)


def beam_stamps(stamp_ns: int, beams: int, time_increment: float) -> NDArray[np.int64]:
    """``(beams,)`` times (int ns) ``stamp + round(i * time_increment * 1e9)``; beam 0 at stamp."""
    if not np.isfinite(time_increment):
        raise ValueError(f'time_increment must be finite, got {time_increment}')
    offsets = np.rint(np.arange(beams, dtype=np.float64) * (time_increment * SECOND_NS))
    return np.int64(stamp_ns) + offsets.astype(np.int64)


def project_scan(ranges: ArrayLike, angle_min: float, angle_increment: float,
                 range_min: float, range_max: float, laser2global: ArrayLike,
                 check: bool = True) -> tuple[Array, NDArray[np.intp]]:
    """``(M, 2)`` points (m, global frame) of the valid beams and their ``(M,)`` indices.

    ``ranges`` ``(N,)`` m; ``laser2global`` ``(3, 3)`` or ``(N, 3, 3)``, one per beam (not
    checked with ``check=False``: a frame graph's lookups are rigid). Points are rotated as
    complex numbers, ``(c + 1j s) p_i + (x + 1j y)``. Raises ``ValueError`` for bad input.
    """
    r, index, T = _valid_beams(ranges, angle_min, angle_increment, range_min, range_max,
                               laser2global, check)
    rotated, shift = _rotated(r, index, angle_min, angle_increment, T)
    rotated += shift
    return rotated.view(np.float64).reshape(-1, 2), index


def scan_cloud(ranges: ArrayLike, angle_min: float, angle_increment: float,
               range_min: float, range_max: float, laser2global: ArrayLike,
               intensities: ArrayLike | None = None, z: float = 0.0,
               check: bool = True) -> np.ndarray:
    """``cloud_array(*project_scan(...), intensities, z)`` in one pass: the same records."""
    r, index, T = _valid_beams(ranges, angle_min, angle_increment, range_min, range_max,
                               laser2global, check)
    rotated, shift = _rotated(r, index, angle_min, angle_increment, T)
    if intensities is None:  # 16-byte records: x, y are a complex64, written in place
        block = np.zeros((index.size, 4), dtype=np.float32)
        np.add(rotated, shift, out=block.view(np.complex64)[:, 0])
    else:  # 20-byte records
        block = np.zeros((index.size, 5), dtype=np.float32)
        rotated += shift
        block[:, :2] = rotated.view(np.float64).reshape(-1, 2)
    return _records(block, index, intensities, z)


def _valid_beams(ranges: ArrayLike, angle_min: float, angle_increment: float,
                 range_min: float, range_max: float, laser2global: ArrayLike,
                 check: bool) -> tuple[Array, NDArray[np.intp], Array]:
    """``(ranges (N,), valid beam indices (M,), laser2global)`` after the input checks."""
    if not (math.isfinite(angle_min) and math.isfinite(angle_increment)):
        raise ValueError(f'angle_min and angle_increment must be finite, got {angle_min} '
                         f'and {angle_increment}')
    r = check_ranges(ranges)
    T = np.asarray(laser2global, dtype=np.float64)
    if T.shape != (3, 3) and T.shape != (r.size, 3, 3):
        raise ValueError(f'laser2global must be (3, 3) or ({r.size}, 3, 3) for '
                         f'{r.size} beams, got shape {T.shape}')
    if check:
        check_transform(T, name='laser2global')
    return r, valid_mask(r, range_min, range_max).nonzero()[0], T


def _rotated(r: Array, index: NDArray[np.intp], angle_min: float, angle_increment: float,
             laser2global: Array) -> tuple[NDArray[np.complex128], Any]:
    """The valid beams' points rotated into the global frame (complex) and the shift(s)."""
    rotated = r.take(index) * beam_phasors(r.size, float(angle_min),
                                           float(angle_increment)).take(index)
    if laser2global.ndim == 2:
        (c, _, x), (s, _, y), _ = laser2global.tolist()
        rotated *= complex(c, s)
        return rotated, complex(x, y)
    T = laser2global.take(index, axis=0)
    q = np.empty(index.size, dtype=np.complex128)
    q.real, q.imag = T[:, 0, 0], T[:, 1, 0]
    shift = np.empty(index.size, dtype=np.complex128)
    shift.real, shift.imag = T[:, 0, 2], T[:, 1, 2]
    rotated *= q
    return rotated, shift


@functools.lru_cache(maxsize=2)
def cloud_dtype(intensity: bool = False) -> np.dtype:
    """Packed little-endian record: x, y, z float32 (m)[, intensity float32], index uint32."""
    names = ['x', 'y', 'z'] + (['intensity'] if intensity else []) + ['index']
    formats = ['<f4'] * (len(names) - 1) + [INDEX_DTYPE.str]
    return np.dtype({'names': names, 'formats': formats})


def cloud_array(points: ArrayLike, index: ArrayLike, intensities: ArrayLike | None = None,
                z: float = 0.0) -> np.ndarray:
    """``(M,)`` cloud records of ``(M, 2)`` points (m) and beam indices, all at height ``z``.

    ``intensities``: the scan's full ``(N,)`` array (picked by ``index``) or None.
    """
    pts = np.asarray(points, dtype=np.float64)
    idx = np.asarray(index)
    if pts.ndim != 2 or pts.shape[1] != 2 or idx.shape != (pts.shape[0],):
        raise ValueError(f'need (M, 2) points and (M,) indices, got {pts.shape} and {idx.shape}')
    block = np.zeros((pts.shape[0], 5 if intensities is not None else 4), dtype=np.float32)
    block[:, :2] = pts
    return _records(block, idx, intensities, z)


def _records(block: NDArray[np.float32], index: ArrayLike, intensities: ArrayLike | None,
             z: float) -> np.ndarray:
    """Fill z, intensity, index of the float32 ``block`` rows (x, y set); view it as records."""
    if z != 0.0:
        block[:, 2] = z
    if intensities is not None:
        block[:, 3] = np.asarray(intensities, dtype=np.float64).take(index)
    block.view(INDEX_DTYPE)[:, -1] = index
    # frombuffer: a view like block.view(dtype), without its Python-level safety check.
    return np.frombuffer(block, dtype=cloud_dtype(intensities is not None))
