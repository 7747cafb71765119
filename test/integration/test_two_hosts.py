"""The graph split over two network hosts: two namespaces joined by a veth pair, nothing else.

Host A runs the robot (``diffdrive_sim`` at the lab pose, ``scan_replayer``); host B the
mapping side (``scan_to_world``, ``bag_record``). Discovery crosses the link either by
multicast (``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``) or by unicast to the peer's address
(``LOCALHOST`` + ``ROS_STATIC_PEERS``, no multicast at all). B's bag must hold A's frames and
scans and the clouds B computed from them, none lost, the clouds where the lab's formula puts
them. A second recorder on A is the reference for what A published.

Never any DDS traffic off this machine: the namespaces hold ``lo`` and their veth end only
(checked before any node starts), with no route out; a sniffer on the link counts what
crosses it. Needs root; skipped otherwise.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
import ipaddress
import math
from pathlib import Path
import re
from typing import Any

import netns_hosts as netns  # test/netns_hosts.py, on pytest's path (test/conftest.py)
import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import LaserScan, PointCloud2
from tf2_msgs.msg import TFMessage

from planar_robot import adapters
from planar_robot.processes import Process
from planar_robot.scan import load_scan
from planar_robot.se2 import pose_to_matrix
from planar_robot.testing.fixtures import wait_for

ROOT = Path(__file__).resolve().parents[2]
STARTUP = 30.0
"""Seconds for five processes to start and discover each other across the link."""
WINDOW = 3.0
"""Seconds of steady flow recorded on B."""
MARGIN = 0.5
"""Seconds cut at each end of the recording: messages in flight when a recorder starts/stops."""
RATES = {'/tf': 50.0, '/scan': 10.0}
"""Hz: diffdrive_sim's and scan_replayer's default rates."""
RATE_TOL = 0.05
"""Relative: a publisher's timer skips a tick when its process is held off the CPU for a whole
period (a shared 2-core machine); losses on the link are caught exactly, by the reference."""
EDGE_TOL = 2.0
"""Messages: periodic stamps in a window of length D number D * rate +- 1, and a stamp's
jitter can move it across either edge: +-2 in all (the count's floor when RATE_TOL is less)."""
LAB_ROBOT = (5.0, -7.0, -math.pi / 4)
LAB_MOUNT = (0.2, 0.0, math.pi)
POINT_TOL = 1e-5
"""m: float32 ranges, angles and cloud coordinates at 13 m are each good to ~1e-6 m."""
POSE_TOL = 1e-9
"""The robot at rest at its initial pose: float64 all the way."""
MULTICAST_GROUP = '239.255.0.1'
"""Fast DDS's discovery multicast group."""
STORE = get_typestore(Stores.ROS2_JAZZY)
B_TOPICS = ['/tf', '/tf_static', '/scan', '/cloud']
A_TOPICS = ['/tf', '/scan']
CASES = {
    # discovery by multicast on the link (the ROS default range on a LAN)
    'subnet': lambda peer: ('SUBNET', ()),
    # unicast to the peer's address only: no multicast sent, none listened to
    'static_peers': lambda peer: ('LOCALHOST', (peer.address,)),
}


class _Failed(Exception):
    """Raised inside a host pair's block by the test of its teardown."""


def skip_unless_namespaces() -> None:
    reason = netns.unavailable()
    if reason:
        pytest.skip(reason)


@pytest.fixture
def hosts() -> Iterator[netns.HostPair]:
    """Two hosts joined by a veth pair, removed after the test (also when it fails)."""
    skip_unless_namespaces()
    with netns.host_pair() as pair:
        yield pair
    left = netns.namespaces() & {pair.a.netns, pair.b.netns}
    assert not left, f'namespaces not removed: {left}'


@pytest.fixture
def start(hosts: netns.HostPair, tmp_path: Path) -> Iterator[Callable[..., Process]]:
    """``start(host, name, *args, env=...)``: a package executable on a host; stopped after."""
    started: list[Process] = []

    def _start(host: netns.Host, name: str, *args: str, env: dict[str, str]) -> Process:
        proc = Process(name, list(args), env, tmp_path / 'logs',
                       log_name=f'{host.netns[-1]}-{name}.log', prefix=host.prefix)
        started.append(proc)
        return proc

    yield _start
    for proc in reversed(started):
        proc.stop()


def isolated(host: netns.Host, network: ipaddress.IPv4Network) -> None:
    """Assert ``host`` has ``lo`` and its veth end only, its address only, no route out."""
    assert netns.links(host.netns) == ['lo', host.link]
    addrs = netns.addresses(host.netns)
    assert [a for a in addrs if a[0] != 'lo'] == [
        (host.link, 'inet', f'{host.address}/{network.prefixlen}')]
    assert all(ipaddress.ip_interface(a[2]).is_loopback for a in addrs if a[0] == 'lo'), addrs
    assert netns.routes(host.netns) == [f'{network} dev {host.link}']


def recording(proc: Process, topics: list[str]) -> bool:
    """Whether the recorder has subscribed to every one of ``topics``."""
    found = set(re.findall(r'^recording (/\S+) \[', proc.output, re.MULTILINE))
    return set(topics) <= found


def recorded(proc: Process) -> int:
    """The message count of the recorder's latest status line (0 before the first)."""
    counts = re.findall(r'(\d+) msgs', proc.output)
    return int(counts[-1]) if counts else 0


def running(*procs: Process) -> bool:
    """True while every process runs; else fail with the output of the one that exited."""
    for proc in procs:
        assert proc.exited() is None, f'{proc.name} exited {proc.exited()}:\n{proc.tail(30)}'
    return True


def read_bag(bag: Path) -> dict[str, list[Any]]:
    """Messages by topic, read by rosbags (an independent reader), decoded by rclpy."""
    types = {'/tf': TFMessage, '/tf_static': TFMessage, '/scan': LaserScan,
             '/cloud': PointCloud2}
    out: dict[str, list[Any]] = {}
    with AnyReader([bag], default_typestore=STORE) as reader:
        for conn, _t, raw in reader.messages():
            out.setdefault(conn.topic, []).append(deserialize_message(bytes(raw),
                                                                      types[conn.topic]))
    return out


def stamps(msgs: list[Any]) -> np.ndarray:
    """Header stamps (ns) of messages (of a TFMessage: its first transform's)."""
    return np.array([adapters.stamp_to_ns((m.transforms[0] if isinstance(m, TFMessage)
                                           else m).header.stamp) for m in msgs], dtype=np.int64)


def lab_points(ranges: np.ndarray, index: np.ndarray) -> np.ndarray:
    """The lab's formula T_robot @ T_mount @ p for beams ``index`` of a -pi/2..pi/2 scan."""
    angles = np.linspace(-math.pi / 2, math.pi / 2, ranges.size)[index]
    p = np.stack([ranges[index] * np.cos(angles), ranges[index] * np.sin(angles),
                  np.ones(index.size)])
    return (pose_to_matrix(*LAB_ROBOT) @ pose_to_matrix(*LAB_MOUNT) @ p)[:2].T


def in_window(values: np.ndarray, t0: int, t1: int) -> np.ndarray:
    return values[(values >= t0) & (values <= t1)]


@pytest.mark.realtime  # counts messages per wall-clock window (rates within RATE_TOL)
@pytest.mark.parametrize('case', list(CASES))
def test_graph_over_two_hosts(case: str, hosts: netns.HostPair, start: Callable[..., Process],
                              domain_id: int, tmp_path: Path) -> None:
    a, b = hosts.a, hosts.b
    for host in (a, b):  # before any node: nothing but lo and the link
        isolated(host, hosts.network)
    discovery_a, peers_a = CASES[case](b)
    discovery_b, peers_b = CASES[case](a)
    env_a = netns.host_env(domain_id, discovery_a, peers_a)
    env_b = netns.host_env(domain_id, discovery_b, peers_b)
    sniffer = netns.Sniffer(b, tmp_path / 'logs')
    try:
        procs = [
            start(a, 'diffdrive_sim', '--ros-args', '-p', f'initial_pose:={list(LAB_ROBOT)}',
                  env=env_a),
            start(a, 'scan_replayer', env=env_a),
            start(b, 'scan_to_world', env=env_b),
        ]
        rec_b = start(b, 'bag_record', '-o', str(tmp_path / 'bag_b'), '--topics', *B_TOPICS,
                      '--status-interval', '0.2', env=env_b)
        rec_a = start(a, 'bag_record', '-o', str(tmp_path / 'bag_a'), '--topics', *A_TOPICS,
                      '--status-interval', '0.2', env=env_a)
        procs += [rec_b, rec_a]
        wait_for(lambda: running(*procs) and recording(rec_b, B_TOPICS)
                 and recording(rec_a, A_TOPICS) and recorded(rec_b) > 0, STARTUP)
        for host, proc in zip((a, a, b, b, a), procs):  # each on its host, not on the machine's
            assert netns.runs_in(host.netns, proc.popen.pid), (proc.name, host)
        # the steady flow: WINDOW s of /tf, /scan and /cloud on B
        target = recorded(rec_b) + WINDOW * (RATES['/tf'] + 2 * RATES['/scan'])
        wait_for(lambda: running(*procs) and recorded(rec_b) >= target, 3 * WINDOW + STARTUP)
        sockets = {h.netns: netns.udp_sockets(h.netns) for h in (a, b)}
        groups = {h.netns: netns.multicast_groups(h.netns, h.link) for h in (a, b)}
        for rec in (rec_b, rec_a):
            assert rec.stop() == 0, rec.output
    finally:
        wire = sniffer.stop()

    # How discovery went: Fast DDS's multicast port PB + DG * domain = 7400 + 250 * domain
    multicast_port = 7400 + 250 * domain_id
    for host in (a, b):
        listens = sorted({port for _, port in sockets[host.netns]})
        if case == 'subnet':
            assert multicast_port in listens, (host, listens)
            assert MULTICAST_GROUP in groups[host.netns], groups
        else:
            assert multicast_port not in listens, (host, listens)
            assert MULTICAST_GROUP not in groups[host.netns], groups
    kinds = wire['kinds']
    if case == 'subnet':
        assert kinds.get('ipv4_multicast', 0) > 0, wire
    else:
        assert 'ipv4_multicast' not in kinds and 'ipv4_broadcast' not in kinds, wire
    pair = {f'{a.address}>{b.address}', f'{b.address}>{a.address}'}
    assert set(wire['udp']) <= pair and set(wire['ipv4_other']) <= pair, wire
    assert set(kinds) <= {'udp', 'arp', 'ipv4_multicast', 'ipv4_other'}, wire

    # B's bag: A's frames and scans, and B's clouds; A's bag: what A published
    got_b, got_a = read_bag(tmp_path / 'bag_b'), read_bag(tmp_path / 'bag_a')
    assert set(got_b) == set(B_TOPICS), set(got_b)
    # the data crossed the link as UDP (not shared memory): a datagram at least per /tf
    assert wire['udp'][f'{a.address}>{b.address}'][0] >= len(got_b['/tf']), wire
    b_stamps = {topic: stamps(got_b[topic]) for topic in ('/tf', '/scan', '/cloud')}
    a_stamps = {topic: stamps(got_a[topic]) for topic in A_TOPICS}
    t0 = max(s[0] for s in (*b_stamps.values(), *a_stamps.values())) + int(MARGIN * 1e9)
    t1 = min(b_stamps['/tf'][-1], b_stamps['/scan'][-1]) - int(MARGIN * 1e9)
    duration = (t1 - t0) / 1e9
    assert duration >= WINDOW - 2 * MARGIN - 0.5, (duration, t0, t1)
    for topic, rate in RATES.items():
        on_b = in_window(b_stamps[topic], t0, t1)
        assert_array_equal(on_b, in_window(a_stamps[topic], t0, t1), err_msg=topic)
        assert len(on_b) == pytest.approx(rate * duration, rel=RATE_TOL, abs=EDGE_TOL), topic
        assert np.all(np.diff(b_stamps[topic]) > 0), topic  # each once, in order
    # every scan of the window came back as a cloud, with its stamp
    assert_array_equal(in_window(b_stamps['/cloud'], t0, t1), in_window(b_stamps['/scan'], t0,
                                                                         t1))

    for msg in got_b['/tf']:  # each: the robot, then its two wheels (the robot model)
        links = [(t.header.frame_id, t.child_frame_id) for t in msg.transforms]
        assert links == [('odom', 'base_link'), ('base_link', 'left_wheel'),
                         ('base_link', 'right_wheel')]
        _, _, _, pose = adapters.transform_to_pose(msg.transforms[0])
        assert_allclose(pose, LAB_ROBOT, rtol=0, atol=POSE_TOL)
    (mount,) = [link for msg in got_b['/tf_static'] for link in msg.transforms]
    parent, child, _, pose = adapters.transform_to_pose(mount)
    assert (parent, child) == ('base_link', 'laser')
    assert_allclose(pose, LAB_MOUNT, rtol=0, atol=POSE_TOL)
    ranges = load_scan(ROOT / 'data' / 'laserscan.dat')[0]
    for msg in got_b['/cloud']:
        assert msg.header.frame_id == 'odom'
        cloud = adapters.point_cloud_array(msg)
        index = cloud['index'].astype(np.intp)
        assert_array_equal(index, np.arange(ranges.size))  # every beam of the file is valid
        xy = np.stack([cloud['x'], cloud['y']], axis=-1).astype(np.float64)
        assert_allclose(xy, lab_points(ranges, index), rtol=0, atol=POINT_TOL)


def test_a_failing_block_still_removes_both_hosts_and_the_link() -> None:
    skip_unless_namespaces()
    with pytest.raises(_Failed), netns.host_pair() as pair:
        assert {pair.a.netns, pair.b.netns} <= netns.namespaces()
        assert netns.links(pair.b.netns) == ['lo', pair.b.link]
        raise _Failed
    assert not netns.namespaces() & {pair.a.netns, pair.b.netns}
    machine = netns.ip('-o', 'link').split()
    assert not {f'{pair.a.link}:', f'{pair.b.link}:'} & set(machine)  # never in the root one


def test_a_sniffer_on_a_missing_link_says_why(hosts: netns.HostPair, tmp_path: Path) -> None:
    missing = netns.Host(hosts.b.netns, 'nosuchlink0', hosts.b.address)
    with pytest.raises(netns.NetnsError,
                       match='did not start: error: cannot listen on nosuchlink0: .*No such'):
        netns.Sniffer(missing, tmp_path)
