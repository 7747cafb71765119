"""Scan matching against a map: the robot's correction ``odom2map`` by Gauss-Newton (numpy only).

Point-to-line ICP against a ``match_field.MatchField`` (a line ``n . p = c`` per cell): exact
on the room's straight walls, so the estimate is limited by the ranges, not by a cell size;
the start pose is given, so no global search is needed. Per iteration each point ``p = R p_o
+ t`` has residual ``r = n . p - c`` and Jacobian row ``[n_x, n_y, n . perp(p - t)]``; points
farther from the map than the gate (halved from ``gate_max`` to ``gate_min``: far points
first pull the estimate into the basin) are left out, the rest weighted by Cauchy's ``1 / (1 +
(r / s)^2)``; ``H d = -g``, ``H = J' W J``, ``g = J' W r``. The covariance is ``sigma^2
H^-1``, ``sigma^2`` the weighted residual variance (at least ``sigma_min^2``).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planar_robot._typing import Array
from planar_robot.match_field import MatchField

__all__ = ['MatchConfig', 'MatchResult', 'match', 'match_reference', 'pose_covariance', 'search']


@dataclass(frozen=True)
class MatchConfig:
    """The matcher's settings (module docstring)."""

    gate_max: float = 1.0  # the first iteration's gate, m
    gate_min: float = 0.1  # the gate's final value, m
    robust_scale: float = 0.05  # s of the Cauchy weight, m
    iterations: int = 30  # Gauss-Newton iterations per scan at most
    tolerance: float = 1e-7  # stop once a step moves less (m, and rad) at the final gate
    min_points: int = 20  # fewer points within the gate: no estimate
    sigma_min: float = 0.002  # floor of the residual standard deviation, m

    def __post_init__(self) -> None:
        """Check every field; ``ValueError`` names the first bad one."""
        for name in ('gate_max', 'gate_min', 'robust_scale', 'tolerance', 'sigma_min'):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f'{name} must be a positive number, got {value!r}')
        if self.gate_min > self.gate_max:
            raise ValueError(f'gate_min ({self.gate_min}) must not exceed gate_max '
                             f'({self.gate_max})')
        if self.iterations < 1 or self.min_points < 3:
            raise ValueError('iterations must be >= 1 and min_points >= 3')


@dataclass(frozen=True)
class MatchResult:
    """One scan's match."""

    odom2map: Array  # (3,) [x, y, theta], the estimate (the input when not ok)
    covariance: Array  # (3, 3) of odom2map (m^2, rad^2)
    inliers: int  # points within the final gate
    iterations: int  # Gauss-Newton steps made
    rms: float  # RMS residual of the inliers at the estimate, m
    ok: bool  # False: too few points within the gate (the estimate is unchanged)


def _gate(k: int, config: MatchConfig) -> float:
    return max(config.gate_min, config.gate_max * 0.5 ** k)


def _final_iteration(config: MatchConfig) -> int:
    """The first iteration at the final gate."""
    if config.gate_max <= config.gate_min:
        return 0
    return int(math.ceil(math.log2(config.gate_max / config.gate_min)))


class _Linear(NamedTuple):
    J: Array  # (R, 3) Jacobian rows of the used lines
    r: Array  # (R,) residuals, m
    w: Array  # (R,) Cauchy weights
    count: int  # points within the gate


def _linearize(field: MatchField, po: Array, x: Array, gate: float, scale: float) -> _Linear:
    """Residuals and Jacobian of the points ``po`` (odom) within ``gate`` at ``odom2map = x``."""
    c, s = math.cos(x[2]), math.sin(x[2])
    rel = po @ np.array([[c, s], [-s, c]])               # R p_o, (M, 2)
    p = rel + x[:2]
    f = np.floor((p - field.lo) * (1.0 / field.resolution))
    h, w = field.shape
    idx = np.flatnonzero((f[:, 0] >= 0) & (f[:, 0] < w) & (f[:, 1] >= 0) & (f[:, 1] < h))
    flat = (f[idx, 1] * w + f[idx, 0]).astype(np.intp)
    near = field.flat_distance[flat] <= gate
    idx, flat = idx[near], flat[near]
    p, rel = p[idx], rel[idx]
    n = field.flat_normals[flat]                          # (m, 2)
    offsets = field.flat_offsets[flat]
    if field.flat_ambiguous is not None:
        some = np.flatnonzero(field.flat_ambiguous[flat])
        if some.size:
            n[some], offsets[some] = _nearer_line(field, flat[some], p[some])
    r = n[:, 0] * p[:, 0] + n[:, 1] * p[:, 1] - offsets
    J = np.stack([n[:, 0], n[:, 1], n[:, 1] * rel[:, 0] - n[:, 0] * rel[:, 1]], axis=-1)
    wt = 1.0 / (1.0 + (r * (1.0 / scale)) ** 2)
    return _Linear(J, r, wt, int(flat.size))


