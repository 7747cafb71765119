"""The project's QoS profiles, named once, and the QoS matched to a topic's publishers."""

from __future__ import annotations

from collections.abc import Sequence
import copy

from rclpy.duration import Infinite
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

SENSOR = qos_profile_sensor_data
"""Sensor streams (scan, cloud): best effort, keep last 5, as sensor drivers publish."""

STATE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                   history=HistoryPolicy.KEEP_LAST)
"""Odometry and joint states: reliable, keep last 1000 (20 s at 50 Hz, for fast clocks)."""

COMMAND = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     history=HistoryPolicy.KEEP_LAST)
"""Wheel and velocity commands: reliable, deep enough for a burst of stamped commands."""

LATCHED = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     history=HistoryPolicy.KEEP_LAST)
"""Latched state (maps, replayed static topics): transient-local, so late joiners get it."""

MAP = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL, history=HistoryPolicy.KEEP_LAST)
"""Maps (``map``, ``map_metadata``) as map_server offers them: the last one, latched."""

ROBOT_DESCRIPTION = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.TRANSIENT_LOCAL,
                               history=HistoryPolicy.KEEP_LAST)
"""``robot_description`` (the URDF) as robot_state_publisher offers it: the last one, latched."""

TF = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)
"""``/tf``: tf2's QoS but keep last 1000 (depth is no matching rule), for 50 Hz on a 20x clock."""

TF_STATIC = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL,
                       history=HistoryPolicy.KEEP_LAST)
"""``/tf_static`` as tf2's static broadcaster offers it: one latched message per node."""

TF_STATIC_LISTENER = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL,
                                history=HistoryPolicy.KEEP_LAST)
"""``/tf_static`` as tf2's listener subscribes: deep enough for many static broadcasters."""

CLOCK = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)
"""``/clock`` from ``sim_clock``: the newest time; reliable, which any subscription matches."""


def as_discovered(profile: QoSProfile) -> QoSProfile:
    """``profile`` as discovery reports it (for ``qos_check_compatible``): 0 durations infinite."""
    out = copy.copy(profile)
    for name in ('deadline', 'lifespan', 'liveliness_lease_duration'):
        if getattr(getattr(out, name), 'nanoseconds', 0) == 0:
            setattr(out, name, Infinite)
    return out


def subscription_qos(offers: Sequence[QoSProfile], depth: int) -> QoSProfile:
    """A recorder's QoS for ``offers`` (as rosbag2): reliable, transient-local iff every one is."""
    reliable = bool(offers) and all(
        o.reliability == ReliabilityPolicy.RELIABLE for o in offers)
    latched = bool(offers) and all(
        o.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                    else DurabilityPolicy.VOLATILE))
