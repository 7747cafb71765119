"""A recorded scenario against its closed form: read the bag back, compare, render figures.

``analyse(run, ...)`` reads the run's bag (``bagdata``, rosbags: an independent reader),
runs the analyses the scenario's ``lab_scenario.analyses`` names (``ANALYSES``), and renders
the figures (``plot_bag.render_bag``). Every analysis is ``(BagData, Run) -> dict``; its keys
go into the scenario's entry of ``report.json`` (``report.py`` renders the known ones).

- ``sensing``: the robot, the laser and the cloud at the last scan that has a cloud, from the
  recorded ``/tf`` / ``/tf_static`` and ``/cloud``, against the configured pose and mount;
- ``locomotion``: every ``/odom`` pose against ``kinematics.pose_at`` (the actions the driver
  was given, from the configured start pose; aligned on the first ``/wheel_cmd`` stamp) and
  the final pose against ``kinematics.simulate``;
- ``map``: the last recorded ``/map`` against the room the laser saw (``laser_sim``'s
  ``room_file``, default the installed ``data/room.yaml``): ``occupancy.score_map``'s
  precision and recalls, ``recall_hits`` over the true hit points of every scan the map
  holds (``true_hit_points``: each beam ray-cast in the room from the laser's pose at its
  time, from the recorded frame links: the simulator's exact pose). Independent of the map
  and of the recorded ranges and clouds.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from planar_robot import se2
from planar_robot._typing import SECOND_NS, Array
from planar_robot.frames import FrameError
from planar_robot.lab import bagdata, plot_bag
from planar_robot.lab.errors import DemoError, ScenarioError
from planar_robot.lab.runner import Run
from planar_robot.lab.scenario import Scenario
from planar_robot.occupancy import score_map
from planar_robot.projection import beam_stamps
from planar_robot.room import Room, load_room
from planar_robot.scan import beam_angles

__all__ = ['ANALYSES', 'MAP_GOALS', 'Analysis', 'analyse', 'analyse_locomotion', 'analyse_map',
           'analyse_sensing', 'check', 'map_room', 'motion_of', 'pose_error', 'score_final_map',
           'true_hit_points']

Analysis = Callable[[bagdata.BagData, Run], dict[str, Any]]
"""An analysis: the bag read back and the run -> its entries of the scenario's report."""


def pose_error(measured: Array, expected: Array) -> dict[str, float]:
    """Components and norms of ``measured - expected`` (heading wrapped to (-pi, pi])."""
    d = np.asarray(measured, dtype=np.float64) - np.asarray(expected, dtype=np.float64)
    dtheta = float(se2.wrap_angle(d[2]))
    return {'dx': float(d[0]), 'dy': float(d[1]), 'distance': float(np.hypot(d[0], d[1])),
            'dtheta': dtheta}


def _pose_entry(measured: Array, expected: Array) -> dict[str, Any]:
    return {'measured': [float(v) for v in measured],
            'closed_form': [float(v) for v in expected],
            'error': pose_error(measured, expected)}


def motion_of(run: Run) -> plot_bag.Motion | None:
    """The closed form of what the run drove (None when nothing drove)."""
    if run.actions is None:
        return None
    sim = run.scenario.node_params('diffdrive_sim')
    return plot_bag.Motion(np.asarray(sim['initial_pose'], dtype=np.float64), run.actions,
                           float(sim.get('wheel_separation', 0.5)))


