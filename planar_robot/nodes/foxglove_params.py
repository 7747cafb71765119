"""The graph's parameters for Foxglove clients, through each node's own parameter services.

Names as foxglove_bridge spells them, ``/namespace/node.parameter``. A set goes to the node's
``set_parameters``, so it validates it as for ``ros2 param set`` (a refusal comes back with
its reason); updates of subscribed parameters come from ``/parameter_events``.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import foxglove
from foxglove.websocket import ParameterType as FoxType
from rcl_interfaces.msg import Parameter as RosParameter
from rcl_interfaces.msg import ParameterEvent, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
from rclpy.client import Client
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import qos_profile_parameter_events, qos_profile_services_default

from planar_robot.nodes.foxglove_calls import NOT_YET, POLL, CallTimeout, RosCalls

SEPARATOR = '.'
"""Between a node's full name and a parameter's name (``/diffdrive_sim.max_wheel_speed``)."""
PARAMETER_EVENTS = '/parameter_events'

class ParameterRefused(ValueError):
    """A set the node refused (or could not be asked); the text is the node's reason."""


def full_name(node: str, parameter: str) -> str:
    """``/node.parameter`` for Foxglove."""
    return f'{node}{SEPARATOR}{parameter}'


def split_name(name: str) -> tuple[str, str]:
    """``(node's full name, parameter)`` of ``/node.parameter``; ValueError if not that form."""
    node, sep, parameter = name.partition(SEPARATOR)
    if not sep or not node.startswith('/') or not parameter:
        raise ValueError(f'{name!r} is not /node{SEPARATOR}parameter')
    return node, parameter


def to_foxglove(name: str, value: ParameterValue) -> foxglove.Parameter:
    """A ROS parameter value as a Foxglove parameter (floats keep their type)."""
    kind, native = value.type, parameter_value_to_python(value)
    if kind == ParameterType.PARAMETER_NOT_SET:
        return foxglove.Parameter(name)
    if kind == ParameterType.PARAMETER_DOUBLE:
        return foxglove.Parameter(name, value=float(native), type=FoxType.Float64)
    if kind == ParameterType.PARAMETER_DOUBLE_ARRAY:
        return foxglove.Parameter(name, value=[float(v) for v in native],
                                  type=FoxType.Float64Array)
    if kind == ParameterType.PARAMETER_BYTE_ARRAY:
        return foxglove.Parameter(name, value=b''.join(native), type=FoxType.ByteArray)
    return foxglove.Parameter(name, value=native)


def to_ros(value: Any, hint: FoxType | None, current: int | None) -> ParameterValue:
    """A Foxglove parameter's value as a ROS one.

    Integers become doubles where ``current`` (the ROS type, if known) is a double: the app sends
    ``1`` for ``1.0``.
    """
    out = ParameterValue()
    doubles = current in (ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_DOUBLE_ARRAY)
    if value is None:
        out.type = ParameterType.PARAMETER_NOT_SET
    elif isinstance(value, bool):
        out.type, out.bool_value = ParameterType.PARAMETER_BOOL, value
    elif isinstance(value, float) or (isinstance(value, int) and (
            doubles or hint == FoxType.Float64)):
        out.type, out.double_value = ParameterType.PARAMETER_DOUBLE, float(value)
    elif isinstance(value, int):
        out.type, out.integer_value = ParameterType.PARAMETER_INTEGER, value
    elif isinstance(value, str):
        out.type, out.string_value = ParameterType.PARAMETER_STRING, value
    elif isinstance(value, bytes):
        out.type, out.byte_array_value = ParameterType.PARAMETER_BYTE_ARRAY, [
            bytes([b]) for b in value]
    elif isinstance(value, list):
        _array(out, value, doubles or hint == FoxType.Float64Array)
    else:
        raise ParameterRefused(f'a {type(value).__name__} is not a ROS parameter value')
    return out


def _array(out: ParameterValue, value: list[Any], doubles: bool) -> None:
    if all(isinstance(v, bool) for v in value) and value:
        out.type, out.bool_array_value = ParameterType.PARAMETER_BOOL_ARRAY, value
    elif all(isinstance(v, int) and not isinstance(v, bool) for v in value) and not doubles:
        out.type, out.integer_array_value = ParameterType.PARAMETER_INTEGER_ARRAY, value
    elif all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
        out.type = ParameterType.PARAMETER_DOUBLE_ARRAY
        out.double_array_value = [float(v) for v in value]
    elif all(isinstance(v, str) for v in value):
        out.type, out.string_array_value = ParameterType.PARAMETER_STRING_ARRAY, value
    else:
        raise ParameterRefused(f'{value!r} is not an array of one ROS type')


@dataclass
class _NodeClients:
    list: Client
    get: Client
    set: Client

    def ready(self) -> bool:
        return all(c.service_is_ready() for c in (self.list, self.get, self.set))


