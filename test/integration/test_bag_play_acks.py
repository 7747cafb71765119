"""bag_play's last wait: a reliable subscriber that never acknowledges is named, with its topic."""

from __future__ import annotations

import os
from pathlib import Path
import signal
from typing import Any

from rclpy.serialization import serialize_message
from std_msgs.msg import Float64

from planar_robot.bag.player import Player, PlayOptions, ack_warning
from planar_robot.bag.reader import BagReader
from planar_robot.bag.ros_qos import offered_qos
from planar_robot.bag.writer import BagWriter
from planar_robot.graph import node_of
from planar_robot.qos import COMMAND, STATE
from planar_robot.testing.fixtures import collect, wait_for

STARTUP = 20.0
"""Seconds allowed for a process to start and be matched (discovery alone ~2.5 s)."""
T0 = 1_700_000_000 * 10**9
STALLED = '/wheel_left/velocity'
"""diffdrive_sim's reliable (COMMAND) subscription: its process is stopped while playing."""
LIVE = '/value'
"""The test node's reliable subscription: acknowledged all along."""


def two_topic_bag(path: Path, n: int = 20) -> None:
    """``n`` Float64 on each of ``STALLED`` and ``LIVE``, 1 ms apart."""
    with BagWriter(path) as bag:
        bag.add_topic(STALLED, 'std_msgs/msg/Float64', [offered_qos(COMMAND)])
        bag.add_topic(LIVE, 'std_msgs/msg/Float64', [offered_qos(STATE)])
        for i in range(n):
            for topic in (STALLED, LIVE):
                bag.write(topic, T0 + i * 1_000_000, serialize_message(Float64(data=0.0)))


def test_the_unacknowledged_topic_and_its_subscriber_are_named(
        node: Any, spawn: Any, tmp_path: Path) -> None:
    two_topic_bag(tmp_path / 'bag')
    sim = spawn('diffdrive_sim')
    collect(node, Float64, LIVE, STATE)  # acknowledged by DDS, spun or not
    warnings: list[str] = []
    with BagReader(tmp_path / 'bag') as bag:
        player = Player(node, bag, PlayOptions(), log=lambda m: None, warn=warnings.append)
        try:
            report = player.wait_for_matches(STARTUP, every_topic=True)
            assert report.ready, report
            wait_for(lambda: [node_of(i) for i in node.get_subscriptions_info_by_topic(STALLED)]
                     == ['/diffdrive_sim'], STARTUP)  # discovery has named it
            os.kill(sim.popen.pid, signal.SIGSTOP)  # matched, then it stops answering
            try:
                stats = player.play()
                late = player.wait_for_acks(timeout=1.0)
            finally:
                os.kill(sim.popen.pid, signal.SIGCONT)
        finally:
            player.close()
    assert stats.per_topic == {STALLED: 20, LIVE: 20} and warnings == []
    assert late == {STALLED: ['/diffdrive_sim']}
    assert ack_warning(late, 1.0) == (
        'some reliable subscribers did not acknowledge every message within 1 s: '
        '/wheel_left/velocity (reliable subscribers: /diffdrive_sim)')
