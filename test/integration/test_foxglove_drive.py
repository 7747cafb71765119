"""Driving the graph through foxglove_server: client publish, parameters, services, graph, time.

A client of the Foxglove WebSocket protocol (``test/foxglove_client.py``) does what the app's
Teleop, Parameters, Service Call and Topic Graph panels do; the test node checks the effect on
the ROS side (the simulator's odometry, its parameter as its own service reports it).
"""

from __future__ import annotations

import math
import re
from typing import Any

from foxglove_client import FoxgloveClient, start_server
from geometry_msgs.msg import Twist, TwistStamped
from rcl_interfaces.msg import Parameter as RosParameter
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Empty, Trigger

from planar_robot import adapters
from planar_robot.qos import CLOCK
from planar_robot.testing.fixtures import now_ns, start_sim, wait_for

TWIST = 'geometry_msgs/msg/Twist'
TWIST_STAMPED = 'geometry_msgs/msg/TwistStamped'
EXACT = 1e-12
STARTUP = 15.0
"""Seconds allowed for processes to start and discover each other (discovery: up to 2.5 s)."""


def forward(node: Any, stamped: bool) -> bytes:
    """CDR of 0.3 m/s straight ahead, stamped now if ``stamped``."""
    twist = Twist()
    twist.linear.x = 0.3
    if not stamped:
        return serialize_message(twist)
    msg = TwistStamped(twist=twist)
    msg.header.stamp = adapters.ns_to_stamp(now_ns(node))
    return serialize_message(msg)


def catch_up(spin: Any) -> None:
    """Spin the test node through what has arrived (one callback per spin: odometry is 50 Hz)."""
    spin(0.05)
    for _ in range(100):
        spin(0.0)


def drive_until_moved(client: FoxgloveClient, cid: int, node: Any, spin: Any,
                      odoms: list[Any], stamped: bool) -> Any:
    """Publish forward commands until the robot is 5 cm from its first pose; that odometry."""
    start = odoms[0].pose.pose.position

    def moved() -> Any:
        client.publish(cid, forward(node, stamped))
        catch_up(spin)
        p = odoms[-1].pose.pose.position
        return math.hypot(p.x - start.x, p.y - start.y) > 0.05 and odoms[-1]

    return wait_for(moved, STARTUP)


def server_knows_the_sim(client: FoxgloveClient) -> None:
    """Wait until the server's graph has the sim's /cmd_vel subscription and its services."""
    client.follow_graph()

    def known() -> bool:
        subscribed = {t['name']: t['subscriberIds'] for u in client.graph_updates
                      for t in u['subscribedTopics']}
        services = {s['name'] for u in client.graph_updates for s in u['advertisedServices']}
        return ('/diffdrive_sim' in subscribed.get('/cmd_vel', [])
                and '/diffdrive_sim/list_parameters' in services)

    client.wait(known, STARTUP)


def param_value(node: Any, spin: Any, target: str, name: str) -> Any:
    """``name``'s value as ``target``'s own get_parameters service answers (the ROS side)."""
    client = node.create_client(GetParameters, f'{target}/get_parameters')
    wait_for(client.service_is_ready, STARTUP, spin=spin)
    future = client.call_async(GetParameters.Request(names=[name]))
    wait_for(future.done, STARTUP, spin=spin)
    return future.result().values[0].double_value


def test_a_client_published_twist_stamped_moves_the_robot(spawn: Any, node: Any,
                                                          spin: Any) -> None:
    """Twist is refused (the sim takes TwistStamped), TwistStamped drives it; unadvertise."""
    _, odoms = start_sim(spawn, node, spin, (0.0, 0.0, 0.0))
    proc, url = start_server(spawn)
    with FoxgloveClient(url) as client:
        assert set(client.wait(lambda: client.server_info)['capabilities']) >= {
            'clientPublish', 'parameters', 'services', 'connectionGraph'}
        # the refusal needs the server to know the sim's subscription
        server_knows_the_sim(client)
        client.advertise('/cmd_vel', TWIST)
        refusal = client.wait(lambda: client.statuses)[0]['message']
        # the node is named once discovery has its name (under load it may not have it yet)
        assert any(f'/cmd_vel is {TWIST_STAMPED} on the ROS graph ({who}), not {TWIST}'
                   in refusal for who in ('/diffdrive_sim', 'nodes not named yet')), refusal
        cid = client.advertise('/cmd_vel', TWIST_STAMPED)
        odom = drive_until_moved(client, cid, node, spin, odoms, stamped=True)
        assert abs(odom.pose.pose.position.y) <= EXACT  # straight ahead along x
        assert wait_for(lambda: node.count_publishers('/cmd_vel') == 1, STARTUP)
        client.unadvertise(cid)
        assert wait_for(lambda: node.count_publishers('/cmd_vel') == 0, STARTUP)
    assert f'publishes /cmd_vel [{TWIST_STAMPED}]' in proc.output
    assert re.search(r'client \d+ stopped publishing /cmd_vel \(\d+ messages\)', proc.output)


