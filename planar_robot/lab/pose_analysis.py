"""The robot's poses read back against the closed form: sensing and locomotion.

``sensing``: the robot, laser and cloud at the last scan with a cloud against the configured
pose and mount; ``locomotion``: every ``/odom`` pose against ``kinematics.pose_at`` from the
first ``/wheel_cmd`` stamp.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planar_robot import se2
from planar_robot._typing import SECOND_NS, Array
from planar_robot.frames import FrameError
from planar_robot.lab import bagdata
from planar_robot.lab.closed_form import motion_of
from planar_robot.lab.errors import DemoError
from planar_robot.lab.run import Run

__all__ = ['analyse_locomotion', 'analyse_sensing', 'pose_error']


def pose_error(measured: Array, expected: Array) -> dict[str, float]:
    """Components and norms of ``measured - expected`` (m; heading wrapped, rad)."""
    d = np.asarray(measured, dtype=np.float64) - np.asarray(expected, dtype=np.float64)
    dtheta = float(se2.wrap_angle(d[2]))
    return {'dx': float(d[0]), 'dy': float(d[1]), 'distance': float(np.hypot(d[0], d[1])),
            'dtheta': dtheta}


def _pose_entry(measured: Array, expected: Array) -> dict[str, Any]:
    return {'measured': [float(v) for v in measured],
            'closed_form': [float(v) for v in expected],
            'error': pose_error(measured, expected)}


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
        'scan_stamp_ns': scan.stamp_ns, 'beams': int(scan.ranges.size),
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
        'points': int(cloud.points.shape[0]), 'frame_id': cloud.frame_id,
        'max_error_m': float(np.max(np.abs(cloud.points - expected))) if index.size else 0.0}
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
        'speedup': run.speedup, 'actions': motion.actions.tolist(),
        'wheel_separation': motion.wheel_separation, 'initial_pose': motion.pose0.tolist(),
        'boundary_poses': boundary.tolist(),
        'final_pose': _pose_entry(data.odom.poses[-1], boundary[-1]),
        'final_pose_stamp_s': float(t[-1]), 'at_rest_poses': int(after.sum()),
        'trajectory': {
            't0_ns': t0_ns, 'poses': int(t.size), 'commands': int(data.commands.stamps_ns.size),
            'max_position_error_m': float(position.max()),
            'max_heading_error_rad': float(heading.max())}}
