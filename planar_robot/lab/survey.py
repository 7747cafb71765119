"""The survey: the clouds and scans against the room's walls and the closed-form robot.

Every cloud point's distance to the room, as recorded and re-projected under both rules
(arc, tf2's linear); each scan cast again from the closed-form robot; the clearance.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planar_robot import se2
from planar_robot._typing import SECOND_NS, Array
from planar_robot.lab import bagdata
from planar_robot.lab.closed_form import DEFAULT_MOUNT, LASER, motion_of, room_of
from planar_robot.lab.errors import DemoError
from planar_robot.lab.run import Run
from planar_robot.laser import LaserSpec, cast_scan, measure
from planar_robot.projection import project_scan
from planar_robot.room import Room

__all__ = ['ON_A_WALL_M', 'analyse_survey', 'distance_stats', 'reproject']

ON_A_WALL_M = 1e-5
"""The survey's goal: every cloud point (noise off) within this of a room segment (m)."""


def distance_stats(room: Room, points: Array) -> dict[str, float | int]:
    """Max, 99th percentile and mean distance (m) of ``(M, 2)`` points to the room's walls."""
    if points.shape[0] == 0:
        return {'points': 0, 'max_m': 0.0, 'p99_m': 0.0, 'mean_m': 0.0}
    d = room.distance(points)
    return {'points': int(d.size), 'max_m': float(d.max()),
            'p99_m': float(np.percentile(d, 99.0)), 'mean_m': float(d.mean())}


def reproject(data: bagdata.BagData, scans: list[bagdata.Scan], world: str,
              rule: str) -> tuple[Array, int]:
    """``(M, 2)`` points of ``scans`` in ``world`` (each beam at its time) and the scans missed."""
    graph = data.frame_graph(tolerance_ns=0, interpolation=rule)
    points: list[Array] = []
    missed = 0
    for scan, laser2world in bagdata.scan_frames(graph, scans, world):
        if laser2world is None:
            missed += 1
            continue
        pts, _ = project_scan(scan.ranges, scan.angle_min, scan.angle_increment,
                              scan.range_min, scan.range_max, laser2world, check=False)
        points.append(pts)
    return (np.concatenate(points) if points else np.zeros((0, 2))), missed


def _truth(data: bagdata.BagData, run: Run, room: Room, mount: Array) -> dict[str, Any]:
    """Each scan against the closed-form robot: its beams cast from the true laser poses."""
    motion = motion_of(run)
    assert motion is not None and data.commands is not None
    t0 = int(data.commands.stamps_ns[0])
    changes = t0 + np.rint(np.concatenate([[0.0], np.cumsum(motion.actions[:, 2])])
                           * SECOND_NS).astype(np.int64)
    assert data.odom is not None
    tick = int(np.median(np.diff(data.odom.stamps_ns)))  # the odometry's period, ns
    laser2base = se2.pose_to_matrix(*mount)
    worst: list[float] = []
    across: list[bool] = []
    unlike = 0
    for scan in data.scans:
        spec = LaserSpec(beams=int(scan.ranges.size), angle_min=scan.angle_min,
                         angle_increment=scan.angle_increment, range_min=scan.range_min,
                         range_max=scan.range_max, time_increment=scan.time_increment)
        stamps = spec.beam_stamps(scan.stamp_ns)
        base = motion.pose_at((stamps - t0).astype(np.float64) / SECOND_NS)
        want = measure(cast_scan(room.caster, se2.pose_to_matrix(
            base[:, 0], base[:, 1], base[:, 2]) @ laser2base, spec), spec)
        both = np.isfinite(want) & np.isfinite(scan.ranges)
        unlike += int(np.sum(np.isfinite(want) != np.isfinite(scan.ranges)))
        worst.append(float(np.max(np.abs(scan.ranges[both] - want[both]), initial=0.0)))
        lo, hi = int(stamps.min()), int(stamps.max())
        across.append(bool(np.any((changes > lo - tick) & (changes < hi + tick))))
    err, crossing = np.array(worst), np.array(across)
    off = err > ON_A_WALL_M
    return {
        't0_ns': t0, 'scans': int(err.size), 'max_range_error_m': float(err.max()),
        'scans_off': int(off.sum()), 'scans_across_a_change': int(crossing.sum()),
        'scans_off_across_a_change': int((off & crossing).sum()),
        'max_range_error_elsewhere_m': float(err[~crossing].max(initial=0.0)),
        'beams_unlike': unlike, 'pose_sample_ns': tick}


def _clearance(room: Room, poses: Array, mount: Array) -> dict[str, Any]:
    """How close the base and the laser came to the room; inside: rays four ways hit it."""
    laser = se2.pose_to_matrix(poses[:, 0], poses[:, 1], poses[:, 2]) @ se2.pose_to_matrix(
        *mount)
    step = max(poses.shape[0] // 500, 1)
    origins = np.repeat(poses[::step, :2], 4, axis=0)
    ways = np.tile([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]],
                   (origins.shape[0] // 4, 1))
    return {'poses': int(poses.shape[0]),
            'min_clearance_base_m': float(room.distance(poses[:, :2]).min()),
            'min_clearance_laser_m': float(room.distance(laser[:, :2, 2]).min()),
            'inside': bool(np.all(np.isfinite(room.caster.cast(origins, ways))))}


def analyse_survey(data: bagdata.BagData, run: Run) -> dict[str, Any]:
    """``{'survey': ...}``: the module docstring's figures."""
    scenario = run.scenario
    room = room_of(scenario)
    if room is None:
        raise DemoError(f'{scenario.name}: the survey analysis needs {LASER}')
    if not data.clouds or not data.scans:
        raise DemoError(f'{data.path}: no PointCloud2 or no LaserScan recorded')
    if data.odom is None:
        raise DemoError(f'{data.path}: no Odometry recorded')
    laser = scenario.node_params(LASER)
    world = run.robot.frame_prefix + str(
        scenario.node_params('scan_to_world').get('global_frame', 'odom'))
    mount = np.asarray(laser.get('mount', DEFAULT_MOUNT), dtype=np.float64)
    noise = {'range_noise_stddev': float(laser.get('range_noise_stddev', 0.0)),
             'dropout_probability': float(laser.get('dropout_probability', 0.0))}
    clouds = {c.stamp_ns for c in data.clouds}
    projected = [s for s in data.scans if s.stamp_ns in clouds]
    recorded = np.concatenate([c.points for c in data.clouds])
    distance = {'recorded': distance_stats(room, recorded)}
    missed = {}
    for rule in se2.INTERPOLATIONS:
        points, missed[rule] = reproject(data, projected, world, rule)
        distance[rule] = distance_stats(room, points)
    rec = distance['recorded']
    out: dict[str, Any] = {
        'room': {'name': room.name, 'segments': int(room.segments.shape[0])},
        'noise': noise, 'goal_m': ON_A_WALL_M,
        'scans': len(data.scans), 'clouds': len(data.clouds),
        'reprojected_scans': len(projected), 'not_covered': missed, 'distance': distance,
        'ratio_linear_to_recorded': {
            k: (distance['linear'][k] / rec[k] if rec[k] > 0.0 else None)
            for k in ('max_m', 'p99_m')},
        'goal_met': bool(rec['max_m'] <= ON_A_WALL_M),
        'trajectory': _clearance(room, data.odom.poses, mount), 'truth': None}
    if noise['range_noise_stddev'] == 0.0 and run.actions is not None \
            and data.commands is not None:
        out['truth'] = _truth(data, run, room, mount)
    return {'survey': out}