def analyse_sensing(data: bagdata.BagData, run: Run) -> dict[str, Any]:
    """Robot, laser and cloud from the bag against the configured pose and mount."""
    scenario = run.scenario
    if not data.scans:
        raise DemoError(f'{data.path}: no LaserScan recorded')
    sim = scenario.node_params('diffdrive_sim')
    rep = scenario.node_params('scan_replayer')
    world = str(scenario.node_params('scan_to_world').get('global_frame', 'odom'))
    base = str(rep.get('base_frame', 'base_link'))
    base2world = np.asarray(sim['initial_pose'], dtype=np.float64)
    laser2base = np.asarray(rep['mount'], dtype=np.float64)
    laser2world_T = se2.pose_to_matrix(*base2world) @ se2.pose_to_matrix(*laser2base)
    graph = data.frame_graph()
    scan = next((s for s in reversed(data.scans)
                 if any(c.stamp_ns == s.stamp_ns for c in data.clouds)), data.scans[-1])
    try:
        measured_base = se2.matrix_to_pose(graph.lookup(world, base, scan.stamp_ns))
        measured_laser = se2.matrix_to_pose(graph.lookup(world, scan.frame_id, scan.stamp_ns))
    except FrameError as exc:
        raise DemoError(f'{data.path}: frames at the last scan: {exc}') from None
    out: dict[str, Any] = {
        'scan_stamp_ns': scan.stamp_ns,
        'beams': int(scan.ranges.size),
        'valid_beams': int(np.isfinite(scan.points()[:, 0]).sum()),
        'robot_pose': _pose_entry(measured_base, base2world),
        'laser_pose': _pose_entry(measured_laser, se2.matrix_to_pose(laser2world_T)),
    }
    cloud = next((c for c in reversed(data.clouds) if c.stamp_ns == scan.stamp_ns), None)
    if cloud is None:
        out['cloud'] = None
        return out
    pts = scan.points()
    index = cloud.index if cloud.index is not None else np.flatnonzero(np.isfinite(pts[:, 0]))
    expected = se2.transform_points(laser2world_T, pts[index])
    out['cloud'] = {
        'points': int(cloud.points.shape[0]),
        'frame_id': cloud.frame_id,
        'max_error_m': float(np.max(np.abs(cloud.points - expected))) if index.size else 0.0,
    }
    return out


def analyse_locomotion(data: bagdata.BagData, run: Run) -> dict[str, Any]:
    """Final pose and trajectory from the bag against the closed form."""
    motion = motion_of(run)
    if motion is None:
        raise DemoError(f'{run.scenario.name}: the locomotion analysis needs a driver')
    if data.odom is None:
        raise DemoError(f'{data.path}: no Odometry recorded')
    if data.commands is None:
        raise DemoError(f'{data.path}: no wheel_cmd recorded (drive_script started before '
                        'the recorder subscribed?)')
    boundary = motion.boundary_poses()
    t0_ns = int(data.commands.stamps_ns[0])
    t = (data.odom.stamps_ns - t0_ns).astype(np.float64) / SECOND_NS
    expected = motion.pose_at(t)
    d = data.odom.poses - expected
    position = np.hypot(d[:, 0], d[:, 1])
    heading = np.abs(se2.wrap_angle(d[:, 2]))
    after = t >= motion.duration
    return {
        'speedup': run.speedup,
        'actions': motion.actions.tolist(),
        'wheel_separation': motion.wheel_separation,
        'initial_pose': motion.pose0.tolist(),
        'boundary_poses': boundary.tolist(),
        'final_pose': _pose_entry(data.odom.poses[-1], boundary[-1]),
        'final_pose_stamp_s': float(t[-1]),
        'at_rest_poses': int(after.sum()),
        'trajectory': {
            't0_ns': t0_ns,
            'poses': int(t.size),
            'commands': int(data.commands.stamps_ns.size),
            'max_position_error_m': float(position.max()),
            'max_heading_error_rad': float(heading.max()),
        },
    }


MAP_GOALS = {'precision': 0.98, 'recall_hits': 0.95}
"""Issue 12's goals for the survey's final map, noise off."""


def true_hit_points(data: bagdata.BagData, room: Room, global_frame: str,
                    until_ns: int | None = None) -> tuple[Array, int, int]:
    """Where the beams of the bag's scans really met the room's walls (m, ``global_frame``).

    Every scan stamped at or before ``until_ns`` (default: all): its beams' angles
    (``angle_min + i * angle_increment``) and times (``stamp + i * time_increment``), the
    laser's pose at each from the recorded links, ray-cast in ``room`` (``Room.hit_points``,
    within the scan's range limits). Returns ``(M, 2)`` points (NaN rows: no wall in range),
    the scans used and the scans left out for want of frames.
    """
    graph = data.frame_graph(tolerance_ns=0)   # the true pose: no holding past the samples
    points: list[Array] = []
    used = skipped = 0
    for scan in data.scans:
        if until_ns is not None and scan.stamp_ns > until_ns:
            continue
        n = scan.ranges.size
        stamps = (beam_stamps(scan.stamp_ns, n, scan.time_increment)
                  if scan.time_increment != 0.0 else scan.stamp_ns)
        try:
            laser2global = graph.lookup(global_frame, scan.frame_id, stamps)
        except FrameError:
            skipped += 1
            continue
        angles = beam_angles(n, scan.angle_min, scan.angle_increment)
        points.append(room.hit_points(laser2global, angles, scan.range_min, scan.range_max))
        used += 1
    return (np.concatenate(points) if points else np.zeros((0, 2))), used, skipped


