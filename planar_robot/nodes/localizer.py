"""localizer: the robot in ``map`` from laser scans, odometry and a map; ``map -> odom`` on /tf.

Topics and parameters: README.md ("localizer", "The localizer: the robot in map"). Each scan,
looked up in odom by ``scan_lookup.ScanLookup``, is matched against ``map_file`` (a map_server
YAML or a room file) by ``localization.match`` from the last correction ``odom2map``; the node
owns only that correction (REP-105: ``map -> odom -> base_link``). After a start or a scan not
matched, a correlative search around the start or the last match comes first.
"""

from __future__ import annotations

from collections.abc import Sequence
import math
from typing import Any

from geometry_msgs.msg import PoseWithCovarianceStamped
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import LaserScan

from planar_robot import PACKAGE, adapters
from planar_robot._typing import Array
from planar_robot.localization import MatchConfig, match, pose_covariance, search
from planar_robot.match_field import field_from_file
from planar_robot.nodes.common import (
    ConfigError,
    ThrottledWarnings,
    declare,
    installed_file,
    require,
    run,
)
from planar_robot.nodes.scan_lookup import (
    BadScan,
    ScanFrames,
    ScanLookup,
    declare_lookup_parameters,
)
from planar_robot.nodes.tf import FrameBroadcaster
from planar_robot.projection import project_scan
from planar_robot.qos import COMMAND, STATE
from planar_robot.se2 import check_pose, compose, invert, matrix_to_pose, pose_to_matrix


