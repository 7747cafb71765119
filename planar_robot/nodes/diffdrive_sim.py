"""diffdrive_sim: a differential-drive base driver, simulated exactly from its wheel commands.

Topics, QoS, parameters and when a command applies (``look_ahead``, ``look_back``,
``command_lockstep``, clock jumps): README.md, "Nodes" and "Faster than real time". A sample
is also published at each wheel-speed change, so between two samples the motion is one arc,
exact to interpolate. The motion is ``drive_model``'s; the parameters ``nodes.diffdrive_params``;
a sample's messages ``nodes.diffdrive_outputs``; the odometry's errors ``nodes.odometry_errors``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from geometry_msgs.msg import Twist, TwistStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.timer import Timer
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Empty

from planar_robot import adapters
from planar_robot._typing import SECOND_NS
from planar_robot.drive_model import Command, CommandError, DriveModel, DriveState
from planar_robot.kinematics import body_to_wheels, wheel_linear_speed
from planar_robot.nodes import common
from planar_robot.nodes.clock_jumps import SOURCE_CHANGED, on_jump_back
from planar_robot.nodes.common import NO_SUBSCRIPTION_EVENTS, ConfigError, ThrottledWarnings, run
from planar_robot.nodes.diffdrive_outputs import DriveOutputs
from planar_robot.nodes.diffdrive_params import (
    CMD_VEL_TYPES,
    PARAMETERS,
    Settings,
    declare_parameters,
)
from planar_robot.nodes.episodes import EpisodeWarnings
from planar_robot.nodes.foreign_types import ForeignTypeWatch
from planar_robot.nodes.odometry_errors import declare_odometry_errors
from planar_robot.qos import COMMAND
from planar_robot.subscriptions import draining_subscription

EXECUTOR = 'single'
"""The SingleThreadedExecutor runs a due odom tick before queued commands; the EventsExecutor
lets a backlog stall odom (docs/reliability.md, "The 1 kHz stall").
"""
HOLD_RETRY = 0.005
"""s of wall time between two looks while odometry waits for a command (lockstep)."""
MAX_CATCH_UP = 10_000
"""Most grid samples one tick publishes after a simulated clock jumped ahead."""


class DiffDriveSim(Node):
    """Wheel commands in; odometry, the odom -> base link and wheel joint states out."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('diffdrive_sim', **kwargs)
        values, fixed = declare_parameters(self)
        self.odom_frame, self.base_frame, self.joints, stamped = fixed
        self._settings = Settings(values)
        self._model = DriveModel(self._settings.config, self._settings.initial_pose,
                                 self._now_ns())
        self.world_frame, self._belief = declare_odometry_errors(
            self, self.base_frame, self._settings.config.wheel_separation, self._period_ns,
            self._settings.initial_pose, self._model.start_ns)
        """The truth's frame; the drifting odometry (None: exact, the estimate is the truth)."""
        self._warn = ThrottledWarnings(self.get_logger())
        self._over_limit = EpisodeWarnings(self.get_logger())
        self._last: DriveState | None = None
        """The last state published (stamps only increase)."""
        self._retry: Timer | None = None
        self._newest_cmd_ns: int | None = None
        """Stamp of the newest stamped command accepted (``command_lockstep``)."""
        # As tf2_ros' Buffer; rcl reports no system clock stepping back: publish_state checks it
        self._jump_handle = on_jump_back(self, self._on_time_jump)

        # no QoS event handlers on the hot path (common.NO_PUBLISHER_EVENTS says why)
        commands = {'event_callbacks': NO_SUBSCRIPTION_EVENTS, 'limit': COMMAND.depth}
        self._outputs = DriveOutputs(self, fixed, self.world_frame, self._settings)
        # commands drained: a queued backlog costs its callbacks, not an executor cycle each
        draining_subscription(self, Float64, 'wheel_left/velocity',
                              lambda m: self.on_wheel('left', m), COMMAND, **commands)
        draining_subscription(self, Float64, 'wheel_right/velocity',
                              lambda m: self.on_wheel('right', m), COMMAND, **commands)
        self._stamped_subs = [draining_subscription(
            self, JointState, 'wheel_cmd', self.on_wheel_cmd, COMMAND, **commands)]
        if stamped:
            cmd_vel = draining_subscription(
                self, TwistStamped, 'cmd_vel', self.on_cmd_vel_stamped, COMMAND, **commands)
            self._stamped_subs.append(cmd_vel)
        else:
            cmd_vel = draining_subscription(self, Twist, 'cmd_vel', self.on_cmd_vel, COMMAND,
                                            **commands)
        self._cmd_vel_types = ForeignTypeWatch(  # a plain Twist teleop is no silent no-op
            self, cmd_vel.topic_name, CMD_VEL_TYPES[stamped],
            f'restart {self.get_name()} with -p cmd_vel_stamped:={str(not stamped).lower()} '
            'to take it (the parameter cmd_vel_stamped, read-only)')
        self.create_service(Empty, '~/reset', self.on_reset)
        self._timer = self.create_timer(1.0 / self._settings.rate, self.publish_state)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        cfg = self._settings.config
        self.get_logger().info(
            f'l={cfg.wheel_separation:g} m r={cfg.wheel_radius:g} m, {self._settings.rate:g} Hz, '
            f'{self.odom_frame} -> {self.base_frame} from {self._settings.initial_pose.tolist()}, '
            f'cmd_timeout {cfg.cmd_timeout:g} s, look_ahead {cfg.look_ahead:g} s, late commands '
            + ('on arrival' if cfg.look_back == 0.0 else
               f're-integrated up to look_back {cfg.look_back:g} s'))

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
                                      self._command_now())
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
            cmd = self._model.command(vl, vr, stamp_ns, self._command_now())
        except CommandError as exc:
            self._warn(f'cmd_vel:{type(exc).__name__}', f'cmd_vel dropped: {exc}')
            return
        self._accepted(cmd, 'cmd_vel')

    def _command_now(self) -> int:
        """Now, for a stamped command; in lockstep just after the last sample (none later sent)."""
        now = self._now_ns()
        if self._holding and self._last is not None:
            return min(now, self._last.stamp_ns + 1)
        return now

    @property
    def _holding(self) -> bool:
        return self._settings.lockstep and self.get_clock().ros_time_is_active

    def _accepted(self, cmd: Command, kind: str) -> None:
        if kind != 'wheel' and (self._newest_cmd_ns is None or cmd.stamp_ns > self._newest_cmd_ns):
            self._newest_cmd_ns = cmd.stamp_ns
        if cmd.late_ns > SECOND_NS / self._settings.rate:
            self._warn(f'{kind}_late', f'{kind} applied on arrival, {cmd.late_ns / SECOND_NS:.6f} '
                       f's after its stamp (more than one tick, {1 / self._settings.rate:g} s)')
        if cmd.limited or self._over_limit.active(kind):
            self._limit_episode(cmd, kind)

    def _limit_episode(self, cmd: Command, kind: str) -> None:
        """One warning per episode of ``kind`` commands above ``max_wheel_speed``."""
        limit = self._settings.config.max_wheel_speed
        if not cmd.limited:
            self._over_limit.clear(kind, f'{kind} within max_wheel_speed ({limit:g} m/s) again')
        elif self._over_limit.active(kind):
            self._over_limit.hit(kind, '')
        else:
            self._over_limit.hit(kind, (
                f'{kind} asks for wheel speeds ({cmd.asked[0]:.4g}, {cmd.asked[1]:.4g}) m/s, '
                f'above max_wheel_speed ({limit:g} m/s): scaled down to ({cmd.v_left:.4g}, '
                f'{cmd.v_right:.4g}) m/s, and so is every {kind} until one is within it'))

    def publish_state(self) -> None:
        """Publish a sample at now, and one at each wheel-speed change since the last.

        On a simulated clock, one at each ``publish_rate`` grid stamp since the last sample (at
        most ``MAX_CATCH_UP``), so the stamps do not depend on the clock's pace.
        """
        now = self._now_ns()
        if self._last is not None and now <= self._last.stamp_ns:
            if now < self._last.stamp_ns:  # the system clock stepped back: rcl reports no jump
                self._continue_after_jump(now)
            return  # a paused or repeated clock: no second sample at one stamp
        if self._last is None and self._model.start_ns == 0 \
                and now > round(self._settings.config.look_ahead * SECOND_NS):
            # created before a first /clock later than look_ahead: start there
            self._model.reset(self._settings.initial_pose, now)
            self._reset_belief(now)
        after = self._model.start_ns - 1 if self._last is None else self._last.stamp_ns
        stamps = [now]
        if self.get_clock().ros_time_is_active:
            period = self._period_ns
            newest = self._newest_cmd_ns
            held = self._holding and newest is not None and newest < now and self._driven()
            self._hold_retry(held)
            if held:
                assert newest is not None
                now = newest  # a later command may be on its way: wait for it
            grid = now - now % period
            if grid <= after and self._last is not None:
                return  # the next grid stamp is not due yet
            first = max(after, 0) // period + 1
            if grid // period - first >= MAX_CATCH_UP:
                self._warn('catch_up', f'the clock advanced {(grid - after) / SECOND_NS:.3f} s '
                           f'at once: publishing the last {MAX_CATCH_UP} samples only')
                first = grid // period - MAX_CATCH_UP + 1
            stamps = [k * period for k in range(first, grid // period + 1)] or [now]
        # a sample at each wheel-speed change: between two samples the motion is one arc
        for stamp in stamps:
            for change in self._model.speed_changes(after, stamp):
                self.publish(self._model.state_at(change))
            self.publish(self._model.state_at(stamp))
            after = stamp
        self._model.forget(after)

    def _hold_retry(self, held: bool) -> None:
        """While held, look again every ``HOLD_RETRY`` s of wall time (a held one never ticks)."""
        if held and self._retry is None:
            self._retry = self.create_timer(HOLD_RETRY, self.publish_state,
                                            clock=Clock(clock_type=ClockType.STEADY_TIME))
        elif not held and self._retry is not None:
            self.destroy_timer(self._retry)
            self._retry = None

    def _driven(self) -> bool:
        """Whether stamped commands (wheel_cmd, cmd_vel) have a publisher now."""
        return any(self.count_publishers(sub.topic_name) > 0 for sub in self._stamped_subs)

    @property
    def _period_ns(self) -> int:
        return round(SECOND_NS / self._settings.rate)

    def _on_time_jump(self, why: str) -> None:
        """The clock jumped back or changed source: go on from the last published state."""
        now = self._now_ns()
        switched = why == SOURCE_CHANGED
        if switched or now < (self._model.start_ns if self._last is None
                              else self._last.stamp_ns):
            self._continue_after_jump(now, why if switched else '')

    def _continue_after_jump(self, now: int, why: str = '') -> None:
        last = self._last if self._last is not None else self._model.state_at(
            self._model.start_ns)
        self._model.continue_from(last, now)
        if self._belief is not None:
            self._belief.continue_at(now)
        self._newest_cmd_ns = None
        why = why or f'time jumped back {(last.stamp_ns - now) / SECOND_NS:.3f} s'
        self._warn('time', f'{why}: going on from the last published pose '
                   f'{last.pose.tolist()} at {now / SECOND_NS:.3f} s, pending commands dropped')
        if now != last.stamp_ns:  # one sample per stamp
            self.publish(self._model.state_at(now))

    def publish(self, state: DriveState) -> None:
        """Publish one state (``DriveOutputs``): the odometry's estimate and the truth."""
        self._last = state
        if self._belief is None:
            estimate = (state.pose, state.v, state.w)
        else:
            estimate = self._belief.sample(state.stamp_ns, state.wheel_speeds)
        self._outputs.publish(state, estimate, self._settings)

    def on_reset(self, request: Empty.Request, response: Empty.Response) -> Empty.Response:
        """Back to ``initial_pose`` with the wheels at rest; pending commands dropped."""
        self._model.reset(self._settings.initial_pose, self._now_ns())
        self._reset_belief(self._model.start_ns)
        self._newest_cmd_ns = None
        self.get_logger().info(f'reset to {self._settings.initial_pose.tolist()}')
        return response

    def _reset_belief(self, stamp_ns: int) -> None:
        if self._belief is not None:
            self._belief.reset(self._settings.initial_pose, stamp_ns)

    def _candidate(self, params: list[Parameter]) -> Settings:
        values = {p.name: self.get_parameter(p.name).value for p in PARAMETERS}
        values.update({p.name: p.value for p in params if p.name in values})
        return Settings(values)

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
            if self._belief is not None:
                self._belief.period_ns = self._period_ns
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / new.rate, self.publish_state)
        self.get_logger().info('parameters set: ' + ', '.join(
            f'{p.name}={p.value}' for p in params))

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds


def main(args: Sequence[str] | None = None) -> int:
    """Entry point: ``diffdrive_sim --ros-args -p wheel_separation:=0.5 ...``."""
    return run(DiffDriveSim, args, spin=lambda node: common.spin_on(node, EXECUTOR))


if __name__ == '__main__':
    raise SystemExit(main())
