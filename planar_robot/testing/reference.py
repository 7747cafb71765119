"""An independent reference for the tests: the lab's differential drive, written literally.

It shares none of ``kinematics.diffdrive``'s arithmetic: the R = v / w form, one scalar step
at a time, the straight line as its own case (w == 0 exactly). R loses precision when
``0 < |w t|`` is tiny: give it plans whose turning rate is 0 or well away from it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from planar_robot._typing import Array

__all__ = ['lab_pose_at', 'lab_step', 'wrap']


def wrap(theta: float) -> float:
    """``theta`` (rad) in (-pi, pi]."""
    wrapped = math.remainder(theta, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


def lab_step(x: float, y: float, th: float, vl: float, vr: float, t: float,
             sep: float) -> tuple[float, float, float]:
    """The pose after rim speeds ``(vl, vr)`` m/s for ``t`` s, wheels ``sep`` m apart (R = v/w)."""
    v = (vr + vl) / 2.0
    w = (vr - vl) / sep
    if w == 0.0:
        return x + v * math.cos(th) * t, y + v * math.sin(th) * t, wrap(th)
    r = v / w
    return (x - r * math.sin(th) + r * math.sin(th + w * t),
            y + r * math.cos(th) - r * math.cos(th + w * t), wrap(th + w * t))


def lab_pose_at(start: ArrayLike, actions: ArrayLike, sep: float, times: ArrayLike) -> Array:
    """(N, 3) poses at (N,) ``times`` (s from the first action) of a robot driving ``actions``.

    ``start`` (3,) [x m, y m, theta rad]; ``actions`` (K, 3) (v_left m/s, v_right m/s,
    duration s). Held at ``start`` before 0 and at the end after the last action.
    """
    start_pose = tuple(float(c) for c in np.asarray(start, dtype=np.float64))
    rows = np.asarray(actions, dtype=np.float64).reshape(-1, 3)
    begins, poses = [], []
    t, pose = 0.0, start_pose
    for vl, vr, duration in rows:  # the pose at each action's start
        begins.append(t)
        poses.append(pose)
        pose = lab_step(*pose, vl, vr, duration, sep)
        t += duration
    query = np.asarray(times, dtype=np.float64)
    out = np.empty(query.shape + (3,))
    for index, tq in np.ndenumerate(query):
        if tq <= 0.0 or not rows.size:
            out[index] = start_pose
            continue
        k = int(np.searchsorted(begins, tq, side='right')) - 1  # the action running at tq
        vl, vr, duration = rows[k]
        out[index] = lab_step(*poses[k], vl, vr, min(tq - begins[k], duration), sep)
    return out
