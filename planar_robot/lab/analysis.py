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
  ``room_file``, default the installed ``data/room.yaml``): ``map_score.score_map``'s
  precision and recalls, ``recall_hits`` over the true hit points of every scan the map
  holds (``true_hit_points``: each beam ray-cast in the room from the laser's pose at its
  time, from the recorded frame links: the simulator's exact pose). Independent of the map
  and of the recorded ranges and clouds.
- ``localization``: the localized and the dead-reckoned base against ground truth
  (``lab/localization.py``), and its figure;
- ``survey``: every cloud point's distance to the nearest segment of the room laser_sim
  scanned, as recorded (scan_to_world, arc interpolation) and with the bag's scans
  re-projected through the bag's links under both rules (arc, tf2's linear); each scan
  against the closed-form robot (its beams cast from the true pose at their times); the
  trajectory's clearance to the room.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from planar_robot import se2
from planar_robot._typing import SECOND_NS, Array
from planar_robot.frames import FrameError
from planar_robot.lab import bagdata, localization, plot_bag
from planar_robot.lab.errors import DemoError, ScenarioError
from planar_robot.lab.map_score import score_map
from planar_robot.lab.run import Run
from planar_robot.lab.scenario import Scenario, share_dir
from planar_robot.laser import LaserSpec, cast_scan, measure
from planar_robot.occupancy import MapConfig, OccupancyMap, config_from, scan_rays
from planar_robot.projection import project_scan
from planar_robot.room import Room, load_room
from planar_robot.scan import beam_angles

__all__ = ['ANALYSES', 'MAP_GOALS', 'ON_A_WALL_M', 'Analysis', 'analyse', 'analyse_locomotion',
           'analyse_map', 'analyse_sensing', 'analyse_survey', 'check', 'distance_stats',
           'map_room', 'motion_of', 'pose_error', 'rebuild_map', 'reproject', 'room_file_of',
           'room_of', 'score_final_map', 'true_hit_points']

ON_A_WALL_M = 1e-5
"""The survey's goal: every cloud point (noise off) within this of a room segment (m)."""
LASER = 'laser_sim'
DEFAULT_MOUNT = (0.2, 0.0, float(np.pi))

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
    """The closed form of what the run (its first robot) drove (None when nothing drove)."""
    if run.actions is None:
        return None
    sim = run.scenario.node_params('diffdrive_sim')
    return plot_bag.Motion(np.asarray(run.robot.pose, dtype=np.float64), run.actions,
                           float(sim.get('wheel_separation', 0.5)))


def analyse_sensing(data: bagdata.BagData, run: Run) -> dict[str, Any]:
    """Robot, laser and cloud from the bag against the configured pose and mount."""
    scenario = run.scenario
    if not data.scans:
        raise DemoError(f'{data.path}: no LaserScan recorded')
    rep = scenario.node_params('scan_replayer')
    prefix = run.robot.frame_prefix
    world = prefix + str(scenario.node_params('scan_to_world').get('global_frame', 'odom'))
    base = prefix + str(rep.get('base_frame', 'base_link'))
    base2world = np.asarray(run.robot.pose, dtype=np.float64)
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
    scans = (s for s in data.scans if until_ns is None or s.stamp_ns <= until_ns)
    for scan, laser2global in bagdata.scan_frames(graph, scans, global_frame):
        if laser2global is None:
            skipped += 1
            continue
        angles = beam_angles(scan.ranges.size, scan.angle_min, scan.angle_increment)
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
    path = room_file_of(run.scenario)
    room = room_of(run.scenario)
    if room is None or path is None:
        raise DemoError(f'{run.scenario.name}: no room: the map analysis needs {LASER}')
    return room, str(path)


REBUILD_NOISE_M = 0.01
"""Range noise (m, Gaussian) of the offline rebuild that scores a noisy map."""
REBUILD_SEED = 12


def rebuild_map(data: bagdata.BagData, config: MapConfig, global_frame: str, until_ns: int,
                noise_m: float = 0.0, seed: int = REBUILD_SEED) -> OccupancyMap:
    """The map the bag's scans make through its links (the ``scan_to_map`` core, offline).

    Every scan stamped at or before ``until_ns``, each beam at its own time; ``noise_m``
    adds seeded Gaussian noise to the finite ranges (as ``laser_sim``'s
    ``range_noise_stddev`` would have). Scans the links do not cover are left out.
    """
    graph = data.frame_graph(tolerance_ns=0)
    grid = OccupancyMap(config)
    rng = np.random.default_rng(seed)
    scans = (s for s in data.scans if s.stamp_ns <= until_ns)
    for scan, laser2global in bagdata.scan_frames(graph, scans, global_frame):
        if laser2global is None:
            continue
        ranges = scan.ranges
        if noise_m > 0.0:
            finite = np.isfinite(ranges)
            ranges = np.where(finite, ranges + rng.normal(0.0, noise_m, ranges.size), ranges)
        grid.integrate(*scan_rays(ranges, scan.angle_min, scan.angle_increment, scan.range_min,
                                  scan.range_max, laser2global, check=False))
    return grid