def _nearer_line(field: MatchField, flat: NDArray[np.intp], p: Array) -> tuple[Array, Array]:
    """``(m, 2)`` normals, ``(m,)`` offsets: per point, its cell's nearer candidate's line."""
    seg = field.segments[field.flat_candidates[flat]]     # (m, 2 candidates, 2 ends, 2)
    a = seg[:, :, 0]
    e = seg[:, :, 1] - a
    d = p[:, None, :] - a
    u = np.clip(np.sum(d * e, axis=-1) / np.sum(e * e, axis=-1), 0.0, 1.0)
    d -= u[..., None] * e
    d2 = np.sum(d * d, axis=-1)
    pick = (d2[:, 1] < d2[:, 0]).astype(np.intp)
    rows = np.arange(flat.size)
    cells = field.normals.reshape(-1, 2, 2)[flat]
    return cells[rows, pick], field.offsets.reshape(-1, 2)[flat][rows, pick]


def match(field: MatchField, points_odom: ArrayLike, odom2map: ArrayLike,
          config: MatchConfig = MatchConfig()) -> MatchResult:
    """Refine ``odom2map`` so that ``points_odom`` (``(M, 2)``, m) lie on the map's lines."""
    po = np.asarray(points_odom, dtype=np.float64).reshape(-1, 2)
    po = po[np.all(np.isfinite(po), axis=1)]
    x0 = np.array(odom2map, dtype=np.float64).reshape(3)
    x = x0.copy()
    final = _final_iteration(config)
    steps = 0
    for k in range(config.iterations):
        lin = _linearize(field, po, x, _gate(k, config), config.robust_scale)
        if lin.count < config.min_points:
            return MatchResult(x0, np.eye(3), lin.count, steps, math.nan, False)
        Jw = lin.J * lin.w[:, None]
        try:
            d = -np.linalg.solve(Jw.T @ lin.J, Jw.T @ lin.r)
        except np.linalg.LinAlgError:
            return MatchResult(x0, np.eye(3), lin.count, steps, math.nan, False)
        x += d
        steps += 1
        if k >= final and abs(d[0]) + abs(d[1]) + abs(d[2]) < config.tolerance:
            break
    return _result(field, po, x, x0, config, steps)


def _result(field: MatchField, po: Array, x: Array, x0: Array, config: MatchConfig,
            steps: int) -> MatchResult:
    """Residuals, covariance and inliers at the estimate ``x`` (final gate)."""
    lin = _linearize(field, po, x, config.gate_min, config.robust_scale)
    if lin.count < config.min_points:
        return MatchResult(x0, np.eye(3), lin.count, steps, math.nan, False)
    used = np.any(lin.J[:, :2] != 0.0, axis=1)
    J, r, w = lin.J[used], lin.r[used], lin.w[used]
    sigma2 = max(float(np.sum(w * r * r) / max(r.size - 3, 1)), config.sigma_min ** 2)
    try:
        cov = sigma2 * np.linalg.inv((J * w[:, None]).T @ J)
    except np.linalg.LinAlgError:
        return MatchResult(x0, np.eye(3), lin.count, steps, math.nan, False)
    x = x.copy()
    x[2] = math.atan2(math.sin(x[2]), math.cos(x[2]))
    return MatchResult(x, cov, lin.count, steps, float(np.sqrt(np.mean(r * r))), True)


def search(field: MatchField, points_odom: ArrayLike, odom2map: ArrayLike, pivot: ArrayLike,
           radius: float, angle: float, step: float = 0.1,
           angle_step: float = math.radians(2.0), sigma: float = 0.1) -> Array:
    """The best ``odom2map`` on a grid of corrections around ``odom2map`` (correlative search).

    Candidates turn the scan about ``pivot`` (the robot in ``map``, m) by ``-angle..angle``
    (rad) and shift it by ``-radius..radius`` (m); each scores ``sum exp(-d^2 / (2 sigma^2))``
    over the points, ``d`` their cell's distance to the map. A start for ``match``.
    """
    po = np.asarray(points_odom, dtype=np.float64).reshape(-1, 2)
    po = po[np.all(np.isfinite(po), axis=1)]
    x0 = np.asarray(odom2map, dtype=np.float64).reshape(3)
    c0 = np.asarray(pivot, dtype=np.float64).reshape(2)
    c, s = math.cos(x0[2]), math.sin(x0[2])
    p = po @ np.array([[c, s], [-s, c]]) + x0[:2] - c0     # the scan in map, about the pivot
    score_of = np.exp(-field.flat_distance ** 2 / (2.0 * sigma * sigma))
    score_of = np.append(score_of, 0.0)                      # index -1: outside
    shifts = np.arange(-radius, radius + 0.5 * step, step)
    angles = np.arange(-angle, angle + 0.5 * angle_step, angle_step)
    h, w = field.shape
    best = (-1.0, 0.0, 0.0, 0.0)
    for a in angles:
        ca, sa = math.cos(a), math.sin(a)
        q = p @ np.array([[ca, sa], [-sa, ca]]) + c0        # (M, 2)
        f = (q - field.lo) * (1.0 / field.resolution)        # (M, 2) in cells
        fx = np.floor(f[:, 0][None, :] + shifts[:, None] / field.resolution)  # (S, M)
        fy = np.floor(f[:, 1][None, :] + shifts[:, None] / field.resolution)
        ok_x = (fx >= 0) & (fx < w)
        ok_y = (fy >= 0) & (fy < h)
        # (Sy, Sx, M) flat indices; -1 (the appended 0 score) outside
        flat = np.where(ok_y[:, None, :] & ok_x[None, :, :],
                        fy[:, None, :] * w + fx[None, :, :], -1).astype(np.intp)
        scores = score_of[flat].sum(axis=-1)
        jy, jx = np.unravel_index(int(np.argmax(scores)), scores.shape)
        if scores[jy, jx] > best[0]:
            best = (float(scores[jy, jx]), float(a), float(shifts[jx]), float(shifts[jy]))
    _, a, dx, dy = best
    # the correction: turn by a about the pivot, then shift: applied to odom2map
    ca, sa = math.cos(a), math.sin(a)
    t = x0[:2] - c0
    t = np.array([ca * t[0] - sa * t[1], sa * t[0] + ca * t[1]]) + c0 + [dx, dy]
    return np.array([t[0], t[1], math.atan2(math.sin(x0[2] + a), math.cos(x0[2] + a))])