class Localizer(Node):
    """LaserScan + odometry in, ``map -> odom`` and the pose in ``map`` out, one per scan."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('localizer', **kwargs)
        params = declare_lookup_parameters(self)
        self.odom_frame = params.global_frame
        prefix = self.get_parameter('frame_prefix').value
        map_file = declare(self, 'map_file', installed_file('data/room.yaml'),
                           'map_server YAML (+ PGM) or room file (walls and boxes) to '
                           'localize on', read_only=True)
        require(bool(map_file), 'map_file', f'no map given and {PACKAGE} is not installed')
        self.map_frame = declare(self, 'map_frame', 'map', "the map's frame", read_only=True)
        require(bool(self.map_frame), 'map_frame', 'must be a frame id, got an empty one')
        base = declare(self, 'base_frame', 'base_link', 'the robot frame', read_only=True)
        self.base_frame = prefix + base
        initial = declare(self, 'initial_pose', [0.0, 0.0, 0.0],
                          "base_frame's pose [x m, y m, theta rad] in map_frame at the first "
                          'scan', read_only=True)
        try:
            self._start: Array | None = check_pose(np.asarray(initial, dtype=np.float64),
                                                   'initial_pose')
        except ValueError as exc:
            raise ConfigError(f'parameter {"initial_pose"!r}: {exc}') from None
        resolution = declare(self, 'field_resolution', 0.02,
                             "cell side (m) of a room file's association grid (a map file "
                             'uses its own)', read_only=True, min_value=0.001, max_value=1.0)
        self.search_radius = declare(self, 'search_radius', 0.6,
                                     'how far (m) from the start pose the first match looks',
                                     read_only=True, min_value=0.0, max_value=5.0)
        self.search_angle = declare(self, 'search_angle', math.radians(25.0),
                                    'how far (rad) from the start heading the first match '
                                    'looks', read_only=True, min_value=0.0, max_value=math.pi)
        d = MatchConfig()
        gate_max = declare(self, 'gate_max', 0.3, 'points farther than this (m) from the map '
                           'are left out at the first iteration of a scan', read_only=True,
                           min_value=0.001, max_value=10.0)
        gate_min = declare(self, 'gate_min', d.gate_min, "the gate's final value (m)",
                           read_only=True, min_value=0.001, max_value=10.0)
        scale = declare(self, 'robust_scale', d.robust_scale, 'Cauchy weight scale (m)',
                        read_only=True, min_value=1e-4, max_value=10.0)
        iterations = declare(self, 'iterations', d.iterations,
                             'Gauss-Newton iterations per scan at most', read_only=True,
                             min_value=1, max_value=1000, integer=True)
        min_points = declare(self, 'min_points', d.min_points,
                             'fewer scan points near the map: the scan is not used',
                             read_only=True, min_value=3, max_value=100000, integer=True)
        require(gate_min <= gate_max, 'gate_min', f'must not exceed gate_max ({gate_max}), '
                f'got {gate_min}')
        self.config = MatchConfig(gate_max=float(gate_max), gate_min=float(gate_min),
                                  robust_scale=float(scale), iterations=int(iterations),
                                  min_points=int(min_points))
        try:
            self.field, what = field_from_file(map_file, float(resolution))
        except ValueError as exc:
            raise ConfigError(f'parameter {"map_file"!r}: {exc}') from None
        self.odom2map: Array = np.zeros(3)
        """The current correction ``[x m, y m, theta rad]`` (odom's pose in map)."""
        self._lost = True
        """Whether the next match starts with a search (after a start or a failure)."""
        self.matched = 0
        self.failed = 0
        self._warn = ThrottledWarnings(self.get_logger())
        self._tf = FrameBroadcaster(self)
        self._pose_pub = self.create_publisher(PoseWithCovarianceStamped, 'pose', STATE)
        self.create_subscription(PoseWithCovarianceStamped, 'initialpose', self.on_initial_pose,
                                 COMMAND)
        self.lookup = ScanLookup(self, params, self.localize)
        self.graph = self.lookup.graph
        self.lookup.subscribe()
        self.get_logger().info(
            f'localizing {self.base_frame!r} in {self.map_frame!r} on the {what}; start '
            f'{[round(float(v), 6) for v in self._start]}, publishing {self.map_frame!r} -> '
            f'{self.odom_frame!r}')

    def on_initial_pose(self, msg: PoseWithCovarianceStamped) -> None:
        """``initialpose``: restart from its pose (``base_frame`` in ``map_frame``)."""
        try:
            frame, _, pose, _ = adapters.pose_with_covariance_to_pose(msg)
        except ValueError as exc:
            self._warn('initialpose', f'ignored an initial pose: {exc}')
            return
        if frame not in ('', self.map_frame):
            self._warn('initialpose', f'ignored an initial pose in {frame!r}: expected '
                       f'{self.map_frame!r}')
            return
        self._start = pose
        self.get_logger().info(f'initial pose {[round(float(v), 6) for v in pose]}: '
                               'restarting at the next scan')

    def localize(self, msg: LaserScan, frames: ScanFrames) -> None:
        """Match a scan whose transforms are known; publish the correction and the pose."""
        try:
            base2odom = self.graph.lookup(self.odom_frame, self.base_frame, frames.stamp_ns)
            points, _ = project_scan(frames.ranges, msg.angle_min, msg.angle_increment,
                                     msg.range_min, msg.range_max, frames.laser2global,
                                     check=False)
        except ValueError as exc:
            raise BadScan(f'bad scan: {exc}') from None
        if self._start is not None:  # the start is the estimate until a scan matches
            self.odom2map = matrix_to_pose(compose(pose_to_matrix(*self._start),
                                                   invert(base2odom)))
            self._start = None
            self._lost = True
        guess = self.odom2map
        if self._lost and (self.search_radius > 0.0 or self.search_angle > 0.0):
            # around the start or the last match, not the last search: a lost estimate stays
            base_in_map = compose(pose_to_matrix(*guess), base2odom)[:2, 2]
            guess = search(self.field, points, guess, base_in_map, self.search_radius,
                           self.search_angle)
        result = match(self.field, points, guess, self.config)
        if not result.ok:
            self.failed += 1
            self._lost = True
            self._warn('match', f'scan stamped {frames.stamp_ns / 1e9:.3f} s not matched: '
                       f'{result.inliers} points near the map (min_points '
                       f'{self.config.min_points}); the correction is kept')
        else:
            self.matched += 1
            self._lost = False
            self.odom2map = result.odom2map
        base2map = compose(pose_to_matrix(*self.odom2map), base2odom)
        base_pose = matrix_to_pose(base2map)
        cov = pose_covariance(self.odom2map, result.covariance, base_pose)
        self._tf.send([adapters.pose_to_transform(self.odom2map, self.map_frame,
                                                  self.odom_frame, frames.stamp_ns)])
        self._pose_pub.publish(adapters.pose_with_covariance(base_pose, cov, self.map_frame,
                                                             frames.stamp_ns))


def main(args: Sequence[str] | None = None) -> int:
    """Entry point: ``localizer --ros-args -p map_file:=map.yaml -p initial_pose:=[x,y,th]``."""
    return run(Localizer, args)


if __name__ == '__main__':
    raise SystemExit(main())
