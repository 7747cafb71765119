"""foxglove_server: the live ROS graph on a Foxglove WebSocket server (no ROS on the viewer).

What clients get and may do, and the parameters: README.md, "Watch and drive it in Foxglove".
Topics are discovered as they appear; each is one channel with its ``ros2msg`` schema, the CDR
bytes untouched, its subscription's QoS following the publishers'. Parameters:
``nodes.foxglove_params``; services and the connection graph: ``nodes.foxglove_graph``.
On the EventsExecutor a message's log time is the callback's ``time.time_ns()`` (it cannot
pass the MessageInfo), not DDS's reception time.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
import ipaddress
import re
import time
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, QoSProfile
from rclpy.subscription import Subscription
from rosgraph_msgs.msg import Clock as ClockMsg

from planar_robot import adapters
from planar_robot.graph import TopicDiscovery, TopicFilter, TopicOffer
from planar_robot.live import ClientPublishRefused, LiveServer, LiveServerError, ServerOptions
from planar_robot.live_assets import package_asset
from planar_robot.live_logs import SdkLogs
from planar_robot.msgtypes import UnknownTypeError, import_message_class, message_definition
from planar_robot.nodes.common import (
    NO_SUBSCRIPTION_EVENTS,
    ConfigError,
    declare,
    executor_kind,
    make_executor,
    require,
    run,
    spin,
)
from planar_robot.nodes.foxglove_calls import RosCalls
from planar_robot.nodes.foxglove_graph import (
    GraphKey,
    ServiceBridge,
    connection_graph,
    known_nodes,
)
from planar_robot.nodes.foxglove_params import ParameterBridge
from planar_robot.qos import COMMAND, SENSOR, subscription_qos

NODE_NAME = 'foxglove_server'
DEPTH = 100
"""Subscription queue depth: as deep as the project's latched publishers (``qos.LATCHED``)."""
EXECUTOR = 'events'
"""The EventsExecutor: half the SingleThreadedExecutor's CPU under the lab's load."""
CLIENT_TOPICS = ['cmd_vel', 'initialpose', 'goal_pose', 'clicked_point']
"""What Foxglove's panels publish on: Teleop (``cmd_vel``), the 3D panel's pose tools."""
READY = 'open {url} in Foxglove'
"""The start line (``{url}`` filled in), logged once the server listens."""
READY_PATTERN = re.compile(r'open (ws://\S+) in Foxglove')
"""Finds the URL in the server's output (group 1): what a launcher waits for."""


def server_args(port: int = 8765, address: str = '127.0.0.1', *params: str) -> list[str]:
    """The arguments of ``foxglove_server`` after the executable; ``params``: ``name:=value``."""
    return ['--ros-args', '-p', f'port:={port}', '-p', f'address:={address}',
            *(arg for param in params for arg in ('-p', param))]


@dataclass
class _Bridged:
    """One ROS topic on its channel."""

    name: str
    type: str
    cls: type
    qos: QoSProfile
    subscription: Subscription | None = None


def _compile(name: str, pattern: str) -> re.Pattern[str] | None:
    if not pattern:
        return None
    try:
        return re.compile(pattern)
    except re.error as exc:
        raise ConfigError(f'parameter {name!r}: not a regex ({exc}): {pattern!r}') from None


def _check_address(address: str) -> None:
    if address == 'localhost':
        return
    try:
        ipaddress.ip_address(address)
    except ValueError:
        raise ConfigError(f"parameter 'address': {address!r} is not an IP address "
                          '(e.g. 127.0.0.1, or 0.0.0.0 for every interface)') from None


