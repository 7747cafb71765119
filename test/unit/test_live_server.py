"""LiveServer without ROS: the SDK's server on loopback, a client written from the spec."""

from __future__ import annotations

from collections.abc import Iterator
import os
from pathlib import Path
import socket
import threading
import time

from foxglove_client import FoxgloveClient, decode_with_schema
import numpy as np
from numpy.testing import assert_allclose
import pytest
from rosbags.typesys import Stores, get_typestore
from websockets.exceptions import InvalidStatus

from planar_robot.live import (
    MAX_KEEP,
    SUBPROTOCOL,
    ClientPublishRefused,
    LatchedStore,
    LiveServer,
    LiveServerError,
    ServerOptions,
    url,
)
from planar_robot.live_nodelay import listening_sockets
from planar_robot.msgtypes import message_definition
from planar_robot.testing.fixtures import wait_for

STORE = get_typestore(Stores.ROS2_JAZZY)
ODOM = 'nav_msgs/msg/Odometry'
TWIST = 'geometry_msgs/msg/Twist'
T0 = 1_700_000_000_000_000_000


def odom(x: float, y: float) -> bytes:
    t = STORE.types
    v3, zeros = t['geometry_msgs/msg/Vector3'], np.zeros(36)
    pose = t['geometry_msgs/msg/Pose'](t['geometry_msgs/msg/Point'](x, y, 0.0),
                                       t['geometry_msgs/msg/Quaternion'](0.0, 0.0, 0.0, 1.0))
    msg = t[ODOM](
        header=t['std_msgs/msg/Header'](t['builtin_interfaces/msg/Time'](1, 2), 'odom'),
        child_frame_id='base_link',
        pose=t['geometry_msgs/msg/PoseWithCovariance'](pose, zeros),
        twist=t['geometry_msgs/msg/TwistWithCovariance'](
            t[TWIST](v3(0.0, 0.0, 0.0), v3(0.0, 0.0, 0.0)), zeros))
    return bytes(STORE.serialize_cdr(msg, ODOM))


def twist(vx: float, wz: float) -> bytes:
    v3 = STORE.types['geometry_msgs/msg/Vector3']
    return bytes(STORE.serialize_cdr(STORE.types[TWIST](v3(vx, 0.0, 0.0), v3(0.0, 0.0, wz)),
                                     TWIST))


class FakeRos:
    """A RosSide recording what the server asks of ROS."""

    def __init__(self) -> None:
        self.open: dict[str, str] = {}
        self.sent: list[tuple[str, bytes]] = []
        self.closed: list[str] = []
        self.changed = threading.Event()

    def resolve(self, topic: str) -> str:
        if ' ' in topic:
            raise ValueError('a topic name has no spaces')
        return topic if topic.startswith('/') else '/' + topic

    def open_publisher(self, topic: str, msgtype: str) -> None:
        if msgtype == 'not_a/msg/Type':
            raise ClientPublishRefused(f'type {msgtype!r} cannot be imported')
        self.open[topic] = msgtype

    def publish(self, topic: str, data: bytes) -> None:
        self.sent.append((topic, data))

    def close_publisher(self, topic: str) -> None:
        self.closed.append(topic)
        del self.open[topic]


def clients_publishing(live: LiveServer) -> list[str]:
    """Topics clients publish on now, as the server records them."""
    with live._client_lock:
        return sorted({c.topic for c in live._client_channels.values()})


@pytest.fixture
def server() -> Iterator[LiveServer]:
    live = LiveServer(ServerOptions(port=0))
    yield live
    live.close()


@pytest.fixture
def ros() -> FakeRos:
    return FakeRos()


@pytest.fixture
def publishing(ros: FakeRos) -> Iterator[LiveServer]:
    live = LiveServer(ServerOptions(port=0, client_topics=frozenset({'/cmd_vel'})), ros=ros)
    yield live
    live.close()


def test_url_brackets_ipv6() -> None:
    assert url('127.0.0.1', 8765) == 'ws://127.0.0.1:8765'
    assert url('::1', 9000) == 'ws://[::1]:9000'


def test_channels_carry_the_ros2msg_schema_and_the_bytes_untouched(server: LiveServer) -> None:
    server.add_topic('/odom', ODOM, message_definition(ODOM))
    data = odom(5.0, -7.0)
    with FoxgloveClient(server.url) as client:
        info = client.wait(lambda: client.server_info)
        assert info['supportedEncodings'] == ['cdr']
        assert info['capabilities'] == []
        channel = client.channel('/odom')
        assert (channel['encoding'], channel['schemaEncoding'], channel['schemaName']) == (
            'cdr', 'ros2msg', ODOM)
        assert 'MSG: geometry_msgs/PoseWithCovariance' in channel['schema']
        client.subscribe(channel['id'])
        wait_for(lambda: server.forward('/odom', data, T0 + 1) or client.received('/odom'))
        got = client.received('/odom')[0]
        assert got.data == data
        assert got.log_time == T0 + 1
        msg = decode_with_schema(channel, got.data)  # the advertised text alone decodes it
        assert_allclose([msg.pose.pose.position.x, msg.pose.pose.position.y], [5.0, -7.0],
                        rtol=0, atol=0)
        assert msg.header.frame_id == 'odom'


