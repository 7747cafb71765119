"""The project's QoS profiles, named once."""

from __future__ import annotations

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

SENSOR = qos_profile_sensor_data
"""Sensor streams (scan, cloud): best effort, keep last 5, as sensor drivers publish."""

STATE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                   history=HistoryPolicy.KEEP_LAST)
"""Odometry, joint states and the dynamic frame links: reliable, keep last 50."""

COMMAND = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     history=HistoryPolicy.KEEP_LAST)
"""Wheel and velocity commands: reliable, deep enough for a burst of stamped commands."""

LATCHED = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     history=HistoryPolicy.KEEP_LAST)
"""Static frame links (frames_static, /tf_static): transient-local, so late joiners get them."""
