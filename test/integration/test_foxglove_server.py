"""foxglove_server over real DDS, watched by a client of the Foxglove WebSocket protocol.

The client (``test/foxglove_client.py``, written from the protocol spec) connects
after the nodes started, as a student opening Foxglove would, and decodes what it gets with
the advertised ``ros2msg`` schema alone.
"""

from __future__ import annotations

import math
from pathlib import Path
import re
import signal
import socket
import time
from typing import Any

from foxglove_client import (
    FoxgloveClient,
    Received,
    decode_with_schema,
    start_server,
)
from geometry_msgs.msg import Twist
import numpy as np
from numpy.testing import assert_allclose
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from planar_robot import adapters
from planar_robot.graph import TopicFilter
from planar_robot.msgtypes import TF_TYPE, message_definition
from planar_robot.qos import LATCHED, SENSOR, TF_STATIC_LISTENER
from planar_robot.room import load_room
from planar_robot.scan import load_scan
from planar_robot.testing.fixtures import wait_for

ROOT = Path(__file__).resolve().parents[2]
STARTUP = 15.0
"""Seconds allowed for processes to start and discover each other (discovery: up to 2.5 s)."""
LAB_ROBOT = (5.0, -7.0, -math.pi / 4)
LAB_MOUNT = (0.2, 0.0, math.pi)
ROUNDING = 0.005
"""m: the scan file's two decimals put each range within 5 mm of the true one."""
POINT_TOL = 1e-5
"""m: float32 cloud coordinates at ~13 m are good to ~1e-6 m."""
EXACT = 1e-12
"""Pose values the nodes compute in closed form from parameters (float64)."""

# The frame links' topics and type, named once (the ROS standard ones).
FRAMES = '/tf'
FRAMES_STATIC = '/tf_static'
FRAME_TYPE = 'tf2_msgs/msg/TFMessage'


def links(channel: dict[str, Any], data: bytes) -> list[tuple[str, str, float, float, float]]:
    """``(parent, child, x, y, yaw)`` of each link in a frame-link message."""
    msg = decode_with_schema(channel, data)
    stamped = msg.transforms if channel['schemaName'] == TF_TYPE else [msg]
    out = []
    for t in stamped:
        q, p = t.transform.rotation, t.transform.translation
        out.append((t.header.frame_id, t.child_frame_id, p.x, p.y, 2.0 * math.atan2(q.z, q.w)))
    return out


def yaw_diff(a: float, b: float) -> float:
    return math.remainder(a - b, 2.0 * math.pi)


def first(client: FoxgloveClient, topic: str, after_ns: int = 0) -> Received:
    """The first message on ``topic`` received after ``after_ns`` (waits for it)."""
    return client.wait(lambda: next((m for m in client.received(topic)
                                     if m.received_ns > after_ns), None), STARTUP)


