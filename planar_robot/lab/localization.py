"""The localization scenario's check: localized and dead-reckoned base_link against ground truth.

From the bag alone: the truth is ``/ground_truth`` (in ``map``), dead reckoning ``odom``, and
the localized pose at each ``map -> odom`` link that link composed with the odometry at its
stamp (REP-105's chain). Between samples poses follow the arc (``se2.interpolate``).
"""

from __future__ import annotations

from dataclasses import replace
import math
from pathlib import Path
from typing import Any

import numpy as np

from planar_robot import se2
from planar_robot._typing import SECOND_NS, Array
from planar_robot.lab import bagdata
from planar_robot.lab.run import Run
from planar_robot.room import Room

__all__ = ['GOALS', 'SETTLE_S', 'Track', 'analyse_localization', 'poses_at', 'render',
           'tracks']

GOALS = {'rms_m': 0.02, 'rms_deg': 0.5, 'max_m': 0.05, 'max_deg': 1.5, 'drift_m': 0.3}
"""Localized RMS and worst (m, deg); dead reckoning's worst at least ``drift_m``."""
SETTLE_S = 3.0
"""s of driving after which the localized pose must be within the goals."""
TRUTH_TOPIC = '/ground_truth'


def poses_at(samples: bagdata.Poses, stamps_ns: np.ndarray) -> Array:
    """``(M, 3)`` poses of ``samples`` at ``stamps_ns`` (arc between samples; ends held)."""
    s = samples.stamps_ns
    t = np.asarray(stamps_ns, dtype=np.int64)
    if s.size == 1:
        return np.repeat(samples.poses[:1], t.size, axis=0)
    hi = np.clip(np.searchsorted(s, t, side='left'), 1, s.size - 1)
    lo = hi - 1
    span = (s[hi] - s[lo]).astype(np.float64)
    fraction = np.clip((t - s[lo]) / np.where(span > 0, span, 1.0), 0.0, 1.0)
    return se2.interpolate(samples.poses[lo], samples.poses[hi], fraction)


class Track:
    """One estimate of the base against the truth: stamps, poses, errors."""

    def __init__(self, stamps_ns: np.ndarray, poses: Array, truth: Array) -> None:
        self.stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
        self.poses = poses
        self.truth = truth
        self.position_m = np.hypot(poses[:, 0] - truth[:, 0], poses[:, 1] - truth[:, 1])
        self.heading_deg = np.degrees(np.abs(se2.wrap_angle(poses[:, 2] - truth[:, 2])))

    def stats(self, keep: np.ndarray | None = None) -> dict[str, float | int]:
        """RMS, worst and final errors (m, deg) over the samples ``keep`` selects (default all)."""
        m = self.position_m if keep is None else self.position_m[keep]
        d = self.heading_deg if keep is None else self.heading_deg[keep]
        if m.size == 0:
            return {'samples': 0}
        return {'samples': int(m.size), 'rms_m': float(np.sqrt(np.mean(m * m))),
                'max_m': float(m.max()), 'final_m': float(m[-1]),
                'rms_deg': float(np.sqrt(np.mean(d * d))), 'max_deg': float(d.max()),
                'final_deg': float(d[-1])}


def tracks(data: bagdata.BagData, map_frame: str, odom_frame: str, base_frame: str,
           truth_topic: str = TRUTH_TOPIC) -> tuple[Track, Track]:
    """``(localized, dead reckoning)`` against the truth; ``BagDataError`` if one is missing."""
    truth = data.odoms.get(truth_topic)
    if truth is None:
        raise bagdata.BagDataError(f'{data.path}: no {truth_topic} (nav_msgs/Odometry): '
                                   'nothing to measure against')
    odom = data.odom
    if odom is None or odom.child_frame_id != base_frame:
        raise bagdata.BagDataError(f'{data.path}: no odometry of {base_frame!r}')
    links = sorted((k for k in data.links if k.parent == map_frame and k.child == odom_frame),
                   key=lambda k: k.stamp_ns)
    if not links:
        raise bagdata.BagDataError(f'{data.path}: no {map_frame!r} -> {odom_frame!r} link on '
                                   '/tf: the localizer published nothing')
    stamps = np.array([k.stamp_ns for k in links], dtype=np.int64)
    odom2map = se2.pose_to_matrix(*np.stack([k.pose for k in links]).T)
    base2odom = se2.pose_to_matrix(*poses_at(odom, stamps).T)
    localized = se2.matrix_to_pose(odom2map @ base2odom)
    inside = (odom.stamps_ns >= truth.stamps_ns[0]) & (odom.stamps_ns <= truth.stamps_ns[-1])
    reckoned = Track(odom.stamps_ns[inside], odom.poses[inside],
                     poses_at(truth, odom.stamps_ns[inside]))
    return Track(stamps, localized, poses_at(truth, stamps)), reckoned