def test_plain_twist_drives_the_sim_with_cmd_vel_stamped_false(spawn: Any, node: Any,
                                                               spin: Any) -> None:
    """What Foxglove's Teleop panel publishes."""
    _, odoms = start_sim(spawn, node, spin, (0.0, 0.0, 0.0), 'cmd_vel_stamped:=false')
    _, url = start_server(spawn)
    with FoxgloveClient(url) as client:
        cid = client.advertise('cmd_vel', TWIST)
        drive_until_moved(client, cid, node, spin, odoms, stamped=False)
        assert client.statuses == []


def test_a_schema_the_ros_side_cannot_load_is_refused_by_name(spawn: Any) -> None:
    proc, url = start_server(spawn)
    with FoxgloveClient(url) as client:
        client.advertise('/cmd_vel', 'no_such_pkg/msg/Nope')
        status = client.wait(lambda: client.statuses)[0]
        assert status['level'] == 1  # warning
        assert "'no_such_pkg/msg/Nope' cannot be imported" in status['message']
    assert "refused client 1 publishing on '/cmd_vel'" in proc.output


def test_a_parameter_set_through_the_server_changes_the_node(spawn: Any, node: Any,
                                                             spin: Any) -> None:
    """Listed as /node.param; a set reaches the node; refusals come back with its reasons."""
    start_sim(spawn, node, spin, (0.0, 0.0, 0.0))
    proc, url = start_server(spawn)
    with FoxgloveClient(url) as client:
        server_knows_the_sim(client)  # else the list may be the test node's alone
        # the test node does not spin: its parameters time out (5 s), the sim's are listed
        listed = {p['name']: p for p in client.get_parameters(timeout=2 * STARTUP)}
        assert listed['/diffdrive_sim.max_wheel_speed'] == {
            'name': '/diffdrive_sim.max_wheel_speed', 'type': 'float64', 'value': 0.0}
        assert listed['/diffdrive_sim.cmd_vel_stamped']['value'] is True
        assert not any(name.startswith('/foxglove_server.') for name in listed)
        got = client.set_parameters([{'name': '/diffdrive_sim.max_wheel_speed', 'value': 0.7,
                                      'type': 'float64'}])
        assert got == [{'name': '/diffdrive_sim.max_wheel_speed', 'type': 'float64',
                        'value': 0.7}]
        assert param_value(node, spin, '/diffdrive_sim', 'max_wheel_speed') == 0.7
        # out of range, then read only: the node keeps its value and says why
        for name, value in (('max_wheel_speed', -1.0), ('wheel_radius', 1)):
            kept = client.set_parameters([{'name': f'/diffdrive_sim.{name}', 'value': value}])
            assert kept[0]['value'] == {'max_wheel_speed': 0.7, 'wheel_radius': 0.05}[name]
        reasons = [s['message'] for s in client.wait(lambda: len(client.statuses) == 2
                                                     and client.statuses)]
    assert reasons[0].endswith('/diffdrive_sim.max_wheel_speed: Parameter max_wheel_speed '
                               'out of range Min: 0.0, Max: 1.7976931348623157e+308, '
                               'value: -1.0')
    assert reasons[1].endswith('/diffdrive_sim.wheel_radius: Trying to set a read-only '
                               'parameter: wheel_radius.')
    assert all(r in proc.output for r in reasons)


def test_a_service_call_resets_the_sim(spawn: Any, node: Any, spin: Any) -> None:
    sim, odoms = start_sim(spawn, node, spin, (1.0, 2.0, 0.5))
    _, url = start_server(spawn)
    with FoxgloveClient(url) as client:
        service = client.service('/diffdrive_sim/reset', STARTUP)
        assert service['type'] == 'std_srvs/srv/Empty'
        assert service['request']['schemaName'] == 'std_srvs/srv/Empty_Request'
        cid = client.advertise('/cmd_vel', TWIST_STAMPED)
        drive_until_moved(client, cid, node, spin, odoms, stamped=True)
        client.unadvertise(cid)
        odoms.clear()
        answer = client.call_service('/diffdrive_sim/reset',
                                     serialize_message(Empty.Request()))
        # the header and the one member byte (rosidl's, in a field-less message); the rest
        # is padding, whose value CDR leaves open
        assert (answer[0], answer[1][:5]) == ('cdr', serialize_message(Empty.Response())[:5])
    wait_for(lambda: 'reset to [1.0, 2.0, 0.5]' in sim.output, STARTUP)

    def back_at_start() -> bool:
        catch_up(spin)
        p = odoms[-1].pose.pose.position if odoms else None
        return p is not None and math.hypot(p.x - 1.0, p.y - 2.0) <= EXACT

    wait_for(back_at_start, STARTUP)