def test_a_late_client_sees_the_lab_scene(spawn: Any, node: Any, spin: Any) -> None:
    """Odometry at the lab pose, the links, the mount (latched, sent before), scan, cloud."""
    mount_seen = []
    node.create_subscription(TFMessage, FRAMES_STATIC, mount_seen.append, TF_STATIC_LISTENER)
    spawn('diffdrive_sim', '--ros-args', '-p', f'initial_pose:={list(LAB_ROBOT)}')
    spawn('scan_replayer')
    spawn('scan_to_world')
    _, url = start_server(spawn)
    wait_for(lambda: mount_seen, STARTUP, spin=spin)  # the mount was published (once)
    with FoxgloveClient(url) as witness:  # once it has the mount, so has the server
        witness.subscribe(witness.channel(FRAMES_STATIC, STARTUP)['id'])
        first(witness, FRAMES_STATIC)
    topics = ['/odom', FRAMES, FRAMES_STATIC, '/scan', '/cloud']
    with FoxgloveClient(url) as client:
        connected_ns = time.time_ns()
        channels = {t: client.channel(t, STARTUP) for t in topics}
        for topic, channel in channels.items():
            assert (channel['encoding'], channel['schemaEncoding']) == ('cdr', 'ros2msg')
            assert channel['schema'].startswith(
                message_definition(channel['schemaName']).split('\n', 1)[0]), topic
        assert channels['/odom']['schemaName'] == 'nav_msgs/msg/Odometry'
        assert channels['/cloud']['schemaName'] == 'sensor_msgs/msg/PointCloud2'
        assert channels[FRAMES_STATIC]['schemaName'] == FRAME_TYPE
        client.subscribe(*[c['id'] for c in channels.values()])

        odom_frame = first(client, '/odom')
        odom = decode_with_schema(channels['/odom'], odom_frame.data)
        assert (odom.header.frame_id, odom.child_frame_id) == ('odom', 'base_link')
        # logged when the server got it: after the sim stamped it (wall clock), before the
        # client had it
        assert adapters.stamp_to_ns(odom.header.stamp) <= odom_frame.log_time \
            <= odom_frame.received_ns
        q = odom.pose.pose.orientation
        assert_allclose([odom.pose.pose.position.x, odom.pose.pose.position.y],
                        LAB_ROBOT[:2], rtol=0, atol=EXACT)
        assert abs(yaw_diff(2.0 * math.atan2(q.z, q.w), LAB_ROBOT[2])) <= EXACT

        (parent, child, *robot), *wheels = links(channels[FRAMES], first(client, FRAMES).data)
        assert [w[:2] for w in wheels] == [('base_link', 'left_wheel'),
                                           ('base_link', 'right_wheel')]
        assert (parent, child) == ('odom', 'base_link')
        assert_allclose(robot[:2], LAB_ROBOT[:2], rtol=0, atol=EXACT)
        assert abs(yaw_diff(robot[2], LAB_ROBOT[2])) <= EXACT

        mount = first(client, FRAMES_STATIC)
        assert mount.log_time < connected_ns  # received by the server before: a replay
        (parent, child, *pose), = links(channels[FRAMES_STATIC], mount.data)
        assert (parent, child) == ('base_link', 'laser')
        assert_allclose(pose[:2], LAB_MOUNT[:2], rtol=0, atol=EXACT)
        assert abs(yaw_diff(pose[2], LAB_MOUNT[2])) <= EXACT

        ranges = load_scan(ROOT / 'data' / 'laserscan.dat')[0]
        scan = decode_with_schema(channels['/scan'], first(client, '/scan').data)
        assert scan.header.frame_id == 'laser'
        assert_allclose(scan.ranges, ranges.astype(np.float32), rtol=0, atol=0)
        assert_allclose([scan.angle_min, scan.angle_max], [-math.pi / 2, math.pi / 2],
                        rtol=0, atol=1e-6)  # float32 fields

        data = first(client, '/cloud').data
        cloud = decode_with_schema(channels['/cloud'], data)
        assert cloud.header.frame_id == 'odom'
        assert cloud.width * cloud.height == 361
        # rclpy's own deserializer reads the same bytes as the sender's PointCloud2.
        points = adapters.point_cloud_array(deserialize_message(data, PointCloud2))
        xy = np.stack([points['x'], points['y']], axis=-1).astype(np.float64)
        room = load_room(ROOT / 'data' / 'room.yaml')
        assert np.max(room.distance(xy)) <= ROUNDING + POINT_TOL
        laser2odom = robot_pose_matrix(LAB_ROBOT) @ robot_pose_matrix(LAB_MOUNT)
        assert_allclose(xy[180], (laser2odom @ [ranges[180], 0.0, 1.0])[:2],
                        rtol=0, atol=POINT_TOL)  # the middle beam: straight ahead of the laser


def robot_pose_matrix(pose: tuple[float, float, float]) -> np.ndarray:
    x, y, th = pose
    return np.array([[math.cos(th), -math.sin(th), x], [math.sin(th), math.cos(th), y],
                     [0.0, 0.0, 1.0]])


def test_bytes_reach_the_client_as_dds_delivered_them(spawn: Any, node: Any,
                                                       spin: Any) -> None:
    """The server forwards the CDR as it came: the same bytes a raw ROS subscriber gets."""
    raw: list[bytes] = []
    node.create_subscription(PointCloud2, '/cloud', lambda msg: raw.append(msg), SENSOR,
                             raw=True)
    spawn('diffdrive_sim', '--ros-args', '-p', f'initial_pose:={list(LAB_ROBOT)}')
    spawn('scan_replayer')
    spawn('scan_to_world')
    proc, url = start_server(spawn, 'topics:=^/cloud$')
    with FoxgloveClient(url) as client:
        channel = client.channel('/cloud', STARTUP)
        client.subscribe(channel['id'])

        def seen_by_both() -> list[tuple[bytes, bytes]]:
            # Stamps differ per scan: pair the client's clouds with the ROS subscriber's.
            by_stamp = {bytes(r[4:12]): r for r in raw}
            return [(m.data, by_stamp[bytes(m.data[4:12])]) for m in client.received('/cloud')
                    if bytes(m.data[4:12]) in by_stamp]

        pairs = wait_for(lambda: len(seen_by_both()) >= 3 and seen_by_both(), STARTUP,
                         spin=spin)
        for forwarded, direct in pairs:
            assert forwarded == direct
        assert {c['topic'] for c in client.channels.values()} == {'/cloud'}