def analyse_map(data: bagdata.BagData, run: Run) -> dict[str, Any]:
    """The last ``/map`` against the room the laser saw; the same map rebuilt offline.

    The offline rebuild runs ``scan_to_map``'s core on the bag's scans with the scenario's
    map parameters: without noise it must give the recorded map (cells that differ are
    counted: scans the recorder and the node did not both get), and with
    ``REBUILD_NOISE_M`` of range noise it scores the map a noisy laser would give.
    """
    room, path = map_room(run)
    out = score_final_map(data, room)
    entry = out['map']
    entry['room_file'] = path
    final = data.maps[-1]
    config = config_from(run.scenario.node_params('scan_to_map'))
    seen, _, _ = true_hit_points(data, room, final.frame_id, final.stamp_ns)
    rebuilt: dict[str, Any] = {}
    for label, noise in (('noise_off', 0.0), ('noise', REBUILD_NOISE_M)):
        grid = rebuild_map(data, config, final.frame_id, final.stamp_ns, noise)
        values = grid.occupancy()
        score = score_map(values, grid.resolution, grid.origin, room, seen_points=seen)
        rebuilt[label] = {'range_noise_stddev': noise, 'precision': score.precision,
                          'recall_hits': score.recall_hits, 'recall': score.recall,
                          'recall_one_cell': score.recall_one_cell}
        if noise == 0.0:
            same = (values.shape == final.values.shape
                    and np.allclose(grid.origin, final.origin, rtol=0.0, atol=1e-9))
            rebuilt[label]['cells_differing'] = (
                int(np.count_nonzero(values != final.values)) if same else None)
    entry['rebuilt'] = rebuilt
    entry['config'] = {'resolution': config.resolution, 'hit': config.hit, 'miss': config.miss,
                       'min_logodds': config.min_logodds, 'max_logodds': config.max_logodds}
    return out


def room_file_of(scenario: Scenario) -> Path | None:
    """The room file laser_sim scans in ``scenario`` (its ``room_file``, or the installed one).

    None when the scenario runs no laser_sim.
    """
    if LASER not in scenario.nodes:
        return None
    return Path(scenario.node_params(LASER).get('room_file')
                or share_dir() / 'data' / 'room.yaml')


def room_of(scenario: Scenario) -> Room | None:
    """The room laser_sim scans in ``scenario`` (``room_file_of``); None without laser_sim."""
    path = room_file_of(scenario)
    if path is None:
        return None
    try:
        return load_room(path)
    except ValueError as exc:
        raise DemoError(f'{scenario.params_file}: {LASER} room_file: {exc}') from None


def distance_stats(room: Room, points: Array) -> dict[str, float | int]:
    """Max, 99th percentile and mean distance (m) of ``(M, 2)`` points to the room's walls."""
    if points.shape[0] == 0:
        return {'points': 0, 'max_m': 0.0, 'p99_m': 0.0, 'mean_m': 0.0}
    d = room.distance(points)
    return {'points': int(d.size), 'max_m': float(d.max()),
            'p99_m': float(np.percentile(d, 99.0)), 'mean_m': float(d.mean())}


def reproject(data: bagdata.BagData, scans: list[bagdata.Scan], world: str,
              rule: str) -> tuple[Array, int]:
    """The ``scans`` projected into ``world`` through the bag's links under ``rule``.

    Each beam through the chain at its own time (``stamp + i * time_increment``), in
    float64; returns the ``(M, 2)`` points and how many scans the links do not cover.
    """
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
    tick = _tick_ns(data)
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
        'beams_unlike': unlike, 'pose_sample_ns': tick,
    }


def _tick_ns(data: bagdata.BagData) -> int:
    """The median time between the recorded odometry samples (ns)."""
    assert data.odom is not None
    return int(np.median(np.diff(data.odom.stamps_ns)))


def _clearance(room: Room, poses: Array, mount: Array) -> dict[str, Any]:
    """How close the base and the laser came to the room, and whether they stayed in it.

    Inside: rays in four directions from every base position hit the room (it is closed
    around the robot).
    """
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
    """The survey's figures: ``{'survey': {...}}``.

    The clouds against the room's walls (as recorded; re-projected, arc and linear), the
    scans against the closed-form robot (noise off, with a driver), the trajectory's
    clearance to the room.
    """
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
        'reprojected_scans': len(projected), 'not_covered': missed,
        'distance': distance,
        'ratio_linear_to_recorded': {
            k: (distance['linear'][k] / rec[k] if rec[k] > 0.0 else None)
            for k in ('max_m', 'p99_m')},
        'goal_met': bool(rec['max_m'] <= ON_A_WALL_M),
        'trajectory': _clearance(room, data.odom.poses, mount),
        'truth': None,
    }
    if noise['range_noise_stddev'] == 0.0 and run.actions is not None \
            and data.commands is not None:
        out['truth'] = _truth(data, run, room, mount)
    return {'survey': out}


