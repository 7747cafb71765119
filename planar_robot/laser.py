"""A simulated 2D laser scanner (numpy only, no ROS): beam times, ranges, noise, the scan grid.

Beam i is cast from the laser's pose at its time ``stamp + i * time_increment``. Reported
values follow REP-117: a hit in ``[range_min, range_max]`` (after the noise and float32
rounding, so the receiver's validity test agrees), ``+inf`` for none within ``range_max``,
``-inf`` closer than ``range_min``, ``NaN`` for a dropped beam. Scan k's noise comes from
``default_rng([seed, k])``, whatever happened to the scans before it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planar_robot._typing import SECOND_NS, Array, FieldError
from planar_robot.projection import beam_stamps
from planar_robot.room import RayCaster
from planar_robot.scan import angle_increment_for, beam_angles, beam_phasors

__all__ = ['LaserSpec', 'LaserSpecError', 'ScanGrid', 'cast_scan', 'measure', 'scan_rng',
           'scan_intensities']

MAX_BEAMS = 100_000


class LaserSpecError(FieldError):
    """A laser configuration that cannot work; ``field`` names the offending one."""


def _f32(value: float) -> float:
    return float(np.float32(value))


@dataclass(frozen=True)
class LaserSpec:
    """A laser's beams, timing and measurement model; checked on construction."""

    beams: int
    angle_min: float  # rad, laser frame
    angle_increment: float  # rad, > 0
    range_min: float = 0.02  # m, >= 0
    range_max: float = 30.0  # m, finite, > range_min
    time_increment: float = 0.0  # s between beams (may be negative; 0: every beam at the stamp)
    scan_time: float = 0.0  # s between scans, as sent (0: not given)
    range_noise_stddev: float = 0.0  # m, >= 0: Gaussian noise on every hit
    dropout_probability: float = 0.0  # 0..1: each beam's chance to be dropped (NaN)
    hit_intensity: float | None = None  # every return's intensity (the others 0); None: off

    def __post_init__(self) -> None:
        """Raise ``LaserSpecError`` naming the first field that cannot work."""
        if isinstance(self.beams, bool) or not isinstance(self.beams, int | np.integer) \
                or not 2 <= self.beams <= MAX_BEAMS:
            raise LaserSpecError('beams', f'must be an integer in 2..{MAX_BEAMS}, '
                                 f'got {self.beams!r}')
        for name in ('angle_min', 'angle_increment', 'range_min', 'range_max',
                     'time_increment', 'scan_time', 'range_noise_stddev',
                     'dropout_probability'):
            if not math.isfinite(getattr(self, name)):
                raise LaserSpecError(name, f'must be finite, got {getattr(self, name)}')
        span = (self.beams - 1) * self.angle_increment  # <= 0 when angle_increment is bad
        if span > 2.0 * math.pi * (1.0 + 1e-7):
            raise LaserSpecError('angle_max', f'the beams span {span:.9g} rad, more than a '
                                 'full turn (2 pi)')
        for name, ok, rule in (
                ('angle_increment', self.angle_increment > 0.0, 'be > 0'),
                ('range_min', self.range_min >= 0.0, 'be >= 0'),
                ('range_max', self.range_max > self.range_min,
                 f'exceed range_min ({self.range_min})'),
                ('scan_time', self.scan_time >= 0.0, 'be >= 0'),
                ('range_noise_stddev', self.range_noise_stddev >= 0.0, 'be >= 0'),
                ('dropout_probability', 0.0 <= self.dropout_probability <= 1.0, 'be in [0, 1]'),
                ('hit_intensity', self.hit_intensity is None or math.isfinite(self.hit_intensity),
                 'be finite')):
            if not ok:
                raise LaserSpecError(name, f'must {rule}, got {getattr(self, name)}')

    @classmethod
    def spanning(cls, beams: int, angle_min: float, angle_max: float,
                 **fields: float | None) -> LaserSpec:
        """The spec of ``beams`` beams from ``angle_min`` to ``angle_max`` (rad) inclusive."""
        try:
            increment = angle_increment_for(beams, angle_min, angle_max)
        except ValueError as exc:
            field = 'beams' if beams < 2 else 'angle_max'
            raise LaserSpecError(field, str(exc)) from None
        return cls(beams=beams, angle_min=angle_min, angle_increment=increment,
                   **fields)  # type: ignore[arg-type]

    def as_sent(self) -> LaserSpec:
        """This spec with the float32 fields of a ``LaserScan`` rounded: it casts what is sent."""
        return replace(self, angle_min=_f32(self.angle_min),
                       angle_increment=_f32(self.angle_increment),
                       range_min=_f32(self.range_min), range_max=_f32(self.range_max),
                       time_increment=_f32(self.time_increment),
                       scan_time=_f32(self.scan_time))

    @property
    def angle_max(self) -> float:
        """The last beam's angle (rad)."""
        return self.angle_min + (self.beams - 1) * self.angle_increment

    def angles(self) -> Array:
        """``(N,)`` beam angles (rad, laser frame)."""
        return beam_angles(self.beams, self.angle_min, self.angle_increment)

    def beam_stamps(self, stamp_ns: int) -> NDArray[np.int64]:
        """``(N,)`` beam times (int ns) of the scan stamped ``stamp_ns`` (``beam_stamps``)."""
        return beam_stamps(stamp_ns, self.beams, self.time_increment)

    def sweep_ns(self) -> tuple[int, int]:
        """(earliest, latest) beam time relative to the stamp, int ns (``(0, 0)``: instant)."""
        last = int(self.beam_stamps(0)[-1])
        return min(0, last), max(0, last)


