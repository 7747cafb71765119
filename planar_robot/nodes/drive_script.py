"""drive_script: drive a list of timed wheel-speed actions through stamped ``wheel_cmd``.

Parameters, the target it waits for and the exit statuses: README.md ("drive_script").
``actions_file`` is read by this node (ROS parameters cannot hold a list of rows: it is no
``--params-file``). Each command is sent ``lead_time`` before its stamp, so the run is exact
for any latency below it. Ticks are on the steady clock: on a paused simulated clock the node
still gets ready (t0 = the paused time + ``start_delay``, the same at any pace).
"""

from __future__ import annotations

from collections.abc import Sequence
import math
import re
import time

import numpy as np
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import JointState

from planar_robot import PACKAGE, adapters, graph
from planar_robot._typing import SECOND_NS
from planar_robot.actions import load_actions
from planar_robot.drive_model import command_schedule
from planar_robot.nodes.common import ConfigError, declare, installed_file, require, run, spin_on
from planar_robot.qos import COMMAND

DEFAULT_ACTIONS = 'config/lab_actions.yaml'
TICK = 0.005
"""Seconds between checks of what is due to be sent."""
EXECUTOR = 'events'
"""The EventsExecutor: its only timer is on the steady clock, at a fifth of the other's CPU."""
EXIT_NO_SUBSCRIBER = 1
ANY_TARGET = '*'
"""``target_node`` for "any subscribers": only ``min_subscribers`` counts."""
ODOM = 'odom'
"""The topic, in ``wheel_cmd``'s namespace, that tells the simulator from other subscribers."""
NODE_NAME = re.compile(r'/?([A-Za-z_][A-Za-z0-9_]*/)*[A-Za-z_][A-Za-z0-9_]*')
ACK_TIMEOUT = 5.0
"""Seconds to wait, once all is sent, for the subscribers to acknowledge it."""


