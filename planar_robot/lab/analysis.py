"""A recorded scenario against its closed form: read the bag back, compare, render figures.

``analyse(run, ...)`` reads the run's bag (``bagdata``, rosbags: an independent reader),
runs the analyses the scenario's ``lab_scenario.analyses`` names (``ANALYSES``), and renders
the figures (``plot_bag.render_bag``). Every analysis is ``(BagData, Run) -> dict``; its keys
go into the scenario's entry of ``report.json`` (``report.py`` renders the known ones).

- ``sensing``: the robot, the laser and the cloud at the last scan that has a cloud, from the
  recorded ``/tf`` / ``/tf_static`` and ``/cloud``, against the configured pose and mount;
- ``locomotion``: every ``/odom`` pose against ``kinematics.pose_at`` (the actions the driver
  was given, from the configured start pose; aligned on the first ``/wheel_cmd`` stamp) and
  the final pose against ``kinematics.simulate``.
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

__all__ = ['ANALYSES', 'Analysis', 'analyse', 'analyse_locomotion', 'analyse_sensing', 'check',
           'motion_of', 'pose_error']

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


ANALYSES: dict[str, Analysis] = {
    'locomotion': analyse_locomotion,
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
    rendered = plot_bag.render_bag(data, figures_dir, motion_of(run), max_frames)
    result['figures'] = {name: str(path) for name, path in rendered.files.items()}
    return result
