"""rclpy QoS <-> rosbag2 offered-QoS dicts, and the QoS a player replays a recorded topic with."""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from planar_robot.bag import qos_yaml
from planar_robot.qos import LATCHED

REPLAY_DEPTH = LATCHED.depth
"""Depth of a player's publishers: a latched topic keeps this many messages for late joiners."""


def _ns(value: Duration | object) -> int:
    return int(getattr(value, 'nanoseconds', 0))


def offered_qos(profile: QoSProfile) -> qos_yaml.QosDict:
    """A publisher's offered profile (from ``get_publishers_info_by_topic``) as a rosbag2 dict."""
    return qos_yaml.profile(
        history=profile.history.name, depth=profile.depth,
        reliability=profile.reliability.name, durability=profile.durability.name,
        deadline_ns=_ns(profile.deadline), lifespan_ns=_ns(profile.lifespan),
        liveliness=profile.liveliness.name, lease_ns=_ns(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions)


def replay_qos(offered: list[qos_yaml.QosDict]) -> QoSProfile:
    """A player's QoS: transient-local iff every recorded publisher was, best effort if one was."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=REPLAY_DEPTH,
        reliability=(ReliabilityPolicy.RELIABLE if qos_yaml.is_reliable(offered)
                     else ReliabilityPolicy.BEST_EFFORT),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if qos_yaml.is_latched(offered)
                    else DurabilityPolicy.VOLATILE),
        liveliness=LivelinessPolicy.AUTOMATIC)
