"""diffdrive_sim's parameters: the table, the validated run-time settings, the fixed ids.

``PARAMETERS`` may change at run time (``Settings`` validates them together); ``FIXED`` and
the geometry are read-only.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import numpy as np
from rclpy.node import Node

from planar_robot.drive_config import DriveConfig, DriveConfigError
from planar_robot.nodes.common import (
    ConfigError,
    Param,
    declare_all,
    declare_frame_prefix,
    require,
)

MAX_RATE = 10_000.0
"""Largest ``publish_rate`` (Hz)."""
PARAMETERS = (
    Param('wheel_separation', 0.5, 'distance between the wheels (m), > 0', read_only=True,
          min_value=0.0),
    Param('wheel_radius', 0.05, 'wheel radius (m), > 0: converts wheel_cmd rad/s to m/s',
          read_only=True, min_value=0.0),
    Param('publish_rate', 50.0, 'odom, /tf and joint_states per second (Hz)', min_value=0.0,
          max_value=MAX_RATE),
    Param('initial_pose', [0.0, 0.0, 0.0],
          'start and reset pose [x m, y m, theta rad] in odom_frame'),
    Param('cmd_timeout', 0.5, 'stop the wheels this long after the latest command (s); '
          '0 disables', min_value=0.0, max_value=3600.0),
    Param('max_wheel_speed', 0.0, 'largest wheel rim speed (m/s), 0 = no limit; faster '
          'commands are scaled down', min_value=0.0),
    Param('max_wheel_acceleration', 0.0,
          'largest wheel rim acceleration (m/s^2), 0 = no limit; needs max_wheel_speed',
          min_value=0.0),
    Param('acceleration_step', 0.001, 'step of the acceleration-limited staircase (s)',
          min_value=0.0, max_value=1.0),
    Param('look_ahead', 1.0, 'how far ahead a wheel_cmd/cmd_vel may be stamped (s)',
          min_value=0.0, max_value=60.0),
    Param('look_back', 0.0, 're-integration window (s): a wheel_cmd/cmd_vel stamped up to this '
          'late is integrated from its stamp, rewriting published odometry; 0: a late one '
          'takes effect on arrival (causal)', min_value=0.0, max_value=10.0),
    Param('command_lockstep', False, 'on a simulated clock: while stamped commands have a '
          'publisher, odometry never passes the newest one received (the sim waits for its '
          'driver, which must stream ahead or exit)'),
    Param('pose_covariance_diagonal', [0.001, 0.001, 0.001, 0.001, 0.001, 0.01],
          'odom pose variances (x y z roll pitch yaw)'),
    Param('twist_covariance_diagonal', [0.001, 0.001, 0.001, 0.001, 0.001, 0.01],
          'odom twist variances (vx vy vz wx wy wz)'),
)
"""The run-time settings (validated together by ``Settings``; all but geometry changeable)."""
FIXED = (
    Param('odom_frame', 'odom', 'odometry (global) frame id', read_only=True),
    Param('base_frame', 'base_link', 'robot frame id', read_only=True),
    Param('left_wheel_joint', 'left_wheel_joint', 'left wheel joint name', read_only=True),
    Param('right_wheel_joint', 'right_wheel_joint', 'right wheel joint name', read_only=True),
    Param('cmd_vel_stamped', True, 'cmd_vel is TwistStamped (true) or plain Twist (false)',
          read_only=True),
)
"""Frame ids, joint names and the cmd_vel type: read-only."""
CMD_VEL_TYPES = {True: 'geometry_msgs/msg/TwistStamped', False: 'geometry_msgs/msg/Twist'}
"""The type ``cmd_vel`` is taken as, by ``cmd_vel_stamped``."""
MODEL_PARAMETERS = tuple(f.name for f in dataclasses.fields(DriveConfig))
"""Parameters that are fields of ``DriveConfig`` under the same names."""


class Settings:
    """The validated run-time settings read from a mapping of parameter values."""

    def __init__(self, values: dict[str, Any]) -> None:
        try:
            self.config = DriveConfig(**{name: float(values[name]) for name in MODEL_PARAMETERS})
        except DriveConfigError as exc:
            raise ConfigError(f'parameter {exc.field!r}: {exc.detail}') from None
        self.rate = float(values['publish_rate'])
        self.lockstep = bool(values['command_lockstep'])
        require(math.isfinite(self.rate) and 0.0 < self.rate <= MAX_RATE, 'publish_rate',
                f'must be in (0, {MAX_RATE:g}] Hz, got {self.rate}')
        self.initial_pose = _finite_array(values, 'initial_pose', 3, '[x m, y m, theta rad]')
        self.pose_variance = _finite_array(values, 'pose_covariance_diagonal', 6,
                                           'six variances (x y z roll pitch yaw)', nonneg=True)
        self.twist_variance = _finite_array(values, 'twist_covariance_diagonal', 6,
                                            'six variances (vx vy vz wx wy wz)', nonneg=True)


def _finite_array(values: dict[str, Any], name: str, size: int, what: str,
                  nonneg: bool = False) -> np.ndarray:
    a = np.asarray(list(values[name]), dtype=np.float64)
    require(a.shape == (size,) and bool(np.all(np.isfinite(a))), name,
            f'expected {what}: {size} finite numbers, got {list(values[name])}')
    require(not nonneg or bool(np.all(a >= 0.0)), name, f'must be >= 0, got {a.tolist()}')
    return a


class Fixed(NamedTuple):
    """The read-only ids: frames (with ``frame_prefix``), joint names, the cmd_vel type."""

    odom_frame: str
    base_frame: str
    joints: list[str]
    cmd_vel_stamped: bool


def declare_parameters(node: Node) -> tuple[dict[str, Any], Fixed]:
    """Declare ``PARAMETERS``, ``FIXED`` and ``frame_prefix``; the values and the checked ids."""
    values = declare_all(node, PARAMETERS)
    fixed = declare_all(node, FIXED)
    prefix = declare_frame_prefix(node)
    odom_frame, base_frame = prefix + fixed['odom_frame'], prefix + fixed['base_frame']
    joints = [fixed['left_wheel_joint'], fixed['right_wheel_joint']]
    require(bool(fixed['odom_frame']) and bool(fixed['base_frame'])
            and odom_frame != base_frame, 'base_frame',
            f'odom_frame and base_frame must be distinct non-empty ids, got '
            f'{odom_frame!r}, {base_frame!r}')
    require(joints[0] != joints[1], 'right_wheel_joint',
            f'must differ from left_wheel_joint ({joints[0]!r})')
    return values, Fixed(odom_frame, base_frame, joints, bool(fixed['cmd_vel_stamped']))
