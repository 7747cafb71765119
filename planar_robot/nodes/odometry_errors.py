"""diffdrive_sim's odometry error model as parameters: declared, validated, built.

``planar_robot.drift``'s model (all 0, the default: exact) and the truth's frame, read-only:
a robot's calibration does not change while it runs.
"""

from __future__ import annotations

from rclpy.node import Node

from planar_robot._typing import Array
from planar_robot.drift import (
    MAX_BIAS,
    MAX_NOISE,
    MAX_SEED,
    DeadReckoning,
    OdometryErrors,
    OdometryErrorsError,
)
from planar_robot.nodes.common import ConfigError, Param, declare_all, require

ODOMETRY_ERRORS = (
    Param('world_frame', 'map', "frame of ground_truth (the room's world; no frame_prefix)",
          read_only=True),
    Param('odom_left_radius_error', 0.0, 'the odometry believes the left wheel radius is '
          'wheel_radius * (1 + this)', read_only=True, min_value=-MAX_BIAS, max_value=MAX_BIAS),
    Param('odom_right_radius_error', 0.0, 'the odometry believes the right wheel radius is '
          'wheel_radius * (1 + this)', read_only=True, min_value=-MAX_BIAS, max_value=MAX_BIAS),
    Param('odom_separation_error', 0.0, 'the odometry believes the wheel separation is '
          'wheel_separation * (1 + this)', read_only=True, min_value=-MAX_BIAS,
          max_value=MAX_BIAS),
    Param('odom_wheel_noise', 0.0, "standard deviation of each wheel's believed travel over "
          'one publish period, as a fraction of that travel (0 = none)', read_only=True,
          min_value=0.0, max_value=MAX_NOISE),
    Param('odom_noise_seed', 0, 'seed of odom_wheel_noise: grid step k draws from (seed, k)',
          read_only=True, min_value=0, max_value=MAX_SEED, integer=True),
)


def declare_odometry_errors(node: Node, base_frame: str, wheel_separation: float,
                            period_ns: int, pose0: Array, start_ns: int,
                            ) -> tuple[str, DeadReckoning | None]:
    """Declare ``ODOMETRY_ERRORS``; ``world_frame`` and the dead reckoning (None: exact odometry).

    It starts at ``pose0`` at ``start_ns`` on the ``period_ns`` grid; ``ConfigError`` names a bad
    parameter.
    """
    values = declare_all(node, ODOMETRY_ERRORS)
    world_frame = values['world_frame']
    require(bool(world_frame) and world_frame != base_frame, 'world_frame',
            f'must be a frame id other than base_frame, got {world_frame!r}')
    try:
        errors = OdometryErrors(
            values['odom_left_radius_error'], values['odom_right_radius_error'],
            values['odom_separation_error'], values['odom_wheel_noise'],
            values['odom_noise_seed'])
    except OdometryErrorsError as exc:
        raise ConfigError(f'parameter {exc.field!r}: {exc.detail}') from None
    if errors.exact:
        return world_frame, None
    return world_frame, DeadReckoning(errors, wheel_separation, period_ns, pose0, start_ns)
