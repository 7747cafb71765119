"""The two-host helpers without namespaces: frame kinds, free networks, the hosts' env."""

from __future__ import annotations

import ipaddress
import socket

import netns_hosts as netns  # test/netns_hosts.py, on pytest's path (test/conftest.py)
import pytest

MAC_A = bytes.fromhex('020000000001')
MAC_B = bytes.fromhex('020000000002')


def frame(dst_mac: bytes, ethertype: int, payload: bytes = b'') -> bytes:
    return dst_mac + MAC_A + ethertype.to_bytes(2, 'big') + payload


def ipv4(src: str, dst: str, proto: int) -> bytes:
    """An IPv4 header (no options, checksum left 0) and 8 bytes of payload."""
    return (bytes([0x45, 0, 0, 28, 0, 0, 0x40, 0, 64, proto, 0, 0])
            + socket.inet_aton(src) + socket.inet_aton(dst) + bytes(8))


@pytest.mark.parametrize(('data', 'expected'), [
    (frame(MAC_B, 0x0800, ipv4('10.0.0.1', '10.0.0.2', socket.IPPROTO_UDP)),
     ('udp', '10.0.0.1>10.0.0.2')),
    (frame(MAC_B, 0x0800, ipv4('10.0.0.2', '10.0.0.1', socket.IPPROTO_ICMP)),
     ('ipv4_other', '10.0.0.2>10.0.0.1')),
    (frame(bytes.fromhex('01005e7f0001'), 0x0800,
           ipv4('10.0.0.1', '239.255.0.1', socket.IPPROTO_UDP)), ('ipv4_multicast', '')),
    (frame(MAC_B, 0x0800, ipv4('10.0.0.1', '224.0.0.22', 2)), ('ipv4_multicast', '')),
    (frame(b'\xff' * 6, 0x0800, ipv4('10.0.0.1', '10.0.0.3', socket.IPPROTO_UDP)),
     ('ipv4_broadcast', '')),
    (frame(MAC_B, 0x0800, ipv4('10.0.0.1', '255.255.255.255', socket.IPPROTO_UDP)),
     ('ipv4_broadcast', '')),
    (frame(b'\xff' * 6, 0x0806, bytes(28)), ('arp', '')),
    (frame(MAC_B, 0x86DD, bytes(40)), ('ipv6', '')),
    (frame(MAC_B, 0x88CC, bytes(40)), ('other', '')),
    (frame(MAC_B, 0x0800, bytes(10)), ('other', '')),
    (MAC_B, ('runt', '')),
])
def test_classify_names_each_kind_of_frame(data: bytes, expected: tuple[str, str]) -> None:
    assert netns.classify(data) == expected


def test_free_network_skips_every_network_the_machine_routes() -> None:
    taken = [ipaddress.ip_network('10.213.0.0/29'), ipaddress.ip_network('10.213.0.9/32')]
    assert netns.free_network(taken, 0) == ipaddress.ip_network('10.213.0.12/30')
    assert netns.free_network([], 5) == ipaddress.ip_network('10.213.0.20/30')
    last = 2 ** 14 - 1  # the pool's last /30; the next one wraps to the first
    assert netns.free_network([], last + 1) == ipaddress.ip_network('10.213.0.0/30')
    assert netns.free_network([ipaddress.ip_network('10.213.255.252/30')], last) == \
        ipaddress.ip_network('10.213.0.0/30')


def test_free_network_fails_when_the_pool_is_taken() -> None:
    with pytest.raises(netns.NetnsError, match='overlaps a route'):
        netns.free_network([ipaddress.ip_network('10.0.0.0/8')], 0)


def test_host_env_sets_discovery_and_drops_what_would_change_it() -> None:
    base = {'PATH': '/bin', 'ROS_LOCALHOST_ONLY': '1', 'ROS_STATIC_PEERS': '192.0.2.9',
            'ROS_DISCOVERY_SERVER': '192.0.2.1:11811', 'FASTRTPS_DEFAULT_PROFILES_FILE': 'x.xml',
            'FASTDDS_BUILTIN_TRANSPORTS': 'SHM', 'ROS_DOMAIN_ID': '0',
            'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}
    env = netns.host_env(42, 'LOCALHOST', ['10.213.0.1', '10.213.0.5'], base)
    assert env == {'PATH': '/bin', 'ROS_DOMAIN_ID': '42', 'PYTHONUNBUFFERED': '1',
                   'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                   'ROS_STATIC_PEERS': '10.213.0.1;10.213.0.5',
                   'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'}
    subnet = netns.host_env(7, 'SUBNET', (), base)
    assert subnet['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    assert 'ROS_STATIC_PEERS' not in subnet and 'ROS_LOCALHOST_ONLY' not in subnet


def test_host_env_refuses_an_unknown_range() -> None:
    with pytest.raises(ValueError, match='SUBNET, LOCALHOST or OFF'):
        netns.host_env(1, 'subnet')


def test_a_host_runs_commands_through_ip_netns_exec() -> None:
    host = netns.Host('planar_robot-1-0-a', 'prv10a', '10.213.0.1')
    assert host.prefix == ['ip', 'netns', 'exec', 'planar_robot-1-0-a']


@pytest.mark.parametrize('name', ['', 'a/b', '.', '..'])
def test_netns_exec_refuses_names_that_are_not_namespaces(name: str) -> None:
    with pytest.raises(ValueError, match='not a network namespace name'):
        netns.netns_exec(name)


def test_netns_exec_is_ip_netns_exec() -> None:
    assert netns.netns_exec('host_a') == ['ip', 'netns', 'exec', 'host_a']