def test_a_late_subscriber_gets_the_newest_kept_messages_of_a_latched_topic(
        server: LiveServer) -> None:
    server.add_topic('/map_like', ODOM, message_definition(ODOM), latched_keep=2)
    server.add_topic('/stream', ODOM, message_definition(ODOM))
    for k in range(3):
        server.forward('/map_like', odom(float(k), 0.0), T0 + k)
    server.forward('/stream', odom(9.0, 9.0), T0)
    with FoxgloveClient(server.url) as client:
        client.subscribe(client.channel('/map_like')['id'], client.channel('/stream')['id'])
        got = client.wait(lambda: len(client.received('/map_like')) == 2 and
                          client.received('/map_like'))
        assert [m.log_time for m in got] == [T0 + 1, T0 + 2]
        assert [m.data for m in got] == [odom(1.0, 0.0), odom(2.0, 0.0)]
        # A volatile topic keeps nothing: the next live message is the first one seen.
        server.forward('/stream', odom(3.0, 3.0), T0 + 5)
        stream = client.wait(lambda: client.received('/stream'))
        assert [m.data for m in stream] == [odom(3.0, 3.0)]


def test_the_replay_also_reaches_clients_subscribed_before(server: LiveServer) -> None:
    """The SDK's Python Client has no sink id: a replay goes to every subscriber (documented)."""
    server.add_topic('/static', ODOM, message_definition(ODOM), latched_keep=1)
    server.forward('/static', odom(1.0, 2.0), T0)
    with FoxgloveClient(server.url) as first:
        first.subscribe(first.channel('/static')['id'])
        first.wait(lambda: len(first.received('/static')) == 1)
        with FoxgloveClient(server.url) as second:
            second.subscribe(second.channel('/static')['id'])
            second.wait(lambda: len(second.received('/static')) == 1)
            first.wait(lambda: len(first.received('/static')) == 2)
        assert {m.data for m in first.received('/static')} == {odom(1.0, 2.0)}


def test_only_the_sdk_subprotocol_is_accepted(server: LiveServer) -> None:
    with pytest.raises(InvalidStatus, match='HTTP 400'):
        FoxgloveClient(server.url, subprotocols=('foxglove.websocket.v1',))
    with FoxgloveClient(server.url, subprotocols=('foxglove.websocket.v1', SUBPROTOCOL)) as c:
        assert c.ws.subprotocol == SUBPROTOCOL


def test_a_port_in_use_is_named() -> None:
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(LiveServerError, match=f'port {port} is in use'):
            LiveServer(ServerOptions(port=port))


def test_without_client_publish_the_sdk_refuses_an_advertise(server: LiveServer) -> None:
    with FoxgloveClient(server.url) as client:
        client.advertise('/cmd_vel', TWIST)
        status = client.wait(lambda: client.statuses)
        assert 'clientPublish' in status[0]['message']


def test_a_client_publishes_on_an_allowed_topic(publishing: LiveServer, ros: FakeRos) -> None:
    with FoxgloveClient(publishing.url) as client:
        assert client.wait(lambda: client.server_info)['capabilities'] == [
            'clientPublish', 'services']
        cid = client.advertise('cmd_vel', TWIST)
        client.wait(lambda: clients_publishing(publishing) == ['/cmd_vel'])
        assert ros.open == {'/cmd_vel': TWIST}
        client.publish(cid, twist(0.5, -0.25))
        client.wait(lambda: ros.sent)
        assert ros.sent == [('/cmd_vel', twist(0.5, -0.25))]
        client.unadvertise(cid)
        client.wait(lambda: ros.closed)
        assert ros.closed == ['/cmd_vel']


def test_a_client_disconnecting_closes_its_publisher(publishing: LiveServer,
                                                      ros: FakeRos) -> None:
    with FoxgloveClient(publishing.url) as client:
        client.advertise('/cmd_vel', TWIST)
        client.wait(lambda: ros.open)
    wait_for(lambda: ros.closed)
    assert ros.closed == ['/cmd_vel']


@pytest.mark.parametrize(('topic', 'schema', 'encoding', 'reason'), [
    ('/odom', ODOM, 'cdr', "/odom is not in client_topics ['/cmd_vel']"),
    ('cmd vel', TWIST, 'cdr', 'not a valid topic name'),
    ('/cmd_vel', TWIST, 'json', "encoding 'json'"),
    ('/cmd_vel', 'not_a/msg/Type', 'cdr', 'cannot be imported'),
])
def test_a_refused_advertise_is_named_and_its_messages_dropped(
        publishing: LiveServer, ros: FakeRos, topic: str, schema: str, encoding: str,
        reason: str) -> None:
    with FoxgloveClient(publishing.url) as client:
        cid = client.advertise(topic, schema, encoding)
        status = client.wait(lambda: client.statuses)[0]
        assert status['level'] == 1  # warning
        assert f'publishing on {topic!r}' in status['message']
        assert reason in status['message']
        client.publish(cid, twist(1.0, 0.0))
        ok = client.advertise('/cmd_vel', TWIST)  # the connection still works
        client.publish(ok, twist(2.0, 0.0))
        client.wait(lambda: ros.sent)
    assert ros.sent == [('/cmd_vel', twist(2.0, 0.0))]


