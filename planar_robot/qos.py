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

STATE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                   history=HistoryPolicy.KEEP_LAST)
"""Odometry and joint states: reliable, keep last 1000 (20 s at 50 Hz: on a clock 50x
faster than real time, 0.4 s of wall time for a slow reader to catch up without a loss)."""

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
arcs between the ones left are not the robot's: a map went from precision 1.0 to 0.61)."""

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