def _with_truth(data: bagdata.BagData, run: Run) -> bagdata.BagData:
    """``data`` with the robot's ground truth (a fleet robot's view holds its odometry only)."""
    topic = run.robot.topic(TRUTH_TOPIC)
    if topic in data.odoms or topic not in data.types:
        return data
    truth = bagdata.load(run.bag, odom_topic=topic).odom
    return data if truth is None else replace(data, odoms={**data.odoms, topic: truth})


def _tracks(data: bagdata.BagData, run: Run) -> tuple[str, str, Track, Track]:
    """The map and odom frames of the run's (first) robot as its localizer has them, ``tracks``."""
    params = run.scenario.node_params('localizer')
    prefix = run.robot.frame_prefix
    map_frame = str(params.get('map_frame', 'map'))
    odom_frame = prefix + str(params.get('global_frame', 'odom'))
    return map_frame, odom_frame, *tracks(
        _with_truth(data, run), map_frame, odom_frame,
        prefix + str(params.get('base_frame', 'base_link')), run.robot.topic(TRUTH_TOPIC))


def analyse_localization(data: bagdata.BagData, run: Run) -> dict[str, Any]:
    """The ``localization`` entry of the scenario's report."""
    map_frame, odom_frame, localized, reckoned = _tracks(data, run)
    out: dict[str, Any] = {'map_frame': map_frame, 'odom_frame': odom_frame,
                           'localized': localized.stats(),
                           'dead_reckoning': reckoned.stats(), 'goals': dict(GOALS)}
    if data.commands is not None and data.commands.stamps_ns.size:
        settled_ns = int(data.commands.stamps_ns[0]) + int(SETTLE_S * SECOND_NS)
        out['settle_s'] = SETTLE_S
        out['localized_after_settle'] = localized.stats(localized.stamps_ns >= settled_ns)
    first = localized.stats(np.arange(localized.stamps_ns.size) == 0)
    out['first_correction'] = {'position_m': first.get('max_m', math.nan),
                               'heading_deg': first.get('max_deg', math.nan)}
    loc, dr = out['localized'], out['dead_reckoning']
    out['met'] = bool(loc['samples'] and loc['rms_m'] <= GOALS['rms_m']
                      and loc['rms_deg'] <= GOALS['rms_deg'] and loc['max_m'] <= GOALS['max_m']
                      and loc['max_deg'] <= GOALS['max_deg'] and dr['max_m'] >= GOALS['drift_m'])
    return {'localization': out}


def render(data: bagdata.BagData, run: Run, figures_dir: Path, prefix: str,
           room: Room | None) -> dict[str, Path]:
    """The localization figure of the run (``<prefix>paths.png``): name -> file."""
    from planar_robot.lab.localization_figure import render_localization

    map_frame, _, localized, reckoned = _tracks(data, run)
    t0 = int(reckoned.stamps_ns[0]) if reckoned.stamps_ns.size else 0
    path = render_localization(
        reckoned.truth, reckoned.poses, localized.poses,
        (reckoned.stamps_ns - t0) / SECOND_NS,
        np.column_stack([reckoned.position_m, reckoned.heading_deg]),
        (localized.stamps_ns - t0) / SECOND_NS,
        np.column_stack([localized.position_m, localized.heading_deg]),
        figures_dir / f'{prefix}paths.png', segments=None if room is None else room.segments,
        frame=map_frame, goals=(GOALS['max_m'], GOALS['max_deg']))
    return {'localization': path}
