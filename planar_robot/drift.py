"""Odometry that errs: dead reckoning from wheels it mismeasures (numpy only, no ROS).

A wheel that truly rolls ``d`` is believed to roll ``d f``, ``f = 1 + e + sigma z_k``: a bias
``e`` (Borenstein's UMBmark errors; the separation is believed ``b (1 + e_sep)``) and, over
publish-grid step ``k = stamp // T``, a standard normal ``z_k`` per wheel drawn from
``(seed, k)`` alone, so a run is the same whatever the clock's pace and the stamps sampled.
``f`` is constant within a step, so the estimate is again a chain of exact ICC arcs. The
noise depends on the grid: at a finer ``T`` the same route drifts less.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import ArrayLike

from planar_robot._typing import Array, FieldError
from planar_robot.kinematics import diffdrive, wheels_to_body
from planar_robot.se2 import check_pose, wrap_angle

__all__ = ['MAX_BIAS', 'MAX_NOISE', 'MAX_SEED', 'DeadReckoning', 'OdometryErrors',
           'OdometryErrorsError', 'believed_arcs', 'step_normals']

MAX_BIAS = 0.5
"""Largest |fraction| a believed radius or separation may be off (beyond, it is not odometry)."""
MAX_NOISE = 1.0
"""Largest per-step noise, as a fraction of the step's travel."""
MAX_SEED = 2**63 - 1

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)


class OdometryErrorsError(FieldError):
    """An invalid error model; the message names the field."""


@dataclass(frozen=True)
class OdometryErrors:
    """What the odometry gets wrong (fractions; 0 everywhere: exact odometry)."""

    left_radius: float = 0.0  # believed left wheel radius: r (1 + left_radius)
    right_radius: float = 0.0  # believed right wheel radius: r (1 + right_radius)
    separation: float = 0.0  # believed wheel separation: b (1 + separation)
    wheel_noise: float = 0.0  # std of a wheel's travel error over a step / that travel
    seed: int = 0  # step k's draws are a function of (seed, k) only

    def __post_init__(self) -> None:
        """Validate every field; raise ``OdometryErrorsError`` naming the first bad one."""
        for name in ('left_radius', 'right_radius', 'separation'):
            value = getattr(self, name)
            if not (math.isfinite(value) and abs(value) <= MAX_BIAS):
                raise OdometryErrorsError(name, f'must be a fraction in [-{MAX_BIAS}, '
                                          f'{MAX_BIAS}], got {value}')
        if not (math.isfinite(self.wheel_noise) and 0.0 <= self.wheel_noise <= MAX_NOISE):
            raise OdometryErrorsError('wheel_noise', f'must be in [0, {MAX_NOISE}], got '
                                      f'{self.wheel_noise}')
        if not (isinstance(self.seed, (int, np.integer)) and 0 <= self.seed <= MAX_SEED):
            raise OdometryErrorsError('seed', f'must be an integer in [0, 2**63 - 1], got '
                                      f'{self.seed!r}')

    @property
    def exact(self) -> bool:
        """Whether the odometry is exact (no bias, no noise): the estimate is the truth."""
        return (self.left_radius == 0.0 and self.right_radius == 0.0
                and self.separation == 0.0 and self.wheel_noise == 0.0)

    def believed_separation(self, wheel_separation: float) -> float:
        """``b (1 + separation)``, m."""
        return wheel_separation * (1.0 + self.separation)

    def factors(self, steps: ArrayLike) -> Array:
        """``(..., 2)`` [left, right] believed/true travel ratios over grid steps ``steps``.

        ``1 + e + wheel_noise * z`` with ``z = step_normals(seed, steps)``.
        """
        k = np.asarray(steps, dtype=np.int64)
        bias = 1.0 + np.array([self.left_radius, self.right_radius])
        if self.wheel_noise == 0.0:
            return np.broadcast_to(bias, k.shape + (2,)).copy()
        return bias + self.wheel_noise * step_normals(self.seed, k)


def _splitmix64(x: np.ndarray) -> np.ndarray:
    """SplitMix64's output function of uint64 states ``x`` (wrapping arithmetic)."""
    z = x
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


def step_normals(seed: ArrayLike, steps: ArrayLike) -> Array:
    """``(..., 2)`` independent standard normals [left, right] for grid steps ``steps`` (>= 0).

    Box-Muller of elements ``2 k``, ``2 k + 1`` of SplitMix64's stream from ``mix(seed)``:
    integer arithmetic, the same on every machine. ``seed`` broadcasts against ``steps``.
    """
    s, k = np.broadcast_arrays(np.asarray(seed, dtype=np.int64),
                               np.asarray(steps, dtype=np.int64))
    if np.any(k < 0) or np.any(s < 0):
        raise ValueError(f'seeds and grid steps must be >= 0, got {s.min()}, {k.min()}')
    flat_k = np.atleast_1d(k).astype(np.uint64).ravel()
    flat_s = np.atleast_1d(s).astype(np.uint64).ravel()
    with np.errstate(over='ignore'):
        state = _splitmix64(flat_s * _GOLDEN + _GOLDEN)[:, None]
        index = np.stack([2 * flat_k, 2 * flat_k + np.uint64(1)], axis=-1)
        bits = _splitmix64(state + (index + np.uint64(1)) * _GOLDEN)
    u = ((bits >> np.uint64(11)).astype(np.float64) + 0.5) * 2.0**-53
    radius = np.sqrt(-2.0 * np.log(u[:, 0]))
    angle = 2.0 * np.pi * u[:, 1]
    z = np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=-1)
    return z.reshape(k.shape + (2,))