def match_reference(field: MatchField, points_odom: ArrayLike, odom2map: ArrayLike,
                    config: MatchConfig = MatchConfig()) -> MatchResult:
    """``match`` with a per-point Python loop (the benchmark's and the tests' reference).

    The same iterations, gates, weights and stop rule, accumulated one point at a time.
    """
    pts = [(float(a), float(b)) for a, b in np.asarray(points_odom, dtype=np.float64)
           .reshape(-1, 2) if math.isfinite(a) and math.isfinite(b)]
    x = [float(v) for v in np.asarray(odom2map, dtype=np.float64).reshape(3)]
    final = _final_iteration(config)
    h, w_cells = field.shape
    lo_x, lo_y = float(field.lo[0]), float(field.lo[1])
    res = field.resolution
    steps = 0
    for k in range(config.iterations):
        gate = _gate(k, config)
        c, s = math.cos(x[2]), math.sin(x[2])
        H = [[0.0] * 3 for _ in range(3)]
        g = [0.0] * 3
        count = 0
        for ox, oy in pts:
            rx, ry = c * ox - s * oy, s * ox + c * oy
            px, py = rx + x[0], ry + x[1]
            i, j = math.floor((px - lo_x) / res), math.floor((py - lo_y) / res)
            if not (0 <= i < w_cells and 0 <= j < h) or field.distance[j, i] > gate:
                continue
            count += 1
            lines = [0, 1]
            if field.segments is not None:   # the candidate segment nearer to the point
                near = []
                for k in field.candidates[j, i]:
                    (ax, ay), (bx, by) = field.segments[k]
                    ex, ey = bx - ax, by - ay
                    u = min(max(((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey), 0.0),
                            1.0)
                    near.append((px - ax - u * ex) ** 2 + (py - ay - u * ey) ** 2)
                lines = [1 if near[1] < near[0] else 0]
            for line in lines:
                nx, ny = field.normals[j, i, line]
                r = nx * px + ny * py - field.offsets[j, i, line]
                row = (nx, ny, -nx * ry + ny * rx)
                wt = 1.0 / (1.0 + (r / config.robust_scale) ** 2)
                for a in range(3):
                    g[a] += wt * row[a] * r
                    for b in range(3):
                        H[a][b] += wt * row[a] * row[b]
        if count < config.min_points:
            return MatchResult(np.asarray(odom2map, dtype=np.float64).reshape(3), np.eye(3),
                               count, steps, math.nan, False)
        try:
            d = -np.linalg.solve(np.array(H), np.array(g))
        except np.linalg.LinAlgError:
            break
        x = [x[0] + d[0], x[1] + d[1], x[2] + d[2]]
        steps += 1
        if k >= final and abs(d[0]) + abs(d[1]) + abs(d[2]) < config.tolerance:
            break
    x0 = np.asarray(odom2map, dtype=np.float64).reshape(3)
    return _result(field, np.array(pts).reshape(-1, 2), np.array(x), x0, config, steps)


def pose_covariance(odom2map: ArrayLike, covariance: ArrayLike, base_in_map: ArrayLike) -> Array:
    """``(3, 3)`` covariance of ``base_link``'s ``[x, y, theta]`` in ``map`` (``base_in_map``).

    A change of ``odom2map`` moves the base by ``[dx - dth (y_b - y), dy + dth (x_b - x), dth]``.
    """
    t = np.asarray(odom2map, dtype=np.float64).reshape(3)
    b = np.asarray(base_in_map, dtype=np.float64).reshape(-1)
    A = np.array([[1.0, 0.0, -(b[1] - t[1])], [0.0, 1.0, b[0] - t[0]], [0.0, 0.0, 1.0]])
    return A @ np.asarray(covariance, dtype=np.float64) @ A.T