def test_latched_messages_of_each_publisher_reach_a_late_client(spawn: Any, node: Any,
                                                                spin: Any) -> None:
    """Two transient-local publishers, each publishing once before the client connects."""
    pubs = [node.create_publisher(String, 'latched_words', LATCHED) for _ in range(2)]
    for k, pub in enumerate(pubs):
        pub.publish(String(data=f'word {k}'))
    proc, url = start_server(spawn, 'topics:=^/latched_words$')
    wait_for(lambda: all(p.get_subscription_count() == 1 for p in pubs), STARTUP, spin=spin)
    with FoxgloveClient(url) as client:
        channel = client.channel('/latched_words', STARTUP)
        client.subscribe(channel['id'])
        got = client.wait(lambda: len(client.received('/latched_words')) == 2 and
                          client.received('/latched_words'), STARTUP)
        assert sorted(decode_with_schema(channel, m.data).data for m in got) == [
            'word 0', 'word 1']
    assert 'serving /latched_words [std_msgs/msg/String] (transient local)' in proc.output


def test_topics_and_exclude_select_the_channels(spawn: Any, node: Any, spin: Any) -> None:
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    # Created before the wanted one: the server's discovery sees them first (in order).
    node.create_publisher(String, 'a_skip', qos)
    node.create_publisher(String, 'b', qos)
    wanted = node.create_publisher(String, 'a_ok', qos)
    _, url = start_server(spawn, 'topics:=^/a', 'exclude:=skip$')
    with FoxgloveClient(url) as client:
        channel = client.channel('/a_ok', STARTUP)
        client.subscribe(channel['id'])

        def delivered() -> bool:
            wanted.publish(String(data='x'))
            spin(0.05)
            return bool(client.received('/a_ok'))

        # A message forwarded means the discovery pass that advertised /a_ok has ended.
        wait_for(delivered, STARTUP)
        assert {c['topic'] for c in client.channels.values()} == {'/a_ok'}


@pytest.mark.parametrize(('name', 'wanted'), [
    ('/odom', True), ('/_hidden', False), ('/a/_b', False), ('/excluded_scan', False)])
def test_topic_filter_defaults_to_every_visible_topic(name: str, wanted: bool) -> None:
    assert TopicFilter(exclude=re.compile('excluded')).wanted(name) == wanted


def test_topic_filter_regex_names_and_exclude() -> None:
    f = TopicFilter(names=frozenset({'/odom'}), regex=re.compile('^/_h'),
                    exclude=re.compile('skip'))
    assert [f.wanted(n) for n in ('/odom', '/_hidden', '/scan', '/_h_skip')] == [
        True, True, False, False]


