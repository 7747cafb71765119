"""Clock jumps a node acts on: its clock going back or changing source, as tf2_ros watches them.

rcl reports a ROS-time jump or a change of source to the clock's jump callbacks, not a system
clock stepping back (a node that must see that compares its stamps itself).
"""

from __future__ import annotations

from collections.abc import Callable

from rclpy.clock import ClockChange, JumpHandle, JumpThreshold, TimeJump
from rclpy.duration import Duration
from rclpy.node import Node

from planar_robot._typing import SECOND_NS

SOURCE_CHANGED = 'the clock changed source'


def describe(jump: TimeJump) -> str:
    """``SOURCE_CHANGED`` or ``'time jumped back 1.250 s'``."""
    if jump.clock_change in (ClockChange.ROS_TIME_ACTIVATED, ClockChange.ROS_TIME_DEACTIVATED):
        return SOURCE_CHANGED
    return f'time jumped back {-jump.delta.nanoseconds / SECOND_NS:.3f} s'


def on_jump_back(node: Node, callback: Callable[[str], None]) -> JumpHandle:
    """``callback(describe(jump))`` after any jump back or change of source; keep the handle."""
    def post(jump: TimeJump) -> None:
        callback(describe(jump))

    return node.get_clock().create_jump_callback(
        JumpThreshold(min_forward=None, min_backward=Duration(nanoseconds=-1),
                      on_clock_change=True), post_callback=post)
