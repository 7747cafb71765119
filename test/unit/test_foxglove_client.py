"""The spec client against a scripted server: a refused subscription to an advertised channel."""

from __future__ import annotations

from collections.abc import Iterator
import json
import struct
import threading
from typing import Any

from foxglove_client import RESUBSCRIBE, FoxgloveClient
import pytest
from websockets.sync.server import ServerConnection, serve

from planar_robot.live import SUBPROTOCOL

CHANNEL = {'id': 8, 'topic': '/tf', 'encoding': 'cdr', 'schemaName': 'tf2_msgs/msg/TFMessage',
           'schema': 'geometry_msgs/TransformStamped[] transforms', 'schemaEncoding': 'ros2msg'}


def scripted(refusals: int, subscribes: list[dict[str, Any]]) -> Any:
    """A server handler: advertises ``CHANNEL`` and refuses its first ``refusals`` subscribes.

    Then it sends one Message Data frame per subscription (log time 42, payload b'ok').
    """

    def handler(ws: ServerConnection) -> None:
        ws.send(json.dumps({'op': 'serverInfo', 'name': 'scripted', 'capabilities': []}))
        ws.send(json.dumps({'op': 'advertise', 'channels': [CHANNEL]}))
        for frame in ws:
            msg = json.loads(frame)
            if msg['op'] != 'subscribe':
                continue
            subscribes.append(msg)
            if len(subscribes) <= refusals:
                ws.send(json.dumps({'op': 'status', 'level': 2,
                                    'message': f'Unknown channel ID: {CHANNEL["id"]}'}))
                continue
            for sub in msg['subscriptions']:
                ws.send(struct.pack('<BIQ', 1, sub['id'], 42) + b'ok')
    return handler


@pytest.fixture
def run_server() -> Iterator[Any]:
    servers = []

    def start(refusals: int, subscribes: list[dict[str, Any]]) -> str:
        server = serve(scripted(refusals, subscribes), '127.0.0.1', 0,
                       subprotocols=[SUBPROTOCOL])
        threading.Thread(target=server.serve_forever, daemon=True).start()
        servers.append(server)
        return f'ws://127.0.0.1:{server.socket.getsockname()[1]}'

    yield start
    for server in servers:
        server.shutdown()


def test_a_subscription_refused_as_unknown_is_sent_again(run_server: Any) -> None:
    subscribes: list[dict[str, Any]] = []
    with FoxgloveClient(run_server(1, subscribes)) as client:
        sid, = client.subscribe(client.channel('/tf', 5.0)['id'])
        got = client.wait(lambda: client.received('/tf'), 5.0)
    assert [(m.subscription, m.log_time, m.data) for m in got] == [(sid, 42, b'ok')]
    assert [s['subscriptions'] for s in subscribes] == [[{'id': sid, 'channelId': 8}]] * 2
    assert client.resubscribed == {8: 1}


def test_the_client_gives_up_after_resubscribe_tries(run_server: Any) -> None:
    subscribes: list[dict[str, Any]] = []
    with FoxgloveClient(run_server(RESUBSCRIBE + 5, subscribes)) as client:
        client.subscribe(client.channel('/tf', 5.0)['id'])
        client.wait(lambda: len(client.statuses) == RESUBSCRIBE + 1, 5.0)
        with pytest.raises(TimeoutError, match='condition not met'):
            client.wait(lambda: client.received('/tf'), 0.5)
    assert len(subscribes) == RESUBSCRIBE + 1
    assert client.resubscribed == {8: RESUBSCRIBE}