class ParameterBridge:
    """List, get, set and follow parameters of the graph's nodes (not this node's)."""

    def __init__(self, node: Node, calls: RosCalls, timeout: float,
                 publish: Callable[[list[foxglove.Parameter]], None]) -> None:
        self.node = node
        self.calls = calls
        self.timeout = timeout
        self.publish = publish
        self.subscribed: set[str] = set()
        self._clients: dict[str, _NodeClients] = {}
        self._types: dict[str, int] = {}
        node.create_subscription(ParameterEvent, PARAMETER_EVENTS, self._on_event,
                                 qos_profile_parameter_events)

    def _clients_of(self, node_name: str) -> _NodeClients:
        clients = self._clients.get(node_name)
        if clients is None:
            qos = qos_profile_services_default
            clients = _NodeClients(
                *(self.node.create_client(srv, f'{node_name}/{service}', qos_profile=qos)
                  for srv, service in ((ListParameters, 'list_parameters'),
                                       (GetParameters, 'get_parameters'),
                                       (SetParameters, 'set_parameters'))))
            self._clients[node_name] = clients
        return clients

    def _parameter_nodes(self) -> list[str]:
        """Full names of the nodes (not this one) that offer ``list_parameters``."""
        services = {name for name, _ in self.node.get_service_names_and_types()}
        own = self.node.get_fully_qualified_name()
        return sorted(name.removesuffix('/list_parameters') for name in services
                      if name.endswith('/list_parameters')
                      and name.removesuffix('/list_parameters') != own)

    def _on_event(self, event: ParameterEvent) -> None:
        wanted = []
        for p in (*event.new_parameters, *event.changed_parameters):
            name = full_name(event.node, p.name)
            self._types[name] = p.value.type
            if name in self.subscribed:
                wanted.append(to_foxglove(name, p.value))
        if wanted:
            self.publish(wanted)

    def get(self, names: list[str]) -> list[foxglove.Parameter]:
        """The values of ``names`` (``/node.param``); every node's parameters if empty."""
        wanted: dict[str, list[str]] = defaultdict(list)
        for name in names:
            try:
                node, parameter = split_name(name)
            except ValueError as exc:
                self.node.get_logger().warning(f'get parameters: {exc}')
                continue
            wanted[node].append(parameter)
        if not names:
            nodes = self.calls.call(self._parameter_nodes, self.timeout, 'the ROS graph')
            wanted = {n: [] for n in nodes}
        if not wanted:
            return []
        unlisted = [n for n, p in wanted.items() if not p]
        lists = self._ask(wanted, lambda c, n: c.list.call_async(ListParameters.Request()),
                          'list_parameters', only=unlisted)
        for node in unlisted:
            if node in lists:
                wanted[node] = list(lists[node].result.names)
            else:
                del wanted[node]  # it did not answer (logged)
        values = self._ask(wanted, lambda c, n: c.get.call_async(
            GetParameters.Request(names=wanted[n])), 'get_parameters')
        out = []
        for node, response in values.items():
            for parameter, value in zip(wanted[node], response.values, strict=False):
                self._types[full_name(node, parameter)] = value.type
                out.append(to_foxglove(full_name(node, parameter), value))
        return out

    def _ask(self, wanted: dict[str, list[str]], send: Callable[[_NodeClients, str], Any],
             service: str, only: list[str] | None = None) -> dict[str, Any]:
        """Each node's answer to ``send`` (nodes that fail are logged and left out)."""
        nodes = sorted(wanted) if only is None else sorted(only)
        if not nodes:
            return {}
        sent: list[str] = []
        polls = [max(1, round(self.timeout / 2 / POLL))]  # to match; the answer has the rest

        def work() -> Any:  # send to every node once all their clients are ready (or late)
            clients = {n: self._clients_of(n) for n in nodes}
            polls[0] -= 1
            if not all(c.ready() for c in clients.values()) and polls[0] > 0:
                return NOT_YET
            sent[:] = [n for n in nodes if clients[n].ready()]
            return [send(clients[n], n) for n in sent] or {}

        try:
            results = self.calls.call(work, self.timeout, f'{service} of {", ".join(nodes)}')
        except CallTimeout as exc:
            self.node.get_logger().warning(f'parameters: {exc}')
            return {}
        out: dict[str, Any] = {}
        answers = dict(zip(sent, results if isinstance(results, list) else [], strict=True))
        for node in nodes:
            answer = answers.get(node)
            if answer is None or isinstance(answer, CallTimeout):
                answer = CallTimeout(f'{node}/{service} did not answer within '
                                     f'{self.timeout:g} s')
            if isinstance(answer, BaseException):
                self.node.get_logger().warning(f'parameters of {node}: {answer}')
                continue
            out[node] = answer
        return out

    def set(self, parameters: list[foxglove.Parameter]) -> tuple[list[foxglove.Parameter],
                                                                   list[str]]:
        """Set ``parameters``; the values after the set and each refusal's text."""
        by_node: dict[str, list[RosParameter]] = defaultdict(list)
        refused: list[str] = []
        for p in parameters:
            try:
                node, name = split_name(p.name)
                value = to_ros(p.get_value(), p.type, self._types.get(p.name))
            except ValueError as exc:
                refused.append(f'{p.name}: {exc}')
                continue
            by_node[node].append(RosParameter(name=name, value=value))
        answers = self._ask(by_node, lambda c, n: c.set.call_async(
            SetParameters.Request(parameters=by_node[n])), 'set_parameters') if by_node else {}
        for node, sent in by_node.items():
            response = answers.get(node)
            if response is None:
                refused += [f'{full_name(node, p.name)}: {node} did not answer' for p in sent]
                continue
            for p, result in zip(sent, response.results, strict=False):
                if not result.successful:
                    refused.append(f'{full_name(node, p.name)}: {result.reason}')
        names = [p.name for p in parameters if SEPARATOR in p.name]
        return (self.get(names) if names else []), refused
