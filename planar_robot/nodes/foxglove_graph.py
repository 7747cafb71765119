"""The ROS graph's services and connections for Foxglove clients (Service Call, Topic Graph).

rclpy 7.1 has no raw service client: a client's CDR request is deserialized, called on the
node's own client, and the response serialized back.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable
from typing import Any

import foxglove
from foxglove.websocket import MessageSchema, Service, ServiceRequest, ServiceSchema
from rclpy.client import Client
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message

from planar_robot.graph import TopicFilter, full_name, node_of
from planar_robot.msgtypes import (
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
    SERVICE_PARTS,
    UnknownTypeError,
    import_message_class,
    message_definition,
)
from planar_robot.nodes.foxglove_calls import NOT_YET, POLL, RosCalls

CDR_HEADER = 4
"""Bytes of a CDR encapsulation header: all a writer may send of a request with no field."""
GraphKey = tuple[tuple[tuple[str, tuple[str, ...]], ...], ...]


class ServiceCallFailed(RuntimeError):
    """A client's service call that cannot be forwarded or was not answered; names the service."""


def service_schema(srv_type: str) -> ServiceSchema:
    """The request and response schemas of ``pkg/srv/Type``; ``UnknownTypeError`` if missing."""
    request, response = (foxglove.Schema(
        name=srv_type + part, encoding=SCHEMA_ENCODING,
        data=message_definition(srv_type + part).encode()) for part in SERVICE_PARTS)
    return ServiceSchema(
        srv_type, request=MessageSchema(encoding=MESSAGE_ENCODING, schema=request),
        response=MessageSchema(encoding=MESSAGE_ENCODING, schema=response))


class ServiceBridge:
    """Advertises the graph's services on the server (``poll``) and forwards clients' calls."""

    def __init__(self, node: Node, calls: RosCalls, timeout: float,
                 add: Callable[[list[Service]], None], remove: Callable[[list[str]], None],
                 wanted: TopicFilter) -> None:
        self.node = node
        self.calls = calls
        self.timeout = timeout
        self._add, self._remove = add, remove
        self.wanted = wanted
        self.advertised: dict[str, str] = {}
        self._skipped: set[str] = set()
        self._clients: dict[str, Client] = {}

    def poll(self) -> None:
        """Advertise new services, withdraw gone ones (on the executor thread)."""
        graph = dict(self.node.get_service_names_and_types())
        new = []
        for name, types in sorted(graph.items()):
            if name in self.advertised or name in self._skipped or not self.wanted.wanted(name):
                continue
            service = self._service(name, types)
            if service is not None:
                new.append(service)
        if new:
            self._add(new)
        gone = [name for name in self.advertised if name not in graph]
        if gone:
            self._remove(gone)
            for name in gone:
                del self.advertised[name]
                client = self._clients.pop(name, None)
                if client is not None:
                    self.node.destroy_client(client)

    def _service(self, name: str, types: list[str]) -> Service | None:
        why = None
        cls = import_message_class(types[0]) if len(types) == 1 else None
        if len(types) != 1:
            why = f'offered as several types {types}'
        elif cls is None:
            why = f'type {types[0]} cannot be imported in this Python'
        else:
            try:
                schema = service_schema(types[0])
            except UnknownTypeError as exc:
                why = f'no definition: {exc}'
        if why is not None:
            self._skipped.add(name)
            self.node.get_logger().warning(f'not advertising service {name}: {why}')
            return None
        self.advertised[name] = types[0]
        return Service(name, schema=schema, handler=lambda request: self.call(name, cls, request))

    def call(self, name: str, srv: Any, request: ServiceRequest) -> bytes:
        """Forward one call (on an SDK thread); the response's CDR, or ``ServiceCallFailed``."""
        if request.encoding != MESSAGE_ENCODING:
            raise ServiceCallFailed(f'service {name}: encoding {request.encoding!r}, only '
                                    f'{MESSAGE_ENCODING!r} is forwarded')
        try:
            message = deserialize_message(request.payload, srv.Request)
        except Exception as exc:  # noqa: BLE001 - rclpy raises several types for bad CDR
            if len(request.payload) > CDR_HEADER:
                raise ServiceCallFailed(f'service {name}: the request is not a '
                                        f'{self.advertised.get(name)} request ({exc})') from None
            message = srv.Request()  # a field-less request sent as the CDR header alone
        polls = [max(1, round(self.timeout / 2 / POLL))]

        def work() -> Any:
            client = self._clients.get(name)
            if client is None:
                client = self._clients[name] = self.node.create_client(srv, name)
            if not client.service_is_ready():
                polls[0] -= 1
                if polls[0] > 0:
                    return NOT_YET
                raise ServiceCallFailed(f'service {name} is not available')
            return client.call_async(message)

        response = self.calls.call(work, self.timeout, f'service {name}')
        return serialize_message(response)


def known_nodes(endpoints: Any) -> tuple[str, ...]:
    """The full names of the endpoints' nodes, sorted; those not named yet are left out."""
    return tuple(sorted({name for info in endpoints if (name := node_of(info)) is not None}))


def connection_graph(node: Node) -> tuple[GraphKey, foxglove.websocket.ConnectionGraph]:
    """The graph's publishers, subscribers and service providers (full node names)."""
    topics = [topic for topic, _ in node.get_topic_names_and_types()]
    published = [(t, ids) for t in topics
                 if (ids := known_nodes(node.get_publishers_info_by_topic(t)))]
    subscribed = [(t, ids) for t in topics
                  if (ids := known_nodes(node.get_subscriptions_info_by_topic(t)))]
    providers: dict[str, set[str]] = defaultdict(set)
    for name, namespace in node.get_node_names_and_namespaces():
        for service, _ in node.get_service_names_and_types_by_node(name, namespace):
            providers[service].add(full_name(name, namespace))
    services = [(s, tuple(sorted(p))) for s, p in sorted(providers.items())]
    graph = foxglove.websocket.ConnectionGraph()
    for add, entries in ((graph.set_published_topic, published),
                         (graph.set_subscribed_topic, subscribed),
                         (graph.set_advertised_service, services)):
        for name, ids in entries:
            add(name, list(ids))
    return (tuple(published), tuple(subscribed), tuple(services)), graph
