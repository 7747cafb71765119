"""A client of the Foxglove WebSocket protocol, written from its published spec (tests, bench).

The spec: foxglove/ws-protocol ``docs/spec.md`` (little-endian binary frames, opcodes below).
A reader thread stamps each frame as it arrives (``time.time_ns``), so latency figures do not
depend on when the test looks.

A subscription refused as "Unknown channel ID: N" for an advertised channel is sent again (at
most ``RESUBSCRIBE`` times): the Foxglove SDK advertises a channel to a client before adding it
to that client's table (foxglove-sdk ``connected_client.rs``, ``advertise_channels``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
import json
import re
import struct
import threading
import time
from typing import Any, TypeVar

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

from planar_robot.live import SUBPROTOCOL

MESSAGE_DATA = 0x01
TIME = 0x02
SERVICE_CALL_RESPONSE = 0x03
SERVICE_CALL_REQUEST = 0x02  # a client's opcode (the server's 0x02 is TIME)
_DATA_HEADER = struct.Struct('<BIQ')
_CLIENT_DATA_HEADER = struct.Struct('<BI')
_TIME = struct.Struct('<BQ')
_SERVICE_HEADER = struct.Struct('<BIII')
POLL = 0.01
"""s between two checks of a ``wait`` predicate when no frame comes."""
RESUBSCRIBE = 3
_UNKNOWN_CHANNEL = re.compile(r'Unknown channel ID: (\d+)')
T = TypeVar('T')


@dataclass(frozen=True)
class Received:
    """One Message Data frame."""

    topic: str
    subscription: int
    log_time: int
    """ns, as the server logged it."""
    data: bytes
    received_ns: int


class FoxgloveClient:
    """Connects to ``url`` offering ``subprotocols``; records what the server sends."""

    def __init__(self, url: str, subprotocols: tuple[str, ...] = (SUBPROTOCOL,),
                 timeout: float = 10.0) -> None:
        self.ws: ClientConnection = connect(url, subprotocols=list(subprotocols),
                                            open_timeout=timeout, max_size=None, legacy=True)
        self.server_info: dict[str, Any] | None = None
        self.channels: dict[int, dict[str, Any]] = {}
        self.statuses: list[dict[str, Any]] = []
        self.messages: list[Received] = []
        self._topics: dict[int, str] = {}
        self._channel_of: dict[int, int] = {}
        """Subscription id -> channel id, for the subscriptions sent."""
        self.resubscribed: dict[int, int] = {}
        """Channel id -> times its subscription was sent again."""
        self.services: dict[int, dict[str, Any]] = {}
        self.parameter_values: dict[str, list[dict[str, Any]]] = {}
        """``parameterValues`` answers by request id (``''``: updates of followed ones)."""
        self.service_responses: dict[int, tuple[str, bytes] | str] = {}
        """Call id -> ``(encoding, payload)``, or the failure's message."""
        self.graph_updates: list[dict[str, Any]] = []
        self.times: list[int] = []
        """Server times received, ns."""
        self._next_subscription = 1
        self._next_client_channel = 1
        self._next_call = 1
        self._changed = threading.Condition()
        self.closed = False
        self._reader = threading.Thread(target=self._read, name='foxglove-client', daemon=True)
        self._reader.start()

    # -- reading -----------------------------------------------------------------------------
    def _read(self) -> None:
        try:
            for frame in self.ws:
                received_ns = time.time_ns()
                with self._changed:
                    if isinstance(frame, bytes):
                        self._on_binary(frame, received_ns)
                    else:
                        self._on_json(json.loads(frame))
                    self._changed.notify_all()
        except ConnectionClosed:
            pass
        finally:
            with self._changed:
                self.closed = True
                self._changed.notify_all()

    def _on_binary(self, frame: bytes, received_ns: int) -> None:
        if frame[0] == MESSAGE_DATA:
            _, sub, log_time = _DATA_HEADER.unpack_from(frame)
            self.messages.append(Received(self._topics.get(sub, ''), sub, log_time,
                                          frame[_DATA_HEADER.size:], received_ns))
        elif frame[0] == TIME:
            self.times.append(_TIME.unpack_from(frame)[1])
        elif frame[0] == SERVICE_CALL_RESPONSE:
            _, _sid, call, n = _SERVICE_HEADER.unpack_from(frame)
            start = _SERVICE_HEADER.size
            self.service_responses[call] = (frame[start:start + n].decode(),
                                            frame[start + n:])

    def _on_json(self, msg: dict[str, Any]) -> None:
        op = msg.get('op')
        if op == 'serverInfo':
            self.server_info = msg
        elif op == 'advertise':
            for channel in msg['channels']:
                self.channels[channel['id']] = channel
        elif op == 'unadvertise':
            for cid in msg['channelIds']:
                self.channels.pop(cid, None)
        elif op == 'advertiseServices':
            for service in msg['services']:
                self.services[service['id']] = service
        elif op == 'unadvertiseServices':
            for sid in msg['serviceIds']:
                self.services.pop(sid, None)
        elif op == 'parameterValues':
            self.parameter_values.setdefault(msg.get('id') or '', []).extend(msg['parameters'])
        elif op == 'serviceCallFailure':
            self.service_responses[msg['callId']] = msg['message']
        elif op == 'connectionGraphUpdate':
            self.graph_updates.append(msg)
        elif op == 'status':
            self.statuses.append(msg)
            refused = _UNKNOWN_CHANNEL.fullmatch(msg.get('message', ''))
            if refused:
                self._subscribe_again(int(refused.group(1)))

    def _subscribe_again(self, cid: int) -> None:
        """Send the subscriptions of advertised channel ``cid`` again (SDK race, bounded)."""
        again = self.resubscribed.get(cid, 0)
        subs = [{'id': sid, 'channelId': cid}
                for sid, channel in self._channel_of.items() if channel == cid]
        if cid not in self.channels or not subs or again >= RESUBSCRIBE:
            return
        self.resubscribed[cid] = again + 1
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))

    def wait(self, predicate: Callable[[], T], timeout: float = 10.0) -> T:
        """Wait until ``predicate()`` is truthy (under the lock, at each frame and ``POLL``)."""
        deadline = time.monotonic() + timeout
        with self._changed:
            while True:
                value = predicate()
                if value:
                    return value
                left = deadline - time.monotonic()
                if left <= 0 or self.closed:
                    why = 'the connection closed' if self.closed else f'{timeout} s passed'
                    raise TimeoutError(f'condition not met: {why}')
                self._changed.wait(min(left, POLL))

    def channel(self, topic: str, timeout: float = 10.0) -> dict[str, Any]:
        """The channel advertised for ``topic`` (waits for it)."""
        return self.wait(lambda: next((c for c in self.channels.values()
                                       if c['topic'] == topic), None), timeout)

    def received(self, topic: str) -> list[Received]:
        with self._changed:
            return [m for m in self.messages if m.topic == topic]

    # -- sending -----------------------------------------------------------------------------
    def subscribe(self, *channel_ids: int) -> list[int]:
        """Subscribe to channels; their subscription ids."""
        subs = []
        with self._changed:
            for cid in channel_ids:
                sid = self._next_subscription
                self._next_subscription += 1
                self._topics[sid] = self.channels[cid]['topic']
                self._channel_of[sid] = cid
                subs.append({'id': sid, 'channelId': cid})
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))
        return [s['id'] for s in subs]

    def advertise(self, topic: str, schema_name: str, encoding: str = 'cdr') -> int:
        """Advertise a client channel (clientPublish); its id."""
        cid = self._next_client_channel
        self._next_client_channel += 1
        self.ws.send(json.dumps({'op': 'advertise', 'channels': [
            {'id': cid, 'topic': topic, 'encoding': encoding, 'schemaName': schema_name}]}))
        return cid

    def unadvertise(self, *channel_ids: int) -> None:
        self.ws.send(json.dumps({'op': 'unadvertise', 'channelIds': list(channel_ids)}))

    def publish(self, channel_id: int, data: bytes) -> None:
        self.ws.send(_CLIENT_DATA_HEADER.pack(MESSAGE_DATA, channel_id) + data)

    def get_parameters(self, *names: str, timeout: float = 10.0) -> list[dict[str, Any]]:
        """The server's ``parameterValues`` for ``names`` (all parameters if none)."""
        return self._parameters({'op': 'getParameters', 'parameterNames': list(names)},
                                timeout)

    def set_parameters(self, parameters: list[dict[str, Any]],
                       timeout: float = 10.0) -> list[dict[str, Any]]:
        """Set ``parameters`` (``name``, ``value``, ``type``); the values the server returns."""
        return self._parameters({'op': 'setParameters', 'parameters': parameters}, timeout)

    def _parameters(self, request: dict[str, Any], timeout: float) -> list[dict[str, Any]]:
        with self._changed:
            rid = f'r{self._next_call}'
            self._next_call += 1
        self.ws.send(json.dumps({**request, 'id': rid}))
        self.wait(lambda: rid in self.parameter_values, timeout)  # an empty answer is one too
        return self.parameter_values[rid]

    def follow_parameters(self, *names: str) -> None:
        """Subscribe to updates of ``names`` (in ``parameter_values['']``)."""
        self.ws.send(json.dumps({'op': 'subscribeParameterUpdates',
                                 'parameterNames': list(names)}))

    def service(self, name: str, timeout: float = 10.0) -> dict[str, Any]:
        """The advertised service ``name`` (waits for it)."""
        return self.wait(lambda: next((s for s in self.services.values()
                                       if s['name'] == name), None), timeout)

    def call_service(self, name: str, payload: bytes, encoding: str = 'cdr',
                     timeout: float = 10.0) -> tuple[str, bytes] | str:
        """Call service ``name``: ``(encoding, response)``, or the failure's message."""
        sid = self.service(name, timeout)['id']
        with self._changed:
            call = self._next_call
            self._next_call += 1
        self.ws.send(_SERVICE_HEADER.pack(SERVICE_CALL_REQUEST, sid, call, len(encoding))
                     + encoding.encode() + payload)
        return self.wait(lambda: self.service_responses.get(call), timeout)

    def follow_graph(self) -> None:
        """Subscribe to connection graph updates (in ``graph_updates``)."""
        self.ws.send(json.dumps({'op': 'subscribeConnectionGraph'}))

    def close(self) -> None:
        self.ws.close()
        self._reader.join(timeout=5.0)

    def __enter__(self) -> FoxgloveClient:
        """The client; closed at the end of the block."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Close the connection."""
        self.close()


