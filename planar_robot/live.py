"""A Foxglove WebSocket server for live topics: raw CDR in, one ``ros2msg`` channel per topic.

No rclpy here: the ``foxglove_server`` node feeds ``LiveServer.forward`` with the CDR it takes
off DDS and implements ``RosSide``. Built on foxglove-sdk, whose server speaks the
``foxglove.sdk.v1`` subprotocol. Two limits of the Python APIs shape the late joiners' replay:
rclpy 7.1 names no publisher of a message (``LatchedStore``), and foxglove-sdk 0.30's
``Client`` carries no sink id (``LiveServer.on_subscribe``).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import logging
import threading
from typing import Any, Protocol

import foxglove
from foxglove.websocket import (
    AssetHandler,
    Capability,
    ChannelView,
    Client,
    ClientChannel,
    ConnectionGraph,
    Parameter,
    Service,
    StatusLevel,
)

from planar_robot.live_nodelay import set_listener_nodelay
from planar_robot.msgtypes import MESSAGE_ENCODING, SCHEMA_ENCODING

SUBPROTOCOL = 'foxglove.sdk.v1'
"""The subprotocol the SDK's server accepts (``foxglove.websocket.v1`` is refused)."""
MAX_KEEP = 100
"""Most messages kept per transient-local topic for late joiners."""
SERVER_NAME = 'planar_robot foxglove_server'


class LiveServerError(RuntimeError):
    """The server could not start (port in use, address not on this computer)."""


class ClientPublishRefused(ValueError):
    """A client's advertised channel is not published on the ROS side; the text says why."""


def url(address: str, port: int) -> str:
    """The WebSocket URL to open in Foxglove (``ws://127.0.0.1:8765``)."""
    host = f'[{address}]' if ':' in address else address
    return f'ws://{host}:{port}'


class LatchedStore:
    """The newest messages of each transient-local topic, for clients that subscribe late.

    rclpy 7.1 names no publisher of a message, so a topic keeps its newest ``keep`` messages,
    ``keep`` = its publishers. ``lock`` also orders a replay against live messages.
    """

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self._kept: dict[str, deque[tuple[bytes, int]]] = {}

    def track(self, topic: str, keep: int) -> None:
        """Keep the newest ``keep`` (1..MAX_KEEP) messages of ``topic`` from now on."""
        keep = max(1, min(MAX_KEEP, keep))
        with self.lock:
            old = self._kept.get(topic)
            if old is None or old.maxlen != keep:
                self._kept[topic] = deque(old or (), maxlen=keep)

    def tracks(self, topic: str) -> bool:
        """True iff ``topic`` is kept for late joiners."""
        return topic in self._kept

    def keep(self, topic: str, data: bytes, log_time: int) -> None:
        """Remember one message; call with ``lock`` held."""
        self._kept[topic].append((data, log_time))

    def messages(self, topic: str) -> list[tuple[bytes, int]]:
        """The kept ``(cdr, log_time_ns)`` of ``topic``, oldest first; call with ``lock`` held."""
        return list(self._kept.get(topic, ()))


class Log(Protocol):
    """A logger with ``info`` and ``warning`` (rclpy's node logger, ``logging.Logger``)."""

    def info(self, message: str) -> Any:
        """Log at INFO."""

    def warning(self, message: str) -> Any:
        """Log at WARNING."""


class RosSide(Protocol):
    """What the server needs from the ROS graph to let clients publish."""

    def resolve(self, topic: str) -> str:
        """The full name of a client's topic (relative ones in the node's namespace)."""

    def open_publisher(self, topic: str, msgtype: str) -> None:
        """Be ready to publish ``msgtype`` CDR on ``topic``; raise ``ClientPublishRefused``."""

    def publish(self, topic: str, data: bytes) -> None:
        """Publish one CDR message on ``topic``."""

    def close_publisher(self, topic: str) -> None:
        """No client publishes on ``topic`` any more."""


class RosParameters(Protocol):
    """What the server needs from the ROS graph to let clients get and set parameters."""

    subscribed: set[str]
    """The parameter names clients follow (``/parameter_events`` updates are sent for them)."""

    def get(self, names: list[str]) -> list[Parameter]:
        """The values of ``names`` (``/node.param``); every node's parameters if empty."""

    def set(self, parameters: list[Parameter]) -> tuple[list[Parameter], list[str]]:
        """Set ``parameters``; the values after the set and each refusal's text."""


@dataclass
class _ClientTopic:
    topic: str
    msgtype: str
    messages: int = 0


