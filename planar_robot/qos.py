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
"""Odometry and joint states: reliable, keep last 1000 (20 s at 50 Hz: on a clock many times
faster than real time, a slow reader still catches up without a loss)."""

COMMAND = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     history=HistoryPolicy.KEEP_LAST)
"""Wheel and velocity commands: reliable, deep enough for a burst of stamped commands."""

LATCHED = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     history=HistoryPolicy.KEEP_LAST)
"""Latched state (maps, replayed static topics): transient-local, so late joiners get it."""

MAP = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL, history=HistoryPolicy.KEEP_LAST)
"""Maps (``map``, ``map_metadata``) as map_server offers them: reliable, transient-local, the
last one only, so a late RViz or Foxglove gets the current map."""

ROBOT_DESCRIPTION = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.TRANSIENT_LOCAL,
                               history=HistoryPolicy.KEEP_LAST)
"""``robot_description`` (the URDF) as robot_state_publisher offers it: reliable,
transient-local, the last one only, so RViz or Foxglove connecting at any time gets it."""

TF = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)
"""``/tf``: tf2's dynamic broadcaster and listener QoS (reliable, volatile) but keep last 1000
instead of 100 (depth is no matching rule: tf2's nodes interoperate): on a clock 20x faster a
50 Hz robot sends 1000 links a second, and a listener 0.1 s behind would lose samples (the
arcs between the ones left are not the robot's: the survey's map loses its precision)."""

TF_STATIC = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL,
                       history=HistoryPolicy.KEEP_LAST)
"""``/tf_static`` as tf2's static broadcaster offers it: one message holding all of a node's
static links, transient-local so a late joiner gets it."""

TF_STATIC_LISTENER = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL,
                                history=HistoryPolicy.KEEP_LAST)
"""``/tf_static`` as tf2's listener subscribes: deep enough for many static broadcasters."""

CLOCK = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)
"""``/clock`` from ``sim_clock``: the newest time only; reliable, which rclpy's best-effort
``use_sim_time`` subscription and a reliable one (a recorder) both match."""


def as_discovered(profile: QoSProfile) -> QoSProfile:
    """``profile`` as discovery reports it: unspecified (0) durations are infinite.

    A local profile keeps deadline, lifespan and liveliness lease at 0 ("the default"), which
    DDS applies as infinite and the graph reports as ``Infinite``; comparing the two with
    ``qos_check_compatible`` needs one spelling.
    """
    out = copy.copy(profile)
    for name in ('deadline', 'lifespan', 'liveliness_lease_duration'):
        if getattr(getattr(out, name), 'nanoseconds', 0) == 0:
            setattr(out, name, Infinite)
    return out


def subscription_qos(offers: Sequence[QoSProfile], depth: int) -> QoSProfile:
    """The QoS a recorder subscribes with to match ``offers``, as rosbag2 adapts it.

    Reliable iff every publisher is reliable, transient-local iff every one is (so latched
    topics such as frames_static are received), keep-last ``depth``.
    """
    reliable = bool(offers) and all(
        o.reliability == ReliabilityPolicy.RELIABLE for o in offers)
    latched = bool(offers) and all(
        o.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                    else DurabilityPolicy.VOLATILE))