def score_final_map(data: bagdata.BagData, room: Room) -> dict[str, Any]:
    """The bag's last map scored against ``room`` (the ``map`` entry of the report)."""
    if not data.maps:
        raise DemoError(f'{data.path}: no OccupancyGrid recorded')
    final = data.maps[-1]
    if final.yaw != 0.0:
        raise DemoError(f'{data.path}: the last map is rotated ({final.yaw} rad): '
                        'score_map needs a grid aligned with its frame')
    seen, used, skipped = true_hit_points(data, room, final.frame_id, final.stamp_ns)
    s = score_map(final.values, final.resolution, final.origin, room, seen_points=seen)
    height, width = final.values.shape
    return {'map': {
        'stamp_ns': final.stamp_ns, 'frame_id': final.frame_id, 'maps': len(data.maps),
        'width': width, 'height': height, 'resolution': final.resolution,
        'origin': [float(v) for v in final.origin],
        'room': room.name, 'scans_scored': used, 'scans_without_frames': skipped,
        'precision': s.precision, 'recall_hits': s.recall_hits, 'recall': s.recall,
        'recall_one_cell': s.recall_one_cell, 'occupied': s.occupied,
        'occupied_on_walls': s.occupied_on_walls, 'hit_cells': s.hit_cells,
        'hit_cells_occupied': s.hit_cells_occupied, 'boundary': s.boundary,
        'boundary_seen': s.boundary_seen, 'boundary_seen_occupied': s.boundary_seen_occupied,
        'goals': dict(MAP_GOALS),
        'goals_met': bool(s.precision >= MAP_GOALS['precision']
                          and s.recall_hits >= MAP_GOALS['recall_hits']),
    }}


def map_room(run: Run) -> tuple[Room, str]:
    """The room the run's laser saw (``laser_sim``'s ``room_file``) and its path."""
    path = run.scenario.node_params('laser_sim').get('room_file') or plot_bag.installed_room()
    if not path:
        raise DemoError(f'{run.scenario.name}: no room file (laser_sim room_file unset and '
                        'no installed data/room.yaml)')
    try:
        return load_room(path), str(path)
    except ValueError as exc:
        raise DemoError(f'{run.scenario.name}: {exc}') from None


def analyse_map(data: bagdata.BagData, run: Run) -> dict[str, Any]:
    """The last ``/map`` against the room the laser saw."""
    room, path = map_room(run)
    out = score_final_map(data, room)
    out['map']['room_file'] = path
    return out


ANALYSES: dict[str, Analysis] = {
    'locomotion': analyse_locomotion,
    'map': analyse_map,
    'sensing': analyse_sensing,
}
"""The analyses a scenario's ``lab_scenario.analyses`` may name."""
NEEDS_DRIVER = frozenset({'locomotion'})
"""Analyses that compare what a driver drove."""


def check(scenario: Scenario) -> None:
    """Raise ``ScenarioError`` unless every analysis the scenario names can run on it."""
    for name in scenario.analyses:
        if name not in ANALYSES:
            raise ScenarioError(f'{scenario.params_file}: lab_scenario.analyses: unknown '
                                f'{name!r} (known: {", ".join(sorted(ANALYSES))})')
        if name in NEEDS_DRIVER and not scenario.driver:
            raise ScenarioError(f'{scenario.params_file}: lab_scenario.analyses: {name!r} '
                                'needs a driver')


def analyse(run: Run, max_frames: int, figures_dir: Path) -> dict[str, Any]:
    """Read the run's bag back, run its analyses, render its figures: its report entry."""
    check(run.scenario)
    data = bagdata.load(run.bag)
    result: dict[str, Any] = {
        'description': run.scenario.description,
        'bag': str(run.bag),
        'domain_id': run.domain_id,
        'wall_s': run.wall_s,
        'logs': str(run.log_dir),
        'duration_s': data.duration_s,
        'counts': data.counts,
        'types': data.types,
        'analyses': list(run.scenario.analyses),
    }
    if run.actions_file is not None:
        result['actions_file'] = str(run.actions_file)
    for name in run.scenario.analyses:
        result.update(ANALYSES[name](data, run))
    room, room_file = map_room(run) if 'map' in run.scenario.analyses else (None, '')
    rendered = plot_bag.render_bag(data, figures_dir, motion_of(run), max_frames, room,
                                   room_file)
    result['figures'] = {name: str(path) for name, path in rendered.files.items()}
    return result