@dataclass
class ServerOptions:
    """How the server listens and what clients may do."""

    address: str = '127.0.0.1'
    port: int = 8765
    """0: a free port, chosen by the system (``LiveServer.port``)."""
    client_topics: frozenset[str] | None = None
    """Full topic names a client may publish on; None: client publishing is off."""
    graph: bool = False
    """Parameters and the connection graph (``LiveServer.parameters``, ``publish_graph``)."""
    time: bool = False
    """The server sends the ROS time (``broadcast_time``)."""
    assets: AssetHandler | None = None
    """Fetches a client's asset URI (bytes, or None: not found)."""

    @property
    def writable(self) -> bool:
        """Clients may change the graph: publish, set parameters, call services."""
        return self.client_topics is not None

    def capabilities(self) -> list[Capability]:
        """The capabilities the server advertises."""
        return ([Capability.ClientPublish, Capability.Services] if self.writable else []) + (
            [Capability.Parameters, Capability.ConnectionGraph] if self.graph else []) + (
            [Capability.Time] if self.time else [])


class LiveServer:
    """The SDK's WebSocket server with one channel per ROS topic; its ``ServerListener`` too.

    ``forward`` runs on the ROS executor's thread, the listener methods on the SDK's threads.
    """

    def __init__(self, options: ServerOptions, ros: RosSide | None = None,
                 log: Log | None = None) -> None:
        self.options = options
        self.ros = ros
        self.log: Log = log or logging.getLogger(__name__)
        self.latched = LatchedStore()
        self._context = foxglove.Context()
        self._channels: dict[str, foxglove.Channel] = {}
        self._topic_of_channel: dict[int, str] = {}
        self._client_channels: dict[tuple[int, int], _ClientTopic] = {}
        self._client_lock = threading.Lock()
        self._refused: set[tuple[int, int]] = set()
        self.parameters: RosParameters | None = None
        """Set by the ROS side when ``options.graph``: answers parameter requests."""
        self.graph_subscribed = False
        """True while a client follows the connection graph (``publish_graph`` then)."""
        if options.client_topics is not None and ros is None:
            raise ValueError('client publishing needs a RosSide')
        try:
            self._server = foxglove.start_server(
                name=SERVER_NAME, host=options.address, port=options.port,
                capabilities=options.capabilities(), server_listener=self,
                supported_encodings=[MESSAGE_ENCODING], asset_handler=options.assets,
                context=self._context)
        except RuntimeError as exc:
            raise LiveServerError(_start_error(options, str(exc))) from None
        self.port = self._server.port
        self.url = url(options.address, self.port)
        self.nodelay = set_listener_nodelay(self.port)  # a workaround: live_nodelay.py
        if not self.nodelay:
            self.log.warning('could not turn off Nagle on the listening socket: small '
                             'messages may wait up to ~40 ms (delayed ACKs)')

    def add_topic(self, topic: str, msgtype: str, definition: str, *,
                  latched_keep: int = 0) -> None:
        """Advertise ``topic`` (its ``ros2msg`` text); ``latched_keep`` > 0: transient local."""
        if topic in self._channels:
            raise ValueError(f'{topic} is advertised already')
        if latched_keep > 0:
            self.latched.track(topic, latched_keep)
        schema = foxglove.Schema(name=msgtype, encoding=SCHEMA_ENCODING,
                                 data=definition.encode())
        channel = foxglove.Channel(topic, schema=schema, message_encoding=MESSAGE_ENCODING,
                                   context=self._context)
        self._topic_of_channel[channel.id()] = topic
        self._channels[topic] = channel

    def forward(self, topic: str, data: bytes, log_time: int) -> None:
        """Send one CDR message of ``topic`` (received at ``log_time`` ns) to its subscribers."""
        channel = self._channels[topic]
        if self.latched.tracks(topic):
            with self.latched.lock:
                self.latched.keep(topic, data, log_time)
                channel.log(data, log_time=log_time)
        else:
            channel.log(data, log_time=log_time)

    def add_services(self, services: list[Service]) -> None:
        """Advertise ``services`` to clients."""
        self._server.add_services(services)

    def remove_services(self, names: list[str]) -> None:
        """Withdraw the services named."""
        self._server.remove_services(names)

    def broadcast_time(self, stamp_ns: int) -> None:
        """Tell clients the ROS time (``options.time``)."""
        self._server.broadcast_time(stamp_ns)

    def publish_graph(self, graph: ConnectionGraph) -> None:
        """Send the connection graph to the clients that follow it."""
        self._server.publish_connection_graph(graph)

    def publish_parameters(self, parameters: list[Parameter]) -> None:
        """Send changed values to the clients that follow them."""
        self._server.publish_parameter_values(parameters)

    def close(self) -> None:
        """Stop the server (clients are disconnected) and close the channels."""
        self._server.stop()
        for channel in self._channels.values():
            channel.close()
        self._channels.clear()

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        """A client subscribed: replay a transient-local topic's kept messages (store locked).

        The Python ``Client`` has no sink id: the replay goes to every subscriber of the channel.
        """
        topic = self._topic_of_channel.get(channel.id)
        if topic is None or not self.latched.tracks(topic):
            return
        with self.latched.lock:
            kept = self.latched.messages(topic)
            for data, log_time in kept:
                self._channels[topic].log(data, log_time=log_time)
        self.log.info(f'client {client.id} subscribed to {topic}: {len(kept)} kept message'
                      f'{"s" if len(kept) != 1 else ""} sent (transient local)')

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        """Nothing to do: the SDK stops sending."""

    def on_client_advertise(self, client: Client, channel: ClientChannel) -> None:
        """A client wants to publish: only on ``client_topics``, as CDR of a ROS type."""
        key = (client.id, channel.id)
        try:
            topic = self._accept(channel)
        except ClientPublishRefused as exc:
            self._refused.add(key)
            text = f'refused client {client.id} publishing on {channel.topic!r}: {exc}'
            self.log.warning(text)
            self._server.publish_status(text, StatusLevel.Warning)
            return
        self.log.info(f'client {client.id} publishes {topic} [{channel.schema_name}]')
        with self._client_lock:
            self._client_channels[key] = _ClientTopic(topic, channel.schema_name)

    def _accept(self, channel: ClientChannel) -> str:
        assert self.ros is not None and self.options.client_topics is not None
        allowed = self.options.client_topics
        try:
            topic = self.ros.resolve(channel.topic)
        except ValueError as exc:
            raise ClientPublishRefused(f'not a valid topic name ({exc})') from None
        if topic not in allowed:
            raise ClientPublishRefused(f'{topic} is not in client_topics {sorted(allowed)}')
        if channel.encoding != MESSAGE_ENCODING:
            raise ClientPublishRefused(f'encoding {channel.encoding!r}: only '
                                       f'{MESSAGE_ENCODING!r} is published')
        with self._client_lock:
            users = [c for c in self._client_channels.values() if c.topic == topic]
            if users and users[0].msgtype != channel.schema_name:
                raise ClientPublishRefused(f'a client publishes {topic} as {users[0].msgtype}')
            if not users:
                self.ros.open_publisher(topic, channel.schema_name)
        return topic

    def on_client_unadvertise(self, client: Client, client_channel_id: int) -> None:
        """A client stopped publishing on one of its channels."""
        key = (client.id, client_channel_id)
        self._refused.discard(key)
        with self._client_lock:
            gone = self._client_channels.pop(key, None)
            if gone is None:
                return
            last = not any(c.topic == gone.topic for c in self._client_channels.values())
            if last and self.ros is not None:
                self.ros.close_publisher(gone.topic)
        self.log.info(f'client {client.id} stopped publishing {gone.topic} '
                      f'({gone.messages} messages)')

    def on_message_data(self, client: Client, client_channel_id: int, data: bytes) -> None:
        """A client's message: published on ROS if its channel was accepted."""
        target = self._client_channels.get((client.id, client_channel_id))
        if target is None or self.ros is None:
            return  # a refused channel: its advertise got the reason, once
        self.ros.publish(target.topic, data)
        target.messages += 1

    def on_get_parameters(self, client: Client, param_names: list[str],
                          request_id: str | None = None) -> list[Parameter]:
        """A client asks for parameters (all of them if ``param_names`` is empty)."""
        return [] if self.parameters is None else self.parameters.get(list(param_names))

    def on_set_parameters(self, client: Client, parameters: list[Parameter],
                          request_id: str | None = None) -> list[Parameter]:
        """A client sets parameters: each refusal goes back as a warning with the node's reason."""
        if self.parameters is None:
            return []
        if not self.options.writable:
            text = (f'client {client.id} may not set parameters: a read-only view '
                    '(client_publish is off)')
            self.log.warning(text)
            self._server.publish_status(text, StatusLevel.Warning)
            return self.parameters.get([p.name for p in parameters])
        values, refused = self.parameters.set(list(parameters))
        for reason in refused:
            text = f'client {client.id} could not set {reason}'
            self.log.warning(text)
            self._server.publish_status(text, StatusLevel.Warning)
        return values

    def on_parameters_subscribe(self, param_names: list[str]) -> None:
        """Clients follow ``param_names`` now."""
        if self.parameters is not None:
            self.parameters.subscribed.update(param_names)

    def on_parameters_unsubscribe(self, param_names: list[str]) -> None:
        """No client follows ``param_names`` any more."""
        if self.parameters is not None:
            self.parameters.subscribed.difference_update(param_names)

    def on_connection_graph_subscribe(self) -> None:
        """The first client follows the graph (sent by the ROS side's next poll)."""
        self.graph_subscribed = True

    def on_connection_graph_unsubscribe(self) -> None:
        """No client follows the graph any more."""
        self.graph_subscribed = False


def _start_error(options: ServerOptions, sdk_text: str) -> str:
    where = f'{options.address}:{options.port}'
    if 'os error 98' in sdk_text or 'Address already in use' in sdk_text:
        return (f'cannot listen on {where}: port {options.port} is in use (another '
                'foxglove_server or foxglove_bridge?); choose another with -p port:=N')
    if 'os error 99' in sdk_text:
        return f'cannot listen on {where}: {options.address} is not an address of this computer'
    return f'cannot listen on {where}: {sdk_text}'