def test_qos_follows_the_publishers(spawn: Any, node: Any, spin: Any) -> None:
    """A best-effort publisher joins a reliable one: the server resubscribes best effort."""
    reliable = node.create_publisher(String, 'words', QoSProfile(
        depth=10, reliability=ReliabilityPolicy.RELIABLE))
    proc, url = start_server(spawn, 'topics:=^/words$')
    wait_for(lambda: reliable.get_subscription_count() == 1, STARTUP, spin=spin)
    best_effort = node.create_publisher(String, 'words', QoSProfile(
        depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    wait_for(lambda: 'now subscribed best_effort / volatile' in proc.output, STARTUP)
    with FoxgloveClient(url) as client:
        channel = client.channel('/words', STARTUP)
        client.subscribe(channel['id'])

        def delivered() -> bool:
            best_effort.publish(String(data='from best effort'))
            spin(0.05)
            return any(decode_with_schema(channel, m.data).data == 'from best effort'
                       for m in client.received('/words'))

        wait_for(delivered, STARTUP)


def test_a_client_drives_cmd_vel_and_only_cmd_vel(spawn: Any, node: Any, spin: Any) -> None:
    commands: list[Twist] = []
    node.create_subscription(Twist, 'cmd_vel', commands.append, 10)
    proc, url = start_server(spawn, 'client_publish:=true', "client_topics:=['cmd_vel']")
    with FoxgloveClient(url) as client:
        assert client.wait(lambda: client.server_info)['capabilities'] == [
            'clientPublish', 'services', 'parameters', 'parametersSubscribe', 'connectionGraph',
            'assets']
        refused = client.advertise('/odom', 'nav_msgs/msg/Odometry')
        cid = client.advertise('cmd_vel', 'geometry_msgs/msg/Twist')
        msg = Twist()
        msg.linear.x, msg.angular.z = 0.4, -0.3
        data = serialize_message(msg)

        def arrived() -> bool:
            client.publish(refused, data)
            client.publish(cid, data)
            spin(0.05)
            return bool(commands)

        wait_for(arrived, STARTUP)
        assert (commands[0].linear.x, commands[0].angular.z) == (0.4, -0.3)
        warning = client.wait(lambda: client.statuses)[0]['message']
        assert "'/odom'" in warning and 'client_topics' in warning
    assert re.search(r"\[WARN\].*refused client \d+ publishing on '/odom': /odom is not in "
                     r"client_topics \['/cmd_vel'\]", proc.output), proc.output
    assert 'publishes /cmd_vel [geometry_msgs/msg/Twist]' in proc.output


@pytest.mark.parametrize('second', [None, 'at once', 'once closing'])
def test_ctrl_c_exits_0_without_a_traceback(spawn: Any, second: str | None) -> None:
    """Ctrl-C; or twice: back to back, or again once the server closed the connections."""
    proc, url = start_server(spawn)
    with FoxgloveClient(url) as client:
        client.wait(lambda: client.server_info)
        proc.popen.send_signal(signal.SIGINT)
        if second == 'at once':
            proc.popen.send_signal(signal.SIGINT)
        client.wait(lambda: client.closed, 10.0)  # the server closed the connection
        if second == 'once closing' and proc.exited() is None:
            proc.popen.send_signal(signal.SIGINT)
        assert proc.wait(10.0) == 0, proc.output
    assert 'Traceback' not in proc.output
    assert 'Failed to publish log message' not in proc.output, proc.output


def test_sigterm_exits_0(spawn: Any) -> None:
    proc, _ = start_server(spawn)
    assert proc.stop(signal.SIGTERM) == 0, proc.output
    assert 'Traceback' not in proc.output


def test_a_port_in_use_is_one_line_and_exit_2(spawn: Any) -> None:
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        proc = spawn('foxglove_server', '--ros-args', '-p', f'port:={port}')
        assert proc.wait(STARTUP) == 2
    assert proc.output.strip().splitlines() == [
        f'error: cannot listen on 127.0.0.1:{port}: port {port} is in use (another '
        'foxglove_server or foxglove_bridge?); choose another with -p port:=N']


@pytest.mark.parametrize(('param', 'message'), [
    ('topics:=(', "parameter 'topics': not a regex"),
    ('address:=my-laptop', "parameter 'address': 'my-laptop' is not an IP address"),
    ('port:=70000', "parameter 'port'"),
    ('discovery_period:=0.0', "parameter 'discovery_period'"),
])
def test_bad_parameters_are_named_exit_2(spawn: Any, param: str, message: str) -> None:
    proc = spawn('foxglove_server', '--ros-args', '-p', param)
    assert proc.wait(STARTUP) == 2
    assert message in proc.output
    assert 'Traceback' not in proc.output


def test_an_address_not_of_this_computer_is_named(spawn: Any) -> None:
    proc = spawn('foxglove_server', '--ros-args', '-p', 'address:=192.0.2.1')  # TEST-NET-1
    assert proc.wait(STARTUP) == 2
    assert '192.0.2.1 is not an address of this computer' in proc.output


def test_transient_local_subscription_is_matched(spawn: Any, node: Any, spin: Any) -> None:
    """A latched-only publisher is matched transient local (else it would not be replayed)."""
    pub = node.create_publisher(String, 'only_latched', QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    proc, _ = start_server(spawn, 'topics:=^/only_latched$')
    wait_for(lambda: pub.get_subscription_count() == 1, STARTUP, spin=spin)
    infos = wait_for(lambda: [i for i in node.get_subscriptions_info_by_topic('/only_latched')
                              if i.node_name == 'foxglove_server'], STARTUP)
    assert infos[0].qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert infos[0].qos_profile.reliability == ReliabilityPolicy.RELIABLE