def cast_scan(caster: RayCaster, laser2world: ArrayLike, spec: LaserSpec) -> Array:
    """``(N,)`` exact ranges (m, ``inf``: no hit) from ``laser2world`` (3, 3) or one per beam.

    Hits beyond ``spec.range_max`` may come back ``inf`` (``RayCaster.cast``'s culling).
    """
    T = np.asarray(laser2world, dtype=np.float64)
    if T.shape != (3, 3) and T.shape != (spec.beams, 3, 3):
        raise ValueError(f'laser2world must be (3, 3) or ({spec.beams}, 3, 3), '
                         f'got shape {T.shape}')
    phasors = beam_phasors(spec.beams, float(spec.angle_min), float(spec.angle_increment))
    if T.ndim == 2:
        directions = phasors * complex(T[0, 0], T[1, 0])
        origins: Array = T[:2, 2]
    else:
        q = np.empty(spec.beams, dtype=np.complex128)
        q.real, q.imag = T[:, 0, 0], T[:, 1, 0]
        directions = phasors * q
        origins = T[:, :2, 2]
    return caster.cast(origins, directions.view(np.float64).reshape(-1, 2), spec.range_max)


def scan_rng(seed: int, index: int) -> np.random.Generator:
    """The noise generator of scan ``index``: ``default_rng([seed, index])`` (both >= 0)."""
    return np.random.default_rng([int(seed), int(index)])


def measure(exact: ArrayLike, spec: LaserSpec, rng: np.random.Generator | None = None) -> Array:
    """``(N,)`` float32-valued ranges as reported (REP-117) of ``cast_scan``'s ``exact`` (m).

    ``rng`` draws N normals (noise on) then N uniforms (dropout on).
    """
    r = np.array(exact, dtype=np.float64)
    if r.shape != (spec.beams,):
        raise ValueError(f'exact ranges must have shape ({spec.beams},), got {r.shape}')
    noisy = spec.range_noise_stddev > 0.0
    drops = spec.dropout_probability > 0.0
    if (noisy or drops) and rng is None:
        raise ValueError('noise or dropout is on: measure needs a random generator')
    if noisy:
        assert rng is not None
        r += rng.normal(0.0, spec.range_noise_stddev, spec.beams)  # inf stays inf
    r = r.astype(np.float32).astype(np.float64)
    r[r > spec.range_max] = np.inf
    r[r < spec.range_min] = -np.inf
    if drops:
        assert rng is not None
        r[rng.random(spec.beams) < spec.dropout_probability] = np.nan
    return r


def scan_intensities(ranges: ArrayLike, spec: LaserSpec) -> Array | None:
    """``(N,)`` intensities: ``hit_intensity`` for each return, 0 elsewhere; None if off."""
    if spec.hit_intensity is None:
        return None
    r = np.asarray(ranges, dtype=np.float64)
    return np.where(np.isfinite(r), spec.hit_intensity, 0.0)


class ScanGrid:
    """Scan stamps ``T_k = T_0 + round(k * 1e9 / rate)`` ns, whatever the timer's jitter."""

    def __init__(self, rate_hz: float) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f'rate must be a finite number of Hz > 0, got {rate_hz}')
        self.rate_hz = float(rate_hz)
        self.t0_ns: int | None = None
        self.next_index = 0

    @property
    def started(self) -> bool:
        """True once ``start`` has set the grid's origin."""
        return self.t0_ns is not None

    def start(self, t0_ns: int) -> None:
        """Put the first scan at ``t0_ns``; scan numbers restart at 0."""
        self.t0_ns = int(t0_ns)
        self.next_index = 0

    def reset(self) -> None:
        """Forget the origin: nothing is due until the next ``start``."""
        self.t0_ns = None
        self.next_index = 0

    def stamp(self, index: int) -> int:
        """``T_index`` (ns)."""
        if self.t0_ns is None:
            raise ValueError('the scan grid has not started')
        return self.t0_ns + round(index * SECOND_NS / self.rate_hz)

    @property
    def last_ns(self) -> int | None:
        """The stamp of the latest scan ``due`` returned (None: none yet)."""
        return None if self.t0_ns is None or self.next_index == 0 else self.stamp(
            self.next_index - 1)

    def due(self, now_ns: int, limit: int) -> tuple[list[tuple[int, int]], int]:
        """The ``limit`` newest scans due, oldest first: ``([(k, T_k), ...], skipped)``."""
        if self.t0_ns is None or now_ns < self.stamp(self.next_index):
            return [], 0
        newest = math.floor((now_ns - self.t0_ns) * self.rate_hz / SECOND_NS)
        while self.stamp(newest) > now_ns:  # round() may put T_newest just past now
            newest -= 1
        while self.stamp(newest + 1) <= now_ns:
            newest += 1
        first = max(self.next_index, newest - max(int(limit), 1) + 1)
        skipped = first - self.next_index
        self.next_index = newest + 1
        return [(k, self.stamp(k)) for k in range(first, newest + 1)], skipped