ANALYSES: dict[str, Analysis] = {
    'localization': localization.analyse_localization,
    'locomotion': analyse_locomotion,
    'map': analyse_map,
    'sensing': analyse_sensing,
    'survey': analyse_survey,
}
"""The analyses a scenario's ``lab_scenario.analyses`` may name."""
NEEDS_DRIVER = frozenset({'locomotion'})
"""Analyses that compare what a driver drove."""
NEEDS_NODE = {'survey': LASER, 'localization': 'localizer'}
"""Analyses that need a node in the scenario."""


def check(scenario: Scenario) -> None:
    """Raise ``ScenarioError`` unless every analysis the scenario names can run on it."""
    for name in scenario.analyses:
        if name not in ANALYSES:
            raise ScenarioError(f'{scenario.params_file}: lab_scenario.analyses: unknown '
                                f'{name!r} (known: {", ".join(sorted(ANALYSES))})')
        if name in NEEDS_DRIVER and not scenario.driver:
            raise ScenarioError(f'{scenario.params_file}: lab_scenario.analyses: {name!r} '
                                'needs a driver')
        if name in NEEDS_NODE and NEEDS_NODE[name] not in scenario.nodes:
            raise ScenarioError(f'{scenario.params_file}: lab_scenario.analyses: {name!r} '
                                f'needs {NEEDS_NODE[name]} among the nodes')


def analyse(run: Run, max_frames: int, figures_dir: Path) -> dict[str, Any]:
    """Read the run's bag back, run its analyses, render its figures: its report entry.

    Several robots: the analyses and figures of each (``robots``: name -> its entries and
    figures, ``<prefix><robot>_*``, from its namespace's topics and its prefixed frames), and
    ``trajectories`` (every robot's path) from the whole bag.
    """
    check(run.scenario)
    data = bagdata.load(run.bag)
    result: dict[str, Any] = {
        'description': run.scenario.description,
        'bag': str(run.bag),
        'domain_id': run.domain_id,
        'wall_s': run.wall_s,
        'real_time_factor': run.real_time_factor,
        'sim_s': run.sim_s,
        'drive_wall_s': run.drive_wall_s,
        'logs': str(run.log_dir),
        'duration_s': data.duration_s,
        'counts': data.counts,
        'types': data.types,
        'analyses': list(run.scenario.analyses),
    }
    if len(run.robots) <= 1:
        if run.actions_file is not None:
            result['actions_file'] = str(run.actions_file)
            result['speedup'] = run.speedup
        result.update(_analyse_robot(data, run, max_frames, figures_dir,
                                     run.scenario.figure_prefix))
        return result
    result['robots'] = {}
    for r in run.robots:
        one = bagdata.load(run.bag, namespace=r.robot.namespace)
        own = replace(one, odoms={} if one.odom is None else {
            f'{r.robot.namespace}/odom': one.odom})  # its figures, not everyone's
        entry: dict[str, Any] = {'namespace': r.robot.namespace,
                                 'frame_prefix': r.robot.frame_prefix,
                                 'initial_pose': list(r.robot.pose),
                                 'mirrored': r.robot.mirrored}
        if r.actions_file is not None:
            entry['actions_file'] = str(r.actions_file)
        if r.params_file is not None:
            entry['params_file'] = str(r.params_file)
        entry.update(_analyse_robot(own, run.for_robot(r), max_frames, figures_dir,
                                    f'{run.scenario.figure_prefix}{r.robot.name}_'))
        result['robots'][r.robot.name] = entry
    rendered = plot_bag.Rendered()
    figures_dir.mkdir(parents=True, exist_ok=True)
    plot_bag.render_motion(replace(data, odom=None), figures_dir, rendered,
                           prefix=run.scenario.figure_prefix)
    result['figures'] = {name: str(path) for name, path in rendered.files.items()}
    return result


def _analyse_robot(data: bagdata.BagData, run: Run, max_frames: int, figures_dir: Path,
                   prefix: str) -> dict[str, Any]:
    """The scenario's analyses and figures of ``run``'s (first) robot."""
    result: dict[str, Any] = {}
    for name in run.scenario.analyses:
        result.update(ANALYSES[name](data, run))
    room = room_of(run.scenario)
    room_file = room_file_of(run.scenario)
    rendered = plot_bag.render_bag(data, figures_dir, motion_of(run), max_frames, room,
                                   '' if room_file is None else str(room_file), prefix)
    result['figures'] = {name: str(path) for name, path in rendered.files.items()}
    if 'localization' in run.scenario.analyses:
        result['figures'].update({name: str(path) for name, path in localization.render(
            data, run, figures_dir, prefix, room).items()})
    return result
