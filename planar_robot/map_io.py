"""Map files as nav2_map_server reads and writes them: a YAML file and a PGM image (numpy only).

The rules of nav2_map_server's ``map_io.cpp``: image row ``y`` is grid row ``height - 1 - y``;
a pixel's shade is its value over maxval, its occupancy ``occ = shade`` with ``negate``, else
``1 - shade``. Loading, ``trinary``: 100 if ``occupied_thresh < occ``, 0 if ``occ <
free_thresh``, else -1 (``scale``: else ``occ`` scaled between the thresholds to 0..100;
``raw``: ``round(shade * 255)`` if in 0..100, else -1). Saving, ``trinary``: unknown 205,
``<= rint(100 free_thresh)`` 254, ``>= rint(100 occupied_thresh)`` 0, else 205; ``raw``: the
value, 255 for unknown.

The default ``free_thresh`` written is ROS 1's 0.196, not nav2's 0.25: grey 205 has ``occ =
0.19608``, so with 0.25 a saved map reloads its unknown cells as free (slam_toolbox issue
587, navigation2 PR 5138). Files are written to a temporary name and renamed into place,
image first: a failed save leaves any earlier map whole.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import os
from pathlib import Path
import tempfile
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
import yaml

from planar_robot import yaml_file
from planar_robot._typing import Array

__all__ = ['FREE_THRESH', 'MODES', 'OCCUPIED_THRESH', 'GridMap', 'MapFileError',
           'grid_to_pixels', 'is_map_yaml', 'load_map', 'pixels_to_grid', 'read_pgm',
           'save_map', 'write_pgm']

OCCUPIED_THRESH = 0.65
"""``occupied_thresh`` written by default (map_saver's)."""
FREE_THRESH = 0.196
"""``free_thresh`` written by default (ROS 1 map_saver's; the module docstring says why)."""
MODES = ('trinary', 'scale', 'raw')
FREE, UNKNOWN_GREY, OCCUPIED = 254, 205, 0
"""Trinary pixel values written for free, unknown and occupied cells."""


class MapFileError(ValueError):
    """A map file that cannot be read or written; the message names the file and the key."""


@dataclass(frozen=True)
class GridMap:
    """An occupancy grid as ``nav_msgs/OccupancyGrid`` holds it."""

    values: NDArray[np.int8]  # (height, width), row 0 the bottom; -1 unknown, else 0..100
    resolution: float  # cell side, m
    origin: Array  # (3,) [x m, y m, yaw rad] of cell (0, 0)'s lower-left corner

    @property
    def width(self) -> int:
        """Cells along x."""
        return int(self.values.shape[1])

    @property
    def height(self) -> int:
        """Cells along y."""
        return int(self.values.shape[0])


def _check_thresholds(occupied_thresh: float, free_thresh: float, where: str) -> None:
    if not (0.0 <= free_thresh < occupied_thresh <= 1.0):
        raise MapFileError(f'{where}: need 0 <= free_thresh < occupied_thresh <= 1, got '
                           f'free_thresh {free_thresh}, occupied_thresh {occupied_thresh}')


def grid_to_pixels(values: ArrayLike, mode: str = 'trinary',
                   occupied_thresh: float = OCCUPIED_THRESH,
                   free_thresh: float = FREE_THRESH) -> NDArray[np.uint8]:
    """``(height, width)`` grid values -> image pixels, ``trinary`` or ``raw`` (module rules)."""
    v = np.asarray(values)
    if v.ndim != 2:
        raise MapFileError(f'grid values must be (height, width), got shape {v.shape}')
    _check_thresholds(occupied_thresh, free_thresh, 'save')
    v = v.astype(np.int16)[::-1]
    unknown = (v < 0) | (v > 100)
    if mode == 'trinary':
        pixels = np.full(v.shape, UNKNOWN_GREY, dtype=np.uint8)
        pixels[v >= int(np.rint(occupied_thresh * 100.0))] = OCCUPIED
        pixels[v <= int(np.rint(free_thresh * 100.0))] = FREE  # map_saver tests free first
        pixels[unknown] = UNKNOWN_GREY
        return pixels
    if mode == 'raw':
        return np.where(unknown, 255, v).astype(np.uint8)
    raise MapFileError(f"save: mode must be 'trinary' or 'raw' for a PGM, got {mode!r}")


def pixels_to_grid(pixels: ArrayLike, maxval: int = 255, mode: str = 'trinary',
                   negate: bool = False, occupied_thresh: float = OCCUPIED_THRESH,
                   free_thresh: float = FREE_THRESH) -> NDArray[np.int8]:
    """Image pixels -> ``(height, width)`` grid values (the module's loading rules)."""
    p = np.asarray(pixels)
    if p.ndim != 2:
        raise MapFileError(f'image must be 2D (grey), got shape {p.shape}')
    if mode not in MODES:
        raise MapFileError(f'mode must be one of {", ".join(MODES)}, got {mode!r}')
    _check_thresholds(occupied_thresh, free_thresh, 'load')
    shade = p[::-1].astype(np.float64) / float(maxval)
    if mode == 'raw':
        percent = np.round(shade * 255.0)
        return np.where((percent >= 0) & (percent <= 100), percent, -1).astype(np.int8)
    occ = shade if negate else 1.0 - shade
    if mode == 'trinary':
        middle = np.full(occ.shape, -1.0)
    else:
        middle = np.rint((occ - free_thresh) / (occupied_thresh - free_thresh) * 100.0)
    out = np.where(occupied_thresh < occ, 100.0, np.where(occ < free_thresh, 0.0, middle))
    return out.astype(np.int8)


def write_pgm(path: str | os.PathLike[str], pixels: ArrayLike, comment: str = '') -> None:
    """Write ``(height, width)`` uint8 pixels (row 0 the top) as a binary PGM (``P5``, 255)."""
    p = np.ascontiguousarray(pixels, dtype=np.uint8)
    if p.ndim != 2 or p.size == 0:
        raise MapFileError(f'{path}: an image needs at least one pixel, got shape {p.shape}')
    head = 'P5\n' + (f'# {comment}\n' if comment else '') + f'{p.shape[1]} {p.shape[0]}\n255\n'
    _atomic_write(Path(path), head.encode('ascii') + p.tobytes())


def read_pgm(path: str | os.PathLike[str]) -> tuple[NDArray[np.uint16], int]:
    """``(pixels (height, width), maxval)`` of a binary (``P5``) or plain (``P2``) PGM."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise MapFileError(f'{p}: cannot be read: {exc.strerror or exc}') from None
    fields: list[bytes] = []
    i = 0
    while len(fields) < 4:
        while i < len(data) and data[i:i + 1].isspace():
            i += 1
        if i < len(data) and data[i:i + 1] == b'#':
            while i < len(data) and data[i:i + 1] not in (b'\n', b'\r'):
                i += 1
            continue
        start = i
        while i < len(data) and not data[i:i + 1].isspace() and data[i:i + 1] != b'#':
            i += 1
        if start == i:
            raise MapFileError(f'{p}: truncated PGM header')
        fields.append(data[start:i])
    magic = fields[0]
    if magic not in (b'P5', b'P2'):
        raise MapFileError(f'{p}: not a PGM (magic {magic[:2]!r}; expected P5 or P2)')
    try:
        width, height, maxval = (int(f) for f in fields[1:])
    except ValueError:
        raise MapFileError(f'{p}: bad PGM header {b" ".join(fields)!r}') from None
    if width <= 0 or height <= 0 or not 0 < maxval < 65536:
        raise MapFileError(f'{p}: bad PGM size {width} x {height} or maxval {maxval}')
    body = data[i + 1:]
    if magic == b'P2':
        values = np.array(body.split(), dtype=np.int64)
        count = values.size
    else:
        dtype = np.dtype('>u2') if maxval > 255 else np.dtype(np.uint8)
        count = len(body) // dtype.itemsize
        values = np.frombuffer(body, dtype=dtype, count=min(count, width * height))
    if count < width * height:
        raise MapFileError(f'{p}: {width} x {height} pixels expected, the file holds {count}')
    values = values[:width * height]
    if np.any(values > maxval):
        raise MapFileError(f'{p}: pixel values above maxval {maxval}')
    return values.reshape(height, width).astype(np.uint16), maxval


def save_map(path: str | os.PathLike[str], grid: GridMap, *, mode: str = 'trinary',
             occupied_thresh: float = OCCUPIED_THRESH,
             free_thresh: float = FREE_THRESH) -> tuple[Path, Path]:
    """Write ``grid`` as ``<stem>.yaml`` + ``<stem>.pgm``; ``path``: the YAML or its stem.

    The folder must exist; the YAML names the image by its file name, as map_saver does.
    """
    p = Path(path)
    stem = p.with_suffix('') if p.suffix == '.yaml' else p
    yaml_path, image_path = stem.with_name(stem.name + '.yaml'), stem.with_name(stem.name + '.pgm')
    origin = np.asarray(grid.origin, dtype=np.float64)
    if origin.shape != (3,) or not np.all(np.isfinite(origin)):
        raise MapFileError(f'{yaml_path}: origin must be [x, y, yaw], got {grid.origin!r}')
    if not (math.isfinite(grid.resolution) and grid.resolution > 0.0):
        raise MapFileError(f'{yaml_path}: resolution must be positive, got {grid.resolution}')
    if not yaml_path.parent.is_dir():
        raise MapFileError(f'{yaml_path}: the folder {str(yaml_path.parent)!r} does not exist')
    pixels = grid_to_pixels(grid.values, mode, occupied_thresh, free_thresh)
    doc = {'image': image_path.name, 'mode': mode, 'resolution': float(grid.resolution),
           'origin': [float(v) for v in origin], 'negate': 0,
           'occupied_thresh': float(occupied_thresh), 'free_thresh': float(free_thresh)}
    write_pgm(image_path, pixels, f'CREATOR: planar_robot {grid.resolution:.3f} m/pix')
    text = yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)
    _atomic_write(yaml_path, text.encode('utf-8'))
    return yaml_path, image_path


def _key(doc: dict[str, Any], key: str, where: Path) -> Any:
    if key not in doc:
        raise MapFileError(f'{where}: no {key!r} key')
    return doc[key]


def _number(value: Any, key: str, where: Path) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise MapFileError(f'{where}: {key} must be a finite number, got {value!r}')
    return float(value)


def is_map_yaml(doc: object) -> bool:
    """Whether a parsed YAML document is a map file (it has an ``image`` key)."""
    return isinstance(doc, dict) and 'image' in doc


def load_map(path: str | os.PathLike[str]) -> GridMap:
    """Read a map YAML and its image; ``MapFileError`` names the file and the key."""
    p = Path(path)
    doc = yaml_file.load(p, MapFileError)
    if not isinstance(doc, dict):
        raise MapFileError(f'{p}: expected a mapping with image, resolution, origin, ...')
    image = _key(doc, 'image', p)
    if not isinstance(image, str) or not image:
        raise MapFileError(f'{p}: image must be a file name, got {image!r}')
    resolution = _number(_key(doc, 'resolution', p), 'resolution', p)
    if resolution <= 0.0:
        raise MapFileError(f'{p}: resolution must be positive, got {resolution}')
    origin = _key(doc, 'origin', p)
    if not isinstance(origin, list) or len(origin) != 3:
        raise MapFileError(f'{p}: origin must have 3 elements [x, y, yaw], got {origin!r}')
    origin_arr = np.array([_number(v, 'origin', p) for v in origin])
    occupied = _number(_key(doc, 'occupied_thresh', p), 'occupied_thresh', p)
    free = _number(_key(doc, 'free_thresh', p), 'free_thresh', p)
    negate = _key(doc, 'negate', p)
    if not isinstance(negate, int) or negate not in (0, 1):
        raise MapFileError(f'{p}: negate must be 0 or 1 (or a bool), got {negate!r}')
    mode = doc.get('mode', 'trinary')
    if mode not in MODES:
        raise MapFileError(f'{p}: mode must be one of {", ".join(MODES)}, got {mode!r}')
    image_path = Path(image) if Path(image).is_absolute() else p.parent / image
    if image_path.suffix.lower() != '.pgm':
        raise MapFileError(f'{p}: image {image!r}: only PGM images are read here')
    pixels, maxval = read_pgm(image_path)
    try:
        values = pixels_to_grid(pixels, maxval, mode, bool(negate), occupied, free)
    except MapFileError as exc:
        raise MapFileError(f'{p}: {exc}') from None
    return GridMap(values, resolution, origin_arr)


def _atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in its folder (no half file)."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', dir=path.parent)
    except OSError as exc:
        raise MapFileError(f'{path}: cannot be written: {exc.strerror or exc}') from None
    try:
        with os.fdopen(fd, 'wb') as f:
            f.write(data)
        os.replace(tmp, path)
    except OSError as exc:
        os.unlink(tmp)
        raise MapFileError(f'{path}: cannot be written: {exc.strerror or exc}') from None