def test_two_clients_must_agree_on_a_topic_type(publishing: LiveServer, ros: FakeRos) -> None:
    with FoxgloveClient(publishing.url) as a, FoxgloveClient(publishing.url) as b:
        a.advertise('/cmd_vel', TWIST)
        a.wait(lambda: ros.open)
        b.advertise('/cmd_vel', 'geometry_msgs/msg/TwistStamped')
        status = b.wait(lambda: b.statuses)[0]
        assert f'a client publishes /cmd_vel as {TWIST}' in status['message']
    deadline = time.monotonic() + 5.0  # the server sees the disconnections on its own thread
    while ros.open and time.monotonic() < deadline:
        time.sleep(0.01)
    assert ros.open == {}  # both gone: closed once, when the last left
    assert ros.closed == ['/cmd_vel']


def test_latched_store_keeps_the_newest_and_resizes() -> None:
    store = LatchedStore()
    store.track('/t', 2)
    with store.lock:
        for k in range(3):
            store.keep('/t', bytes([k]), k)
        assert store.messages('/t') == [(b'\x01', 1), (b'\x02', 2)]
    store.track('/t', 1)
    with store.lock:
        assert store.messages('/t') == [(b'\x02', 2)]
    store.track('/t', 0)  # at least one is kept
    with store.lock:
        store.keep('/t', b'x', 3)
        assert store.messages('/t') == [(b'x', 3)]
    store.track('/t', 10_000)  # at most MAX_KEEP
    with store.lock:
        for k in range(MAX_KEEP + 5):
            store.keep('/t', b'y', k)
        assert [t for _, t in store.messages('/t')] == list(range(5, MAX_KEEP + 5))
    assert store.tracks('/t')
    assert not store.tracks('/other')
    assert store.messages('/other') == []


def accepted_socket_nodelay(client_address: tuple[str, int]) -> int | None:
    """TCP_NODELAY of this process's socket connected to ``client_address`` (the server side)."""
    for entry in Path('/proc/self/fd').iterdir():
        try:
            dup = socket.socket(fileno=os.dup(int(entry.name)))
        except OSError:
            continue
        with dup:
            try:
                if dup.type == socket.SOCK_STREAM and dup.getpeername() == client_address:
                    return dup.getsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY)
            except OSError:
                continue
    return None


def test_connections_have_nagle_off(server: LiveServer) -> None:
    """Else a small message waits for the client's delayed ACK (~40 ms) behind the last one."""
    assert server.nodelay
    with FoxgloveClient(server.url) as client:
        client.wait(lambda: client.server_info)
        assert accepted_socket_nodelay(client.ws.socket.getsockname()) == 1
    plain = LiveServer(ServerOptions(port=0))  # the check can fail: a listener left alone
    try:
        for listener in listening_sockets(plain.port):
            listener.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 0)
        with FoxgloveClient(plain.url) as client:
            client.wait(lambda: client.server_info)
            assert accepted_socket_nodelay(client.ws.socket.getsockname()) == 0
    finally:
        plain.close()


def test_the_sdk_does_not_answer_a_client_close(server: LiveServer) -> None:
    """foxglove-sdk 0.30.3 (upstream, not ours): a client's Close frame gets no Close back.

    RFC 6455 5.5.1 asks for one; the SDK's poller (``connected_client/poller.rs``) breaks out
    of its read loop on Close and drops the connection, so a browser sees code 1006. When
    this fails, the SDK answers: delete the note in the README's Foxglove section. No upstream
    issue found for it (github.com/foxglove/foxglove-sdk/issues).
    """
    import base64
    import struct

    with socket.create_connection(('127.0.0.1', server.port), timeout=10.0) as sock:
        key = base64.b64encode(os.urandom(16)).decode()
        sock.sendall((f'GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n'
                      f'Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n'
                      f'Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: {SUBPROTOCOL}'
                      '\r\n\r\n').encode())
        data = b''
        while b'\r\n\r\n' not in data:  # the handshake's answer, then the Close
            data += sock.recv(65536)
        assert data.startswith(b'HTTP/1.1 101 '), data
        mask, code = os.urandom(4), struct.pack('!H', 1000)
        sock.sendall(bytes([0x88, 0x80 | len(code)]) + mask
                     + bytes(b ^ mask[i % 4] for i, b in enumerate(code)))
        while chunk := sock.recv(65536):  # the server closes the TCP connection
            data += chunk
    frames, body = [], data.split(b'\r\n\r\n', 1)[1]
    while body:
        opcode, size, start = body[0] & 0x0F, body[1] & 0x7F, 2
        if size == 126:
            size, start = struct.unpack('!H', body[2:4])[0], 4
        elif size == 127:
            size, start = struct.unpack('!Q', body[2:10])[0], 10
        frames.append(opcode)
        body = body[start + size:]
    assert frames and 0x8 not in frames  # text frames (serverInfo...), no Close