def test_a_service_that_does_not_answer_fails_naming_it(spawn: Any, node: Any) -> None:
    """The test node offers /silent and never spins: the call times out."""
    node.create_service(Trigger, 'silent', lambda req, res: res)
    _, url = start_server(spawn, 'call_timeout:=1.0')
    with FoxgloveClient(url) as client:
        answer = client.call_service('/silent', serialize_message(Trigger.Request()),
                                     timeout=STARTUP)
    assert answer == 'CallTimeout: service /silent did not answer within 1 s'


def test_client_publish_false_is_a_read_only_view(spawn: Any, node: Any, spin: Any) -> None:
    start_sim(spawn, node, spin, (0.0, 0.0, 0.0))
    proc, url = start_server(spawn, 'client_publish:=false')
    with FoxgloveClient(url) as client:
        assert client.wait(lambda: client.server_info)['capabilities'] == [
            'parameters', 'parametersSubscribe', 'connectionGraph', 'assets']
        kept = client.set_parameters([{'name': '/diffdrive_sim.max_wheel_speed', 'value': 0.7,
                                       'type': 'float64'}])
        assert kept[0]['value'] == 0.0
        status = client.wait(lambda: client.statuses)[0]['message']
        assert 'may not set parameters: a read-only view (client_publish is off)' in status
    assert param_value(node, spin, '/diffdrive_sim', 'max_wheel_speed') == 0.0


def test_the_topic_graph_and_the_sim_time(spawn: Any, node: Any, spin: Any) -> None:
    """Who publishes and offers what; with use_sim_time, /clock's time goes to clients."""
    clock = node.create_publisher(Clock, '/clock', CLOCK)
    start_sim(spawn, node, spin, (0.0, 0.0, 0.0))
    _, url = start_server(spawn, 'use_sim_time:=true')
    with FoxgloveClient(url) as client:
        assert 'time' in client.wait(lambda: client.server_info)['capabilities']
        client.follow_graph()

        def published(topic: str) -> list[str]:
            return next((t['publisherIds'] for u in client.graph_updates
                         for t in u['publishedTopics'] if t['name'] == topic), [])

        assert client.wait(lambda: published('/odom'), STARTUP) == ['/diffdrive_sim']
        services = {s['name']: s['providerIds'] for u in client.graph_updates
                    for s in u['advertisedServices']}
        assert services['/diffdrive_sim/reset'] == ['/diffdrive_sim']

        def ticked() -> Any:
            clock.publish(Clock(clock=adapters.ns_to_stamp(42_000_000_123)))
            spin(0.05)
            return client.times

        assert wait_for(ticked, STARTUP)[-1] == 42_000_000_123


def test_a_followed_parameter_is_sent_when_the_node_changes_it(spawn: Any, node: Any,
                                                               spin: Any) -> None:
    """Set by someone else (the test node, through the sim's own service): the client hears."""
    start_sim(spawn, node, spin, (0.0, 0.0, 0.0))
    _, url = start_server(spawn)
    setter = node.create_client(SetParameters, '/diffdrive_sim/set_parameters')
    wait_for(setter.service_is_ready, STARTUP, spin=spin)
    with FoxgloveClient(url) as client:
        client.wait(lambda: client.server_info)
        client.follow_parameters('/diffdrive_sim.max_wheel_speed')

        def heard() -> Any:
            future = setter.call_async(SetParameters.Request(parameters=[RosParameter(
                name='max_wheel_speed', value=ParameterValue(
                    type=ParameterType.PARAMETER_DOUBLE, double_value=0.9))]))
            wait_for(future.done, STARTUP, spin=spin)
            return client.parameter_values.get('')

        updates = wait_for(heard, STARTUP)  # one per set heard (the first may come late)
        assert updates == len(updates) * [
            {'name': '/diffdrive_sim.max_wheel_speed', 'type': 'float64', 'value': 0.9}]
