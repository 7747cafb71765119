"""``subscriptions.draining_subscription``: one executor cycle takes a queued backlog, in order."""

from __future__ import annotations

from typing import Any

from rclpy.duration import Duration
from std_msgs.msg import Float64

from planar_robot.qos import COMMAND
from planar_robot.subscriptions import draining_subscription
from planar_robot.testing.fixtures import wait_for

LIMIT = 5
SENT = 8


def test_one_callback_takes_up_to_limit_queued_behind_it(node: Any, spin: Any) -> None:
    got: list[tuple[int, float]] = []  # (callback invocation of the executor, value)
    calls = [0]

    def on_value(msg: Float64) -> None:
        got.append((calls[0], msg.data))

    sub = draining_subscription(node, Float64, 'backlog', on_value, COMMAND, limit=LIMIT)
    pub = node.create_publisher(Float64, 'backlog', COMMAND)
    wait_for(lambda: pub.get_subscription_count() == 1, 10.0)
    for i in range(SENT):
        pub.publish(Float64(data=float(i)))
    assert pub.wait_for_all_acked(Duration(seconds=5))  # all queued before the first cycle

    def one_cycle() -> None:
        calls[0] += 1
        spin(0.5)

    wait_for(lambda: bool(got), 10.0, spin=lambda _: one_cycle())
    # the executor's one message and the LIMIT queued behind it, all in that first cycle
    first = got[0][0]
    assert got == [(first, float(i)) for i in range(LIMIT + 1)]
    wait_for(lambda: len(got) == SENT, 10.0, spin=lambda _: one_cycle())
    assert [v for _, v in got] == [float(i) for i in range(SENT)]
    assert got[-1][0] > first  # the rest in a later cycle: LIMIT bounds one callback
    node.destroy_subscription(sub)
