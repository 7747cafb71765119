"""Laser scans: ``laserscan.dat`` I/O, polar ranges to points, validity (numpy only, no ROS).

A scan file is whitespace-separated ranges (m), one scan per row (a single column is one
scan); ``nan``/``inf`` are invalid beams, not parse errors. A beam is valid iff finite and
``range_min <= r <= range_max``, both bounds inclusive as sensor_msgs/LaserScan's docs say.
"""

from __future__ import annotations

import functools
import math
import os
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planar_robot._typing import Array

__all__ = [
    'ScanFileError', 'angle_increment_for', 'beam_angles', 'beam_directions', 'beam_phasors',
    'check_ranges', 'load_scan',
    'save_scan', 'scan_points', 'valid_mask',
]


class ScanFileError(ValueError):
    """A scan file that cannot be read; the message names the file and the position."""

    def __init__(self, path: str | os.PathLike[str], message: str,
                 line: int | None = None, column: int | None = None) -> None:
        where = str(path)
        if line is not None:
            where += f':{line}'
            if column is not None:
                where += f':{column}'
        super().__init__(f'{where}: {message}')
        self.path = str(path)
        self.line = line
        self.column = column


def load_scan(path: str | os.PathLike[str]) -> Array:
    """``(S, N)`` ranges (m) of a scan file: S scans of N beams.

    Raises ``ScanFileError`` naming the file, 1-based line and token for a bad file.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding='utf-8')
    except UnicodeDecodeError as exc:
        raise ScanFileError(p, f'not a text file ({exc.reason} at byte {exc.start})') from None
    except OSError as exc:
        why = {IsADirectoryError: 'is a directory, not a scan file',
               FileNotFoundError: 'no such file', PermissionError: 'permission denied',
               }.get(type(exc), f'cannot be read: {exc.strerror or exc}')
        raise ScanFileError(p, why) from None
    rows: list[Array] = []
    line_numbers: list[int] = []
    for number, line in enumerate(text.splitlines(), start=1):
        tokens = line.split()
        if not tokens:
            continue
        try:
            rows.append(np.array(tokens, dtype=np.float64))
        except ValueError:
            column = next(i for i, tok in enumerate(tokens, start=1) if not _is_float(tok))
            raise ScanFileError(p, f'not a number: {tokens[column - 1][:40]!r}',
                                line=number, column=column) from None
        line_numbers.append(number)
    if not rows:
        raise ScanFileError(p, 'empty file: no ranges')
    if all(r.size == 1 for r in rows):
        return np.concatenate(rows)[None, :]
    width = rows[0].size
    for r, number in zip(rows, line_numbers):
        if r.size != width:
            raise ScanFileError(p, f'ragged rows: {r.size} ranges where line '
                                f'{line_numbers[0]} has {width}', line=number)
    return np.vstack(rows)


def save_scan(path: str | os.PathLike[str], ranges: ArrayLike, decimals: int = 2) -> None:
    """Write ``(N,)`` or ``(S, N)`` ranges (m) one scan per row, ``decimals`` places."""
    r = np.atleast_2d(np.asarray(ranges, dtype=np.float64))
    if r.ndim != 2:
        raise ValueError(f'ranges must be (N,) or (S, N), got shape {r.shape}')
    lines = (' '.join(f'{v:.{decimals}f}' for v in row) for row in r)
    Path(path).write_text('\n'.join(lines) + '\n', encoding='utf-8')


def check_ranges(ranges: ArrayLike) -> Array:
    """Return ``ranges`` as a non-empty 1-D float array (m); raise ``ValueError`` otherwise."""
    r = np.asarray(ranges, dtype=np.float64)
    if r.ndim != 1 or r.size == 0:
        raise ValueError(f'ranges must be a non-empty 1-D array, got shape {r.shape}')
    return r


def angle_increment_for(beams: int, angle_min: float, angle_max: float) -> float:
    """Angle step (rad) for ``beams`` beams spanning [angle_min, angle_max] inclusive."""
    if beams < 2:
        raise ValueError(f'need at least 2 beams to span an angle, got {beams}')
    if not angle_max > angle_min:
        raise ValueError(f'angle_max ({angle_max}) must be greater than angle_min ({angle_min})')
    return (angle_max - angle_min) / (beams - 1)


def beam_angles(beams: int, angle_min: float, angle_increment: float) -> Array:
    """``(N,)`` beam angles (rad, laser frame): ``angle_min + i * angle_increment``."""
    return angle_min + np.arange(beams, dtype=np.float64) * angle_increment


def valid_mask(ranges: ArrayLike, range_min: float, range_max: float) -> NDArray[np.bool_]:
    """``(N,)`` True where the range is finite and ``range_min <= r <= range_max``.

    With finite bounds the comparisons alone say it (NaN fails both, +-inf one).
    """
    r = np.asarray(ranges, dtype=np.float64)
    mask = r >= range_min
    mask &= r <= range_max
    if not (math.isfinite(range_min) and math.isfinite(range_max)):
        mask &= np.isfinite(r)
    return mask


def scan_points(ranges: ArrayLike, angle_min: float, angle_increment: float,
                range_min: float, range_max: float) -> tuple[Array, NDArray[np.bool_]]:
    """``(N, 2)`` points (m, laser frame) of ranges and the ``(N,)`` mask; invalid ones NaN."""
    r = check_ranges(ranges)
    mask = valid_mask(r, range_min, range_max)
    rr = np.where(mask, r, np.nan)
    return rr[:, None] * beam_directions(r.size, float(angle_min), float(angle_increment)), mask


@functools.lru_cache(maxsize=16)
def beam_directions(beams: int, angle_min: float, angle_increment: float) -> Array:
    """``(N, 2)`` unit vectors ``[cos a_i, sin a_i]`` of the beams (read-only, cached)."""
    a = beam_angles(beams, angle_min, angle_increment)
    directions = np.stack([np.cos(a), np.sin(a)], axis=-1)
    directions.setflags(write=False)
    return directions


@functools.lru_cache(maxsize=16)
def beam_phasors(beams: int, angle_min: float, angle_increment: float) -> NDArray[np.complex128]:
    """``(N,)`` ``beam_directions`` viewed as complex ``cos a_i + 1j sin a_i`` (read-only)."""
    return beam_directions(beams, angle_min, angle_increment).view(np.complex128)[:, 0]


def _is_float(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True
