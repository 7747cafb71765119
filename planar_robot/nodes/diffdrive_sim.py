"""diffdrive_sim: a differential-drive base driver, simulated exactly from its wheel commands.

Inputs (relative names, remappable; QoS COMMAND):

- ``wheel_left/velocity``, ``wheel_right/velocity`` (``std_msgs/Float64``, rim speed m/s):
  applied on arrival; the other wheel keeps its current command.
- ``wheel_cmd`` (``sensor_msgs/JointState``, rad/s for ``left_wheel_joint`` and
  ``right_wheel_joint``, times ``wheel_radius``): applied **at its header stamp** (zero stamp:
  now). A command stamped up to ``look_ahead`` s ahead waits for its stamp; one up to
  ``look_back`` s late is integrated from its stamp (re-integrated from the last state
  before it); anything else is dropped with a warning. A driver that stamps its commands
  and sends them a little ahead (``drive_script``) thus gets an exact run whatever the DDS
  latency.
- ``cmd_vel`` (``geometry_msgs/TwistStamped``, as Jazzy's diff_drive_controller; plain
  ``Twist`` with ``cmd_vel_stamped:=false``, applied on arrival): inverse kinematics.

Non-finite, out-of-window or malformed commands are dropped with a throttled warning; with
``max_wheel_speed`` a too-fast command is scaled down (both wheels, same factor).

Outputs at ``publish_rate`` Hz, all with one stamp (the node clock's now; ``use_sim_time``
works): ``odom`` (``nav_msgs/Odometry``, pose in ``odom_frame`` *at the stamp*, twist in
``base_frame``, covariance diagonals from parameters) and ``joint_states`` (wheel angles and
speeds), QoS STATE; and ``odom_frame -> base_frame`` on ``/tf`` (``tf2_msgs/TFMessage``,
tf2's QoS). The wheel links come, as on any ROS robot, from ``joint_states`` through
robot_state_publisher and the robot's URDF, not from here.
Service ``~/reset`` (``std_srvs/Empty``): back to ``initial_pose``, wheels at rest and at 0 rad,
pending commands dropped.

The motion model is ``planar_robot.drive_model`` (exact ICC arcs between command stamps,
zero-order hold, ``cmd_timeout``, optional speed and acceleration limits). Geometry, frame
ids, joint names and the cmd_vel type are read-only; the other parameters can be changed at
run time (validated; a change applies from that moment on). A bad value at start exits with
status 2 and a message naming the parameter.
"""

from __future__ import annotations

from collections.abc import Sequence
import math
import os
import signal
from typing import Any

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Empty

from planar_robot import adapters
from planar_robot.drive_model import (
    CommandError,
    DriveConfig,
    DriveConfigError,
    DriveModel,
    DriveState,
)
from planar_robot.kinematics import body_to_wheels, wheel_linear_speed
from planar_robot.nodes.common import ConfigError, ThrottledWarnings, declare, require, run
from planar_robot.nodes.tf import FrameBroadcaster
from planar_robot.qos import COMMAND, STATE

MAX_RATE = 10_000.0
SPIN_PERIOD = 0.05
"""Seconds the spin loop may block: how soon a signal is noticed."""
DEFAULT_POSE_COVARIANCE = [0.001, 0.001, 0.001, 0.001, 0.001, 0.01]
DEFAULT_TWIST_COVARIANCE = [0.001, 0.001, 0.001, 0.001, 0.001, 0.01]
MODEL_PARAMETERS = ('wheel_separation', 'wheel_radius', 'cmd_timeout', 'max_wheel_speed',
                    'max_wheel_acceleration', 'acceleration_step', 'look_ahead', 'look_back')
"""Parameters that are fields of ``DriveConfig`` under the same names."""


class _Settings:
    """The validated run-time settings read from a mapping of parameter values."""

    def __init__(self, values: dict[str, Any]) -> None:
        try:
            self.config = DriveConfig(**{name: float(values[name]) for name in MODEL_PARAMETERS})
        except DriveConfigError as exc:
            raise ConfigError(f'parameter {exc.field!r}: {exc.detail}') from None
        self.rate = float(values['publish_rate'])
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