class FoxgloveServer(Node):
    """Bridges discovered topics (raw CDR) to a ``LiveServer``; publishes clients' messages."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.executor_kind = executor_kind(EXECUTOR, warn=self.get_logger().warning)
        address = declare(self, 'address', '127.0.0.1',
                          'IP address to listen on (127.0.0.1: this computer only; 0.0.0.0: '
                          'every interface)', read_only=True)
        port = declare(self, 'port', 8765, 'TCP port to listen on (0: any free port)',
                       read_only=True, min_value=0, max_value=65535, integer=True)
        topics = declare(self, 'topics', '',
                         'regex (re.search) of the topics to serve; empty: every visible topic',
                         read_only=True)
        exclude = declare(self, 'exclude', '', 'regex of topics never to serve; empty: none',
                          read_only=True)
        client_publish = declare(self, 'client_publish', True,
                                 'let clients change the graph: publish on client_topics, set '
                                 'parameters, call services (false: a read-only view)',
                                 read_only=True)
        client_topics = declare(self, 'client_topics', CLIENT_TOPICS,
                                'the topics a client may publish on (with client_publish)',
                                read_only=True)
        period = declare(self, 'discovery_period', 0.5, 'seconds between graph polls',
                         read_only=True, min_value=0.05, max_value=60.0)
        timeout = declare(self, 'call_timeout', 5.0,
                          "seconds a client's parameter request or service call may wait for "
                          'the node that answers it', read_only=True, min_value=0.1,
                          max_value=300.0)
        sim_time = bool(self.get_parameter('use_sim_time').value)
        _check_address(address)
        topic_filter = TopicFilter(regex=_compile('topics', topics),
                                   exclude=_compile('exclude', exclude))
        allowed = None
        if client_publish:
            require(all(isinstance(t, str) and t for t in client_topics), 'client_topics',
                    f'must be topic names, got {client_topics!r}')
            try:
                allowed = frozenset(self.resolve(t) for t in client_topics)
            except ValueError as exc:
                raise ConfigError(f"parameter 'client_topics': {exc}") from None
        self._client_publishers: dict[str, Publisher] = {}
        self.bridged: dict[str, _Bridged] = {}
        self.discovery = TopicDiscovery(
            self, topic_filter,
            skip=lambda name, reason: self.get_logger().warning(f'not serving {name}: {reason}'))
        self._sdk_logs = SdkLogs(self.get_logger(), active=self.context.ok)
        try:
            self.live = LiveServer(
                ServerOptions(address, port, allowed, graph=True, time=sim_time,
                              assets=package_asset), ros=self, log=self.get_logger())
        except LiveServerError as exc:
            self._sdk_logs.close()
            raise ConfigError(str(exc)) from None
        calls = RosCalls(self)
        self.live.parameters = ParameterBridge(self, calls, timeout, self.live.publish_parameters)
        self.service_bridge = ServiceBridge(
            self, calls, timeout, self.live.add_services, self.live.remove_services,
            TopicFilter()) if allowed is not None else None
        self._graph: GraphKey | None = None
        if sim_time:
            # best effort (as rclpy's own use_sim_time subscription): matches every publisher
            self.create_subscription(ClockMsg, '/clock', self._on_clock, SENSOR)
        if address != 'localhost' and not ipaddress.ip_address(address).is_loopback:
            self.get_logger().warning(f'listening on {address}: other computers can connect')
        self.discover()
        # Wall-clock polling: a paused or not yet started /clock must not stop discovery.
        self.create_timer(period, self.discover, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(READY.format(url=self.live.url) + (
            f'; clients may publish on {sorted(allowed)}' if allowed else ''))

    def discover(self) -> None:
        """Serve every new wanted topic; follow the publishers of the served ones."""
        for offer in self.discovery.poll(self.bridged):
            self._serve(offer)
        for topic in self.bridged.values():
            self._follow(topic, self.discovery.publishers(topic.name))
        if self.service_bridge is not None:
            self.service_bridge.poll()
        if self.live.graph_subscribed:
            key, graph = connection_graph(self)
            if key != self._graph:
                self.live.publish_graph(graph)
                self._graph = key
        else:
            self._graph = None  # the next subscriber gets it in full

    def _on_clock(self, msg: ClockMsg) -> None:
        self.live.broadcast_time(adapters.stamp_to_ns(msg.clock))

    def _serve(self, offer: TopicOffer) -> None:
        cls = import_message_class(offer.type)
        if cls is None:
            self.discovery.skip(offer.name, f'type {offer.type} cannot be imported in this '
                                            'Python')
            return
        try:
            definition = message_definition(offer.type)
        except UnknownTypeError as exc:
            self.discovery.skip(offer.name, f'no message definition: {exc}')
            return
        qos = subscription_qos(offer.offered_qos, DEPTH)
        latched = qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
        self.live.add_topic(offer.name, offer.type, definition,
                            latched_keep=len(offer.publishers) if latched else 0)
        topic = _Bridged(offer.name, offer.type, cls, qos)
        self._subscribe(topic)
        self.bridged[offer.name] = topic
        self.get_logger().info(f'serving {offer.name} [{offer.type}]'
                               + (' (transient local)' if latched else ''))

    def _subscribe(self, topic: _Bridged) -> None:
        """A raw subscription forwarding to the channel.

        No QoS event handlers: rclpy's two per topic, waitables in every wait, were a quarter of
        the server's CPU under the lab load, and cannot fire (the QoS asked is what every
        publisher offers or less; a topic of several types is not served).
        """
        forward, name = self.live.forward, topic.name
        callback: Callable[..., None]
        if self.executor_kind == 'events':
            # the EventsExecutor cannot pass the MessageInfo (SystemError); it calls on arrival
            def callback(raw: bytes) -> None:
                forward(name, raw, time.time_ns())
        else:
            def callback(raw: bytes, info: dict[str, Any]) -> None:
                forward(name, raw, info['received_timestamp'])

        topic.subscription = self.create_subscription(
            topic.cls, name, callback, topic.qos, raw=True, event_callbacks=NO_SUBSCRIPTION_EVENTS)

    def _follow(self, topic: _Bridged, publishers: Sequence[Any]) -> None:
        """Resubscribe when the publishers' QoS asks for another match; resize the store."""
        if not publishers:
            return
        qos = subscription_qos([p.qos_profile for p in publishers], DEPTH)
        if self.live.latched.tracks(topic.name):
            self.live.latched.track(topic.name, len(publishers))
        if (qos.reliability, qos.durability) == (topic.qos.reliability, topic.qos.durability):
            return
        if topic.subscription is not None:
            self.destroy_subscription(topic.subscription)
        topic.qos = qos
        self._subscribe(topic)
        self.get_logger().info(f'{topic.name}: publishers changed, now subscribed '
                               f'{qos.reliability.name.lower()} / '
                               f'{qos.durability.name.lower()}')

    def resolve(self, topic: str) -> str:
        """The full name of ``topic`` in this node's namespace (ValueError if invalid)."""
        try:
            return self.resolve_topic_name(topic)
        except rclpy.exceptions.InvalidTopicNameException as exc:
            raise ValueError(str(exc).splitlines()[0]) from None

    def open_publisher(self, topic: str, msgtype: str) -> None:
        """Create the publisher of a client's topic; refuse a type the graph disagrees with."""
        cls = import_message_class(msgtype)
        if cls is None:
            raise ClientPublishRefused(f'type {msgtype!r} cannot be imported in this Python')
        graph = dict(self.get_topic_names_and_types()).get(topic, [])
        other = [t for t in graph if t != msgtype]
        if other:
            users = known_nodes(i for i in (*self.get_publishers_info_by_topic(topic),
                                            *self.get_subscriptions_info_by_topic(topic))
                                if i.topic_type in other)
            raise ClientPublishRefused(f'{topic} is {", ".join(other)} on the ROS graph '
                                       f'({", ".join(users) or "nodes not named yet"}), '
                                       f'not {msgtype}')
        self._client_publishers[topic] = self.create_publisher(cls, topic, COMMAND)

    def publish(self, topic: str, data: bytes) -> None:
        """Publish a client's CDR message as it came."""
        self._client_publishers[topic].publish(data)

    def close_publisher(self, topic: str) -> None:
        """Destroy the publisher of a topic no client publishes on any more."""
        publisher = self._client_publishers.pop(topic, None)
        if publisher is not None:
            self.destroy_publisher(publisher)

    def destroy_node(self) -> None:
        """Stop the WebSocket server first (clients see it close), then the node."""
        self._sdk_logs.close()
        live = getattr(self, 'live', None)
        if live is not None:
            live.close()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``foxglove_server``; returns the exit status."""
    return run(FoxgloveServer, args,
               spin=lambda node: spin(node, executor=make_executor(node.executor_kind, node)))


if __name__ == '__main__':
    raise SystemExit(main())
