"""The drive timeline's constant-speed pieces: their schedule and exact integration (numpy only).

A piece holds the wheel speeds constant to the next piece's start: one ICC arc. ``schedule``
places the pieces (rules in ``drive_model``), ``integrate`` gives the state at each start.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from planar_robot._typing import SECOND_NS, Array
from planar_robot.kinematics import SERIES_BELOW, diffdrive, wheels_to_body
from planar_robot.se2 import check_pose, wrap_angle

__all__ = ['AT_REST', 'Event', 'Hold', 'Speeds', 'integrate', 'integrate_few', 'limit',
           'schedule']

Speeds = tuple[float, float]  # (left, right) rim speeds, m/s
ZERO: Speeds = (0.0, 0.0)
Event = tuple[int, int, float, float]
"""A command in the timeline: ``(stamp ns, arrival sequence number, v_left, v_right m/s)``."""


class Hold(NamedTuple):
    """What the timeline holds through a piece (and what a restart continues from)."""

    speeds: Speeds  # rim speeds in effect (the command or a staircase step), m/s
    target: Speeds  # commanded rim speeds after the speed limit (zero after a timeout), m/s
    last_cmd_ns: int | None  # stamp of the latest command applied (None: none), ns


AT_REST = Hold(ZERO, ZERO, None)


def limit(speeds: Speeds, max_wheel_speed: float) -> Speeds:
    """``speeds`` scaled by one factor (keeping the curvature) to ``max_wheel_speed`` (0: off)."""
    peak = max(abs(speeds[0]), abs(speeds[1]))
    if max_wheel_speed <= 0.0 or peak <= max_wheel_speed:
        return speeds
    scale = max_wheel_speed / peak
    return (speeds[0] * scale, speeds[1] * scale)


def schedule(t: int, entering: Hold, events: list[Event], *, timeout_ns: int, step_ns: int,
             dv: float, max_wheel_speed: float) -> tuple[list[int], list[Hold], list[bool]]:
    """Piece starts (ns), holds and restart flags from ``t`` on (``events`` stamped >= t).

    ``entering``: the hold just before ``t``. At each command or timeout stamp the later
    arrival wins, then the timeout; then the staircase, ``dv`` m/s per ``step_ns`` (0: none).
    Pieces starting at a command or timeout stamp are restart points.
    """
    speed, target, last = entering
    starts: list[int] = []
    holds: list[Hold] = []
    restarts: list[bool] = []
    i, n = 0, len(events)
    while True:
        while i < n and events[i][0] == t:
            target = limit((events[i][2], events[i][3]), max_wheel_speed)
            last = t
            i += 1
        if timeout_ns and last is not None and last + timeout_ns <= t:
            target = ZERO
        t_event = events[i][0] if i < n else None
        t_timeout = (last + timeout_ns if timeout_ns and last is not None and target != ZERO
                     else None)
        t_next = min((x for x in (t_event, t_timeout) if x is not None), default=None)
        k = 0
        while True:
            speed = target if dv <= 0.0 else _step(speed, target, dv)
            starts.append(t + k * step_ns)
            holds.append(Hold(speed, target, last))
            restarts.append(k == 0)
            k += 1
            if speed == target or (t_next is not None and t + k * step_ns >= t_next):
                break
        if t_next is None:
            break
        t = t_next
    return starts, holds, restarts


def _step(speed: Speeds, target: Speeds, dv: float) -> Speeds:
    """One staircase step of each wheel toward its target, by at most ``dv`` m/s."""
    return tuple(  # type: ignore[return-value]
        t if abs(t - s) <= dv else (s + dv if t > s else s - dv)
        for s, t in zip(speed, target))


def integrate(pose0: Array, angles0: Array, starts: list[int], speeds: Array,
              wheel_separation: float, wheel_radius: float) -> tuple[Array, Array]:
    """Poses (M, 3) and wheel angles (M, 2) at each piece start, from the first's.

    ``speeds`` (M, 2) rim speeds, m/s. Headings are a sum of ``w dt``, positions a sum of
    chords (``diffdrive`` from the origin): one vectorized pass.
    """
    m = len(starts)
    if m == 1:
        return pose0[None, :].copy(), angles0[None, :].copy()
    dt = np.diff(np.asarray(starts, dtype=np.int64)) / SECOND_NS
    vl, vr = speeds[:-1, 0], speeds[:-1, 1]
    _, w = wheels_to_body(vl, vr, wheel_separation)
    heading = pose0[2] + np.concatenate([[0.0], np.cumsum(w * dt)])
    local = np.zeros((m - 1, 3))
    local[:, 2] = heading[:-1]
    chords = diffdrive(local, vl, vr, dt, wheel_separation)[:, :2]
    xy = pose0[:2] + np.concatenate([np.zeros((1, 2)), np.cumsum(chords, axis=0)])
    poses = np.column_stack([xy, wrap_angle(heading)])
    turns = np.concatenate([np.zeros((1, 2)), np.cumsum(speeds[:-1] * dt[:, None], axis=0)])
    return poses, angles0 + turns / wheel_radius


def integrate_few(pose0: Array, angles0: Array, starts: list[int], speeds: list[Speeds],
                  wheel_separation: float, wheel_radius: float,
                  ) -> tuple[list[Array], list[Array]]:
    """``integrate`` on Python floats for a few pieces: the same operations in the same order.

    So the same bits (``cumsum`` adds in sequence; ``np.sin``, ``np.cos`` as ``diffdrive``).
    """
    if len(starts) == 1:
        return [pose0.copy()], [angles0.copy()]
    sep, radius = wheel_separation, wheel_radius
    x0, y0, h0 = float(pose0[0]), float(pose0[1]), float(pose0[2])
    a0l, a0r = float(angles0[0]), float(angles0[1])
    if not (math.isfinite(x0) and math.isfinite(y0) and math.isfinite(h0)):
        check_pose(pose0)  # raises as diffdrive would
    turn = sx = sy = tl = tr = 0.0
    poses = [np.array([x0 + 0.0, y0 + 0.0, _wrap(h0 + 0.0)])]
    angles = [np.array([a0l + 0.0 / radius, a0r + 0.0 / radius])]
    for k in range(1, len(starts)):
        dt = (starts[k] - starts[k - 1]) / SECOND_NS
        vl, vr = speeds[k - 1]
        v, w = 0.5 * (vr + vl), (vr - vl) / sep
        heading = h0 + turn  # the piece's start heading, as integrate's ``local``
        half = 0.5 * w * dt
        chord = v * dt * _sinc(half)
        along = heading + half
        cx = 0.0 + chord * float(np.cos(along))
        cy = 0.0 + chord * float(np.sin(along))
        turn = w * dt if k == 1 else turn + w * dt
        sx, sy = (cx, cy) if k == 1 else (sx + cx, sy + cy)
        tl, tr = (vl * dt, vr * dt) if k == 1 else (tl + vl * dt, tr + vr * dt)
        poses.append(np.array([x0 + sx, y0 + sy, _wrap(h0 + turn)]))
        angles.append(np.array([a0l + tl / radius, a0r + tr / radius]))
    return poses, angles


# Not se2's sinc/wrap_angle: their per-call array cost is what this path avoids (performance.md)
def _sinc(u: float) -> float:
    """``se2.sinc`` of one float (same branches and operations)."""
    if abs(u) < SERIES_BELOW:
        u2 = u * u
        return 1.0 - u2 / 6.0 + u2 * u2 / 120.0
    return float(np.sin(u)) / u


def _wrap(a: float) -> float:
    """``se2.wrap_angle`` of one float (Python's float ``%`` is numpy's ``mod``)."""
    if -math.pi < a <= math.pi:
        return a
    wrapped = math.pi - (math.pi - a) % (2.0 * math.pi)
    return math.pi if wrapped <= -math.pi else wrapped