class DiffDriveSim(Node):
    """Wheel commands in; odometry, the odom -> base link and wheel joint states out."""

    def __init__(self, **kwargs: Any) -> None:
        """``kwargs`` go to ``Node`` (``namespace``, ``context``, ``parameter_overrides``...)."""
        super().__init__('diffdrive_sim', **kwargs)
        values = {
            'wheel_separation': declare(self, 'wheel_separation', 0.5,
                                        'distance between the wheels (m), > 0', read_only=True,
                                        min_value=0.0),
            'wheel_radius': declare(self, 'wheel_radius', 0.05,
                                    'wheel radius (m), > 0: converts wheel_cmd rad/s to m/s',
                                    read_only=True, min_value=0.0),
            'publish_rate': declare(self, 'publish_rate', 50.0,
                                    'odom, /tf and joint_states per second (Hz)',
                                    min_value=0.0, max_value=MAX_RATE),
            'initial_pose': declare(self, 'initial_pose', [0.0, 0.0, 0.0],
                                    'start and reset pose [x m, y m, theta rad] in odom_frame'),
            'cmd_timeout': declare(self, 'cmd_timeout', 0.5,
                                   'stop the wheels this long after the latest command (s); '
                                   '0 disables', min_value=0.0, max_value=3600.0),
            'max_wheel_speed': declare(self, 'max_wheel_speed', 0.0,
                                       'largest wheel rim speed (m/s), 0 = no limit; faster '
                                       'commands are scaled down', min_value=0.0),
            'max_wheel_acceleration': declare(
                self, 'max_wheel_acceleration', 0.0,
                'largest wheel rim acceleration (m/s^2), 0 = no limit; needs max_wheel_speed',
                min_value=0.0),
            'acceleration_step': declare(self, 'acceleration_step', 0.001,
                                         'step of the acceleration-limited staircase (s)',
                                         min_value=0.0, max_value=1.0),
            'look_ahead': declare(self, 'look_ahead', 1.0,
                                  'how far ahead a wheel_cmd/cmd_vel may be stamped (s)',
                                  min_value=0.0, max_value=60.0),
            'look_back': declare(self, 'look_back', 0.25,
                                 'how late a wheel_cmd/cmd_vel may be stamped (s); it is '
                                 'integrated from its stamp', min_value=0.0, max_value=10.0),
            'pose_covariance_diagonal': declare(
                self, 'pose_covariance_diagonal', DEFAULT_POSE_COVARIANCE,
                'odom pose variances (x y z roll pitch yaw)'),
            'twist_covariance_diagonal': declare(
                self, 'twist_covariance_diagonal', DEFAULT_TWIST_COVARIANCE,
                'odom twist variances (vx vy vz wx wy wz)'),
        }
        self.odom_frame = declare(self, 'odom_frame', 'odom', 'odometry (global) frame id',
                                  read_only=True)
        self.base_frame = declare(self, 'base_frame', 'base_link', 'robot frame id',
                                  read_only=True)
        self.joints = [
            declare(self, 'left_wheel_joint', 'left_wheel_joint', 'left wheel joint name',
                    read_only=True),
            declare(self, 'right_wheel_joint', 'right_wheel_joint', 'right wheel joint name',
                    read_only=True),
        ]
        stamped = declare(self, 'cmd_vel_stamped', True,
                          'cmd_vel is TwistStamped (true) or plain Twist (false)',
                          read_only=True)
        require(bool(self.odom_frame) and bool(self.base_frame)
                and self.odom_frame != self.base_frame, 'base_frame',
                f'odom_frame and base_frame must be distinct non-empty ids, got '
                f'{self.odom_frame!r}, {self.base_frame!r}')
        require(self.joints[0] != self.joints[1], 'right_wheel_joint',
                f'must differ from left_wheel_joint ({self.joints[0]!r})')
        self._settings = _Settings(values)
        self._model = DriveModel(self._settings.config, self._settings.initial_pose,
                                 self._now_ns())
        self._warn = ThrottledWarnings(self.get_logger())

        self._odom_pub = self.create_publisher(Odometry, 'odom', STATE)
        self._tf = FrameBroadcaster(self)
        self._joints_pub = self.create_publisher(JointState, 'joint_states', STATE)
        self.create_subscription(Float64, 'wheel_left/velocity',
                                 lambda m: self.on_wheel('left', m), COMMAND)
        self.create_subscription(Float64, 'wheel_right/velocity',
                                 lambda m: self.on_wheel('right', m), COMMAND)
        self.create_subscription(JointState, 'wheel_cmd', self.on_wheel_cmd, COMMAND)
        if stamped:
            self.create_subscription(TwistStamped, 'cmd_vel', self.on_cmd_vel_stamped, COMMAND)
        else:
            self.create_subscription(Twist, 'cmd_vel', self.on_cmd_vel, COMMAND)
        self.create_service(Empty, '~/reset', self.on_reset)
        self._timer = self.create_timer(1.0 / self._settings.rate, self.publish_state)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        cfg = self._settings.config
        self.get_logger().info(
            f'l={cfg.wheel_separation:g} m r={cfg.wheel_radius:g} m, {self._settings.rate:g} Hz, '
            f'{self.odom_frame} -> {self.base_frame} from {self._settings.initial_pose.tolist()}, '
            f'cmd_timeout {cfg.cmd_timeout:g} s, windows -{cfg.look_back:g}/+{cfg.look_ahead:g} s')

    # -- commands ------------------------------------------------------------------------

    def on_wheel(self, side: str, msg: Float64) -> None:
        """One wheel's rim speed (m/s), applied now."""
        try:
            self._accepted(self._model.command_wheel(side, msg.data, self._now_ns()), 'wheel')
        except CommandError as exc:
            self._warn(f'wheel_{side}:{type(exc).__name__}',
                       f'wheel_{side}/velocity dropped: {exc}')

    def on_wheel_cmd(self, msg: JointState) -> None:
        """Joint speeds (rad/s) of both wheels, applied at the message's stamp."""
        try:
            phi_dot = adapters.joint_velocities(msg, self.joints)
            vl, vr = wheel_linear_speed(phi_dot, self._settings.config.wheel_radius)
            cmd = self._model.command(vl, vr, adapters.stamp_to_ns(msg.header.stamp),
                                      self._now_ns())
        except ValueError as exc:  # CommandError, or a malformed JointState
            self._warn(f'wheel_cmd:{type(exc).__name__}', f'wheel_cmd dropped: {exc}')
            return
        self._accepted(cmd, 'wheel_cmd')

    def on_cmd_vel_stamped(self, msg: TwistStamped) -> None:
        """A body twist applied at the message's stamp."""
        self._apply_twist(msg.twist, adapters.stamp_to_ns(msg.header.stamp))

    def on_cmd_vel(self, msg: Twist) -> None:
        """A body twist applied now."""
        self._apply_twist(msg, 0)

    def _apply_twist(self, twist: Twist, stamp_ns: int) -> None:
        v, w = adapters.twist_to_body(twist)
        vl, vr = body_to_wheels(v, w, self._settings.config.wheel_separation)
        try:
            cmd = self._model.command(vl, vr, stamp_ns, self._now_ns())
        except CommandError as exc:
            self._warn(f'cmd_vel:{type(exc).__name__}', f'cmd_vel dropped: {exc}')
            return
        self._accepted(cmd, 'cmd_vel')

    def _accepted(self, cmd: Any, kind: str) -> None:
        if cmd.limited:
            self._warn(f'{kind}_limit', f'{kind} scaled down to max_wheel_speed '
                       f'({self._settings.config.max_wheel_speed:g} m/s): '
                       f'({cmd.v_left:.4g}, {cmd.v_right:.4g}) m/s')

    # -- outputs -------------------------------------------------------------------------

    def publish_state(self) -> None:
        """Publish odom, the odom -> base link and the joint states at now."""
        now = self._now_ns()
        if now < self._model.start_ns:
            self._warn('time', f'time jumped back {(self._model.start_ns - now) / 1e9:.3f} s: '
                       'restarting the timeline from the last pose')
            self._model.reset(self._model.state_at(self._model.start_ns).pose, now)
        self._model.forget(now)
        self.publish(self._model.state_at(now))

    def publish(self, state: DriveState) -> None:
        """Publish one state on odom, /tf and joint_states, all with its stamp."""
        s = self._settings
        self._odom_pub.publish(adapters.odometry(
            state.pose, state.v, state.w, self.odom_frame, self.base_frame, state.stamp_ns,
            s.pose_variance, s.twist_variance))
        self._tf.send([adapters.pose_to_transform(state.pose, self.odom_frame, self.base_frame,
                                                  state.stamp_ns)])
        self._joints_pub.publish(adapters.joint_state(
            self.joints, state.wheel_angles, state.wheel_speeds / s.config.wheel_radius,
            state.stamp_ns))

    def on_reset(self, request: Empty.Request, response: Empty.Response) -> Empty.Response:
        """Back to ``initial_pose`` with the wheels at rest; pending commands dropped."""
        self._model.reset(self._settings.initial_pose, self._now_ns())
        self.get_logger().info(f'reset to {self._settings.initial_pose.tolist()}')
        return response

    # -- parameters ----------------------------------------------------------------------

    def _candidate(self, params: list[Parameter]) -> _Settings:
        names = (*MODEL_PARAMETERS, 'publish_rate', 'initial_pose', 'pose_covariance_diagonal',
                 'twist_covariance_diagonal')
        values = {name: self.get_parameter(name).value for name in names}
        values.update({p.name: p.value for p in params if p.name in values})
        return _Settings(values)

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        try:
            self._candidate(params)
        except (ConfigError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        old, new = self._settings, self._candidate(params)
        self._settings = new
        if new.config != old.config:
            self._model.reconfigure(new.config, self._now_ns())
        if new.rate != old.rate:
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / new.rate, self.publish_state)
        self.get_logger().info('parameters set: ' + ', '.join(
            f'{p.name}={p.value}' for p in params))

    # -- helpers -------------------------------------------------------------------------

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds


def spin(node: Node) -> None:
    """Spin ``node`` until SIGINT/SIGTERM or shutdown, with rclpy's EventsExecutor if present.

    The events executor takes about a third less CPU than the default one at 1 kHz (see
    bench/bench_diffdrive.py); ``PLANAR_ROBOT_EXECUTOR=single`` picks the default one. The
    signals only set a flag checked between callbacks: a KeyboardInterrupt raised inside a
    timer callback run by the events executor would be logged as a fatal error.
    """
    try:
        from rclpy.experimental.events_executor import EventsExecutor
    except ImportError:
        EventsExecutor = None  # noqa: N806
    if EventsExecutor is None or os.environ.get('PLANAR_ROBOT_EXECUTOR') == 'single':
        executor = SingleThreadedExecutor(context=node.context)
    else:
        executor = EventsExecutor(context=node.context)
    stop: list[int] = []
    previous = {sig: signal.signal(sig, lambda signum, _: stop.append(signum))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    executor.add_node(node)
    try:
        # spin_once in a loop: this build's EventsExecutor.spin() never runs the timers.
        while not stop and rclpy.ok(context=node.context):
            executor.spin_once(timeout_sec=SPIN_PERIOD)
    finally:
        executor.shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point: ``diffdrive_sim --ros-args -p wheel_separation:=0.5 ...``."""
    return run(DiffDriveSim, args, spin=spin)


if __name__ == '__main__':
    raise SystemExit(main())