@lru_cache(maxsize=64)
def _schema_store(schema_name: str, schema: str) -> Typestore:
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(schema, schema_name))
    return store


def decode_with_schema(channel: dict[str, Any], data: bytes) -> Any:
    """Decode CDR ``data`` with only the schema ``channel`` advertised (as a viewer does)."""
    if channel['schemaEncoding'] != 'ros2msg' or channel['encoding'] != 'cdr':
        raise ValueError(f'not a ros2msg/cdr channel: {channel}')
    store = _schema_store(channel['schemaName'], channel['schema'])
    return store.deserialize_cdr(data, channel['schemaName'])


def start_server(spawn: Callable[..., Any], *params: str,
                 timeout: float = 15.0) -> tuple[Any, str]:
    """``foxglove_server`` on a free port via ``spawn``, once it listens; the process, its URL."""
    from planar_robot.nodes.foxglove_server import READY_PATTERN, server_args
    from planar_robot.testing.fixtures import wait_for

    proc = spawn('foxglove_server', *server_args(0, '127.0.0.1', *params))

    def ready() -> str | None:
        if proc.exited() is not None:
            raise AssertionError(f'foxglove_server exited {proc.exited()}:\n{proc.tail()}')
        found = READY_PATTERN.search(proc.output)
        return found.group(1) if found else None

    return proc, wait_for(ready, timeout)