class DriveScript(Node):
    """Publishes the actions as stamped wheel commands, then finishes."""

    def __init__(self) -> None:
        super().__init__('drive_script')
        actions_file = declare(self, 'actions_file', installed_file(DEFAULT_ACTIONS),
                               'YAML file with actions: [[v_left m/s, v_right m/s, duration s]]',
                               read_only=True)
        self.radius = declare(self, 'wheel_radius', 0.05,
                              "wheel radius (m); must equal the simulator's", read_only=True,
                              min_value=0.0)
        self.radius_from = declare(self, 'wheel_radius_from', '',
                                   "node whose 'wheel_radius' parameter to use instead ('': "
                                   'use wheel_radius)', read_only=True)
        self.joints = [
            declare(self, 'left_wheel_joint', 'left_wheel_joint', 'left wheel joint name',
                    read_only=True),
            declare(self, 'right_wheel_joint', 'right_wheel_joint', 'right wheel joint name',
                    read_only=True),
        ]
        self.start_delay = declare(self, 'start_delay', 0.5,
                                   'from ready to the first action (s)', read_only=True,
                                   min_value=0.0, max_value=3600.0)
        self.start_at = declare(self, 'start_at', 0.0,
                                'the first action at this time of the node clock (s; 0: '
                                'start_delay after ready)', read_only=True, min_value=0.0)
        self.lead = declare(self, 'lead_time', 0.5,
                            "send each command this long before its stamp (s); below the "
                            "simulator's look_ahead", read_only=True, min_value=0.0,
                            max_value=60.0)
        rate = declare(self, 'stream_rate', 20.0,
                       "commands per second within an action (Hz); above 1 / the simulator's "
                       'cmd_timeout', read_only=True, min_value=0.0, max_value=1000.0)
        self.min_subscribers = declare(self, 'min_subscribers', 1,
                                       'wheel_cmd subscribers to wait for before starting',
                                       read_only=True, min_value=0, max_value=100, integer=True)
        target = declare(self, 'target_node', '',
                         "node to wait for: '' = the simulator (a wheel_cmd subscriber that "
                         "publishes odom beside it), a node name, or '*' (any subscribers)",
                         read_only=True)
        self.ready_timeout = declare(self, 'ready_timeout', 30.0,
                                     'give up waiting for the target node, subscribers and the '
                                     'radius after this many wall seconds',
                                     read_only=True, min_value=0.0)
        require(target in ('', ANY_TARGET) or NODE_NAME.fullmatch(target) is not None,
                'target_node', f"not a node name, '' or '{ANY_TARGET}': {target!r}")
        require(bool(actions_file), 'actions_file',
                f'no default: {PACKAGE} is not installed (run `make setup`); set it')
        require(self.radius > 0.0 and math.isfinite(self.radius), 'wheel_radius',
                f'must be a finite number > 0 m, got {self.radius}')
        require(rate > 0.0, 'stream_rate', f'must be > 0 Hz, got {rate}')
        try:
            self.actions = load_actions(actions_file)
        except ValueError as exc:
            raise ConfigError(f"parameter 'actions_file': {exc}") from None
        self.period_ns = max(1, round(SECOND_NS / rate))
        self.lead_ns = round(self.lead * SECOND_NS)

        self.exit_status: int | None = None
        self._stamps: np.ndarray | None = None
        self._joint_speeds: np.ndarray | None = None
        self._next = 0
        self._wait_started = time.monotonic()
        self._radius_client = None
        self._radius_future = None
        if self.radius_from:
            self._radius_client = self.create_client(
                GetParameters, f'{self.radius_from}/get_parameters')
        self._pub = self.create_publisher(JointState, 'wheel_cmd', COMMAND)
        self._odom_topic = f'{self._pub.topic_name.rpartition("/")[0]}/{ODOM}'
        if target in ('', ANY_TARGET) or target.startswith('/'):
            self.target = target
        else:
            self.target = f'{self.get_namespace().rstrip("/")}/{target}'
        self.target_found: str | None = None
        # steady ticks (the module docstring says why); what is due is judged by the node clock
        self._timer = self.create_timer(TICK, self.tick,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'{actions_file}: {len(self.actions)} actions, '
            f'{float(self.actions[:, 2].sum()):g} s; waiting for {self._target_text()}, '
            f'{self.min_subscribers} {self._pub.topic_name} subscriber(s)'
            + (f' and {self.radius_from} wheel_radius' if self.radius_from else ''))

    def _target_text(self) -> str:
        if self.target == ANY_TARGET:
            return 'any subscriber'
        if self.target:
            return f'{self.target} on {self._pub.topic_name}'
        return (f'the simulator (a {self._pub.topic_name} subscriber that publishes '
                f'{self._odom_topic})')

    def _find_target(self) -> str | None:
        """The node waited for once it is ready (``'*'``: any), else None."""
        matched = self._pub.get_subscription_count()
        if matched < self.min_subscribers:
            return None
        if self.target == ANY_TARGET:
            return ANY_TARGET
        shown = graph.subscriptions_for(self, self._pub.topic_name, self._pub.qos_profile)
        if matched < len(shown):  # some shown are not matched yet: the target may be one
            return None
        names = [name for name in map(graph.node_of, shown) if name is not None]
        if self.target:
            return self.target if self.target in names else None
        odom_nodes = set(map(graph.node_of, self.get_publishers_info_by_topic(self._odom_topic)))
        sims = sorted(name for name in names if name in odom_nodes)
        return sims[0] if sims else None

    def tick(self) -> None:
        """Wait until ready, then send what is due; finish after the last stamp."""
        if self.exit_status is not None:
            return
        if self._stamps is None:
            self._wait()
            return
        now = self.get_clock().now().nanoseconds
        while self._next < len(self._stamps) and self._stamps[self._next] - self.lead_ns <= now:
            assert self._joint_speeds is not None
            self._pub.publish(adapters.joint_state(
                self.joints, np.empty(0), self._joint_speeds[self._next],
                int(self._stamps[self._next])))
            self._next += 1
        sim_time = self.get_clock().ros_time_is_active
        if self._next == len(self._stamps) and (sim_time or now >= self._stamps[-1]):
            # on a simulated clock, once delivered: sim_clock's keep_up_with is released then
            if not self._pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT)):
                self.get_logger().warning(f'not every subscriber acknowledged the commands '
                                          f'within {ACK_TIMEOUT:g} s')
            self.get_logger().info(f'done: {len(self._stamps)} commands, last stamped '
                                   f'{int(self._stamps[-1])} ns')
            self.exit_status = 0

    def _wait(self) -> None:
        if time.monotonic() - self._wait_started > self.ready_timeout:
            shown = sorted(graph.node_of(info) or '(a node not known yet)' for info in
                           self.get_subscriptions_info_by_topic(self._pub.topic_name))
            self.get_logger().error(
                f'gave up after {self.ready_timeout:g} s waiting for {self._target_text()}: '
                f'{self._pub.get_subscription_count()} wheel_cmd subscriber(s) of '
                f'{self.min_subscribers} matched, subscribed: {", ".join(shown) or "none"}'
                + (f'; {self.radius_from} wheel_radius not read' if self._radius_client
                   else ''))
            self.exit_status = EXIT_NO_SUBSCRIBER
            return
        if self._radius_client is not None and not self._read_radius():
            return
        self.target_found = self._find_target()
        if self.target_found is None:
            return
        now = self.get_clock().now().nanoseconds
        t0 = now + round(self.start_delay * SECOND_NS)
        if self.start_at:
            start_ns = round(self.start_at * SECOND_NS)
            if now + self.lead_ns <= start_ns:
                t0 = start_ns
            else:
                self.get_logger().warning(
                    f'start_at {self.start_at!r} s is less than lead_time ahead of now '
                    f'({now / SECOND_NS:.3f} s) when ready: starting start_delay from now '
                    'instead, out of step with drivers given the same start_at')
        self._stamps, speeds = command_schedule(self.actions, t0, self.period_ns)
        self._joint_speeds = speeds / self.radius
        self.get_logger().info(
            f'ready: {self._ready_text()}; t0_ns={t0} wheel_radius={self.radius!r} '
            f'lead_time={self.lead:g} s '
            f'stream period {self.period_ns / SECOND_NS:g} s: {len(self._stamps)} commands')

    def _ready_text(self) -> str:
        count = self._pub.get_subscription_count()
        if self.target_found == ANY_TARGET:
            return f'{count} {self._pub.topic_name} subscriber(s)'
        what = '' if self.target else f' and publishes {self._odom_topic}'
        return (f'{self.target_found} subscribes to {self._pub.topic_name}{what} '
                f'({count} subscriber(s) matched)')

    def _read_radius(self) -> bool:
        """Ask ``wheel_radius_from`` for its radius; True once known."""
        assert self._radius_client is not None
        if self._radius_future is None:
            if self._radius_client.service_is_ready():
                self._radius_future = self._radius_client.call_async(
                    GetParameters.Request(names=['wheel_radius']))
            return False
        if not self._radius_future.done():
            return False
        values = self._radius_future.result().values
        if len(values) != 1 or values[0].type != ParameterType.PARAMETER_DOUBLE \
                or not values[0].double_value > 0.0:
            self.get_logger().error(f'{self.radius_from} has no positive double '
                                    f"'wheel_radius' parameter: {values}")
            self.exit_status = EXIT_NO_SUBSCRIBER
            return False
        self.radius = values[0].double_value
        self.get_logger().info(f'wheel_radius {self.radius!r} m from {self.radius_from}')
        self._radius_client = None
        return True


def main(args: Sequence[str] | None = None) -> int:
    """Entry point: ``drive_script --ros-args -p actions_file:=...``."""
    return run(DriveScript, args,
               spin=lambda node: spin_on(node, EXECUTOR, done=lambda: node.exit_status))


if __name__ == '__main__':
    raise SystemExit(main())
