"""diffdrive_sim's warnings over real DDS: speed limit once per episode, foreign cmd_vel types."""

from __future__ import annotations

import time
from typing import Any

from geometry_msgs.msg import Twist, TwistStamped
import pytest
import rclpy
from rclpy.context import Context
from rclpy.duration import Duration

from planar_robot.nodes.common import THROTTLE
from planar_robot.nodes.foreign_types import PERIOD
from planar_robot.qos import COMMAND
from planar_robot.testing.fixtures import start_sim, wait_for

STARTUP = 15.0
"""Seconds allowed for processes to start and discover each other."""
START = (0.0, 0.0, 0.0)
LIMIT = 'above max_wheel_speed'


def stamped(v: float, w: float) -> TwistStamped:
    msg = TwistStamped()  # zero stamp: applied now
    msg.twist.linear.x, msg.twist.angular.z = v, w
    return msg


def stream(node: Any, spin: Any, pub: Any, msg: Any, seconds: float, rate: float = 20.0) -> int:
    """Publish ``msg`` at ``rate`` Hz for ``seconds`` of wall time (spinning); how many sent."""
    sent = 0
    start = time.monotonic()
    while time.monotonic() - start < seconds:
        pub.publish(msg)
        sent += 1
        due = start + sent / rate
        wait_for(lambda due=due: time.monotonic() >= due, 5.0, period=0.005, spin=spin)
    assert pub.wait_for_all_acked(Duration(seconds=STARTUP))
    return sent


def test_speed_limit_warns_once_per_episode_with_the_speeds_asked_for(
        spawn: Any, node: Any, spin: Any) -> None:
    proc, odoms = start_sim(spawn, node, spin, START, 'cmd_timeout:=0.0',
                            'max_wheel_speed:=0.5', timeout=STARTUP)
    cmd_vel = node.create_publisher(TwistStamped, 'cmd_vel', COMMAND)
    wait_for(lambda: cmd_vel.get_subscription_count() > 0, STARTUP, spin=spin)
    # v = 1 m/s, w = 2 rad/s, l = 0.5 m: wheels (0.5, 1.5) m/s asked, (1/6, 0.5) applied.
    # Longer than the throttle period: a throttled warning would come again.
    over = stream(node, spin, cmd_vel, stamped(1.0, 2.0), THROTTLE + 0.5)
    cmd_vel.publish(stamped(0.2, 0.0))  # within the limit: the episode ends
    wait_for(lambda: 'within max_wheel_speed' in proc.output, STARTUP, spin=spin)
    assert proc.output.count(LIMIT) == 1
    assert ('cmd_vel asks for wheel speeds (0.5, 1.5) m/s, above max_wheel_speed (0.5 m/s): '
            'scaled down to (0.1667, 0.5) m/s') in proc.output
    assert f'cmd_vel within max_wheel_speed (0.5 m/s) again ({over} in the episode)' \
        in proc.output
    # A new episode gets its own warning.
    cmd_vel.publish(stamped(-2.0, 0.0))
    wait_for(lambda: proc.output.count(LIMIT) == 2, STARTUP, spin=spin)
    assert 'asks for wheel speeds (-2, -2) m/s' in proc.output
    assert odoms  # the sim kept publishing throughout


@pytest.mark.parametrize(('stamped', 'foreign'), [(True, Twist), (False, TwistStamped)])
def test_a_cmd_vel_publisher_of_the_other_type_gets_one_warning_naming_it(
        spawn: Any, node: Any, spin: Any, domain_id: int, stamped: bool,
        foreign: type) -> None:
    proc, _ = start_sim(spawn, node, spin, START, f'cmd_vel_stamped:={str(stamped).lower()}',
                        timeout=STARTUP)
    # The foreign publisher is a node of its own in a participant of its own (one participant
    # cannot have a topic with two types), as teleop_twist_keyboard would be.
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    teleop = rclpy.create_node('teleop', namespace='/pilot', context=context)
    try:
        pub = teleop.create_publisher(foreign, '/cmd_vel', COMMAND)
        pub.publish(foreign())
        expected = ('/pilot/teleop publishes geometry_msgs/msg/'
                    f'{foreign.__name__} on /cmd_vel, which this node takes as '
                    f'geometry_msgs/msg/{"TwistStamped" if stamped else "Twist"}')
        wait_for(lambda: expected in proc.output, STARTUP, spin=spin)
        assert f'-p cmd_vel_stamped:={str(not stamped).lower()}' in proc.output
        assert pub.get_subscription_count() == 0  # DDS matched nothing: the reason to warn
        # A publisher of the expected type is no foreigner; the warning is not repeated.
        fine = node.create_publisher(TwistStamped if stamped else Twist, '/cmd_vel', COMMAND)
        wait_for(lambda: fine.get_subscription_count() == 1, STARTUP, spin=spin)
        deadline = time.monotonic() + 2.5 * PERIOD  # two more looks at the graph
        wait_for(lambda: time.monotonic() >= deadline, 5.0, spin=spin)
        assert proc.output.count(' publishes ') == 1
    finally:
        teleop.destroy_node()
        context.try_shutdown()