def believed_arcs(pose0: ArrayLike, travel_left: ArrayLike, travel_right: ArrayLike,
                  separation: float) -> Array:
    """``(..., N + 1, 3)`` poses from ``pose0`` through N arcs of wheel travels ``(..., N)``, m.

    Each arc is ``diffdrive`` with the travels as speeds over 1 s; one vectorized pass.
    """
    p = check_pose(pose0, 'pose0')
    dl, dr = np.broadcast_arrays(np.atleast_1d(np.asarray(travel_left, dtype=np.float64)),
                                 np.atleast_1d(np.asarray(travel_right, dtype=np.float64)))
    _, turn = wheels_to_body(dl, dr, separation)
    lead = dl.shape[:-1]
    heading = p[2] + np.concatenate([np.zeros(lead + (1,)), np.cumsum(turn, axis=-1)], axis=-1)
    local = np.zeros(dl.shape + (3,))
    local[..., 2] = heading[..., :-1]
    chords = diffdrive(local, dl, dr, 1.0, separation)[..., :2]
    xy = p[:2] + np.concatenate([np.zeros(lead + (1, 2)), np.cumsum(chords, axis=-2)], axis=-2)
    return np.concatenate([xy, wrap_angle(heading)[..., None]], axis=-1)


class DeadReckoning:
    """The odometry's estimate, sampled at every change of the true wheel speeds."""

    def __init__(self, errors: OdometryErrors, wheel_separation: float, period_ns: int,
                 pose0: ArrayLike, stamp_ns: int) -> None:
        self.errors = errors
        self.separation = errors.believed_separation(wheel_separation)
        self.period_ns = int(period_ns)
        if self.period_ns <= 0:
            raise ValueError(f'period_ns must be > 0, got {period_ns}')
        self.reset(pose0, stamp_ns)

    def reset(self, pose0: ArrayLike, stamp_ns: int) -> None:
        """Start again at ``pose0`` (odometry frame) at ``stamp_ns``, the wheels at rest."""
        self.pose = check_pose(pose0, 'pose0').astype(np.float64).copy()
        self.stamp_ns = int(stamp_ns)
        self.speeds = np.zeros(2)
        self._step: tuple[int, int, Array] | None = None  # (period, step, factors) last drawn

    def continue_at(self, stamp_ns: int) -> None:
        """Go on from the current estimate at ``stamp_ns`` as if no time had passed."""
        self.stamp_ns = int(stamp_ns)

    def sample(self, stamp_ns: int, wheel_speeds: ArrayLike) -> tuple[Array, float, float]:
        """The estimate at ``stamp_ns``, ``(pose (3,), v m/s, w rad/s)``; then hold the speeds.

        ``wheel_speeds``: true rim speeds (m/s) from ``stamp_ns`` on. A stamp before the
        previous one (a clock jump back) moves nothing.
        """
        stamp_ns = int(stamp_ns)
        if stamp_ns > self.stamp_ns and np.any(self.speeds != 0.0):
            starts = self._cuts(self.stamp_ns, stamp_ns)
            dt = np.diff(np.append(starts, stamp_ns)) / 1e9
            if len(starts) == 1:  # within one step (a sample on every grid stamp)
                f = self._factors(int(starts[0]) // self.period_ns)[None, :]
            else:
                f = self.errors.factors(starts // self.period_ns)
            travel = self.speeds * dt[:, None] * f
            self.pose = believed_arcs(self.pose, travel[:, 0], travel[:, 1],
                                      self.separation)[-1]
        self.stamp_ns = max(self.stamp_ns, stamp_ns)
        self.speeds = np.asarray(wheel_speeds, dtype=np.float64).reshape(2).copy()
        f = self._factors(stamp_ns // self.period_ns)
        v, w = wheels_to_body(self.speeds[0] * f[0], self.speeds[1] * f[1], self.separation)
        return self.pose.copy(), float(v), float(w)

    def _factors(self, step: int) -> Array:
        """``errors.factors(step)``, (2,), drawn once per step."""
        if self._step is None or self._step[:2] != (self.period_ns, step):
            self._step = (self.period_ns, step, self.errors.factors(step))
        return self._step[2]

    def _cuts(self, start_ns: int, end_ns: int) -> np.ndarray:
        """Starts of the pieces of ``[start_ns, end_ns)`` cut at the grid stamps, ns."""
        period = self.period_ns
        first = start_ns // period + 1
        last = -(-end_ns // period)  # grid stamps strictly before end_ns
        grid = np.arange(first, last, dtype=np.int64) * period
        return np.concatenate([[start_ns], grid]).astype(np.int64)
