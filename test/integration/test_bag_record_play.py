"""bag_record / bag_play / bag_repair as processes over real DDS, with live test publishers."""

from __future__ import annotations

from pathlib import Path
import re
import signal
import struct
import subprocess
from typing import Any

from geometry_msgs.msg import TransformStamped, TwistStamped
from mcap.exceptions import EndOfFile
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from sensor_msgs.msg import LaserScan
from std_msgs.msg import Float64, String
from tf2_msgs.msg import TFMessage

from planar_robot import adapters
from planar_robot.bag import qos_yaml
from planar_robot.bag.metadata import read_metadata
from planar_robot.bag.recorder import BATCH_MAX_S
from planar_robot.bag.writer import BagWriter, WriterOptions
from planar_robot.msgtypes import decode
from planar_robot.qos import COMMAND, SENSOR, STATE, TF_STATIC_LISTENER
from planar_robot.testing.fixtures import executable, frame_publishers, tf_of, wait_for

STARTUP = 20.0
"""Seconds allowed for a process to start and discover the graph (discovery alone ~2.5 s)."""
STORE = get_typestore(Stores.ROS2_JAZZY)
DEEP = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
DEEP_BEST_EFFORT = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
INF = 2**63 - 1


def recorded_count(proc: Any) -> int:
    """The message count of the recorder's last status line (0 before the first)."""
    counts = re.findall(r'(\d+) msgs', proc.output)
    return int(counts[-1]) if counts else 0


def link(parent: str, child: str, x: float, stamp_ns: int) -> TransformStamped:
    return adapters.pose_to_transform(np.array([x, -0.5 * x, 0.1 * x]), parent, child, stamp_ns)


def read_rosbags(bag: Path) -> tuple[dict[str, int], dict[str, list[bytes]]]:
    counts: dict[str, int] = {}
    data: dict[str, list[bytes]] = {}
    with AnyReader([bag], default_typestore=STORE) as reader:
        for conn in reader.connections:
            counts[conn.topic] = counts.get(conn.topic, 0) + conn.msgcount
        for conn, _t, raw in reader.messages():
            data.setdefault(conn.topic, []).append(bytes(raw))
    return counts, data


def read_mcap(path: Path) -> dict[str, list[bytes]]:
    """Messages by topic through the mcap library (CRCs checked), decoded by their schema."""
    data: dict[str, list[bytes]] = {}
    with open(path, 'rb') as fh:
        for schema, channel, message in make_reader(fh, validate_crcs=True).iter_messages():
            assert (schema.encoding, channel.message_encoding) == ('ros2msg', 'cdr')
            store = get_typestore(Stores.EMPTY)
            store.register(get_types_from_msg(schema.data.decode(), schema.name))
            store.deserialize_cdr(message.data, schema.name)
            data.setdefault(channel.topic, []).append(bytes(message.data))
    return data


def raw_collector(node: Any, msg_type: type, topic: str, qos: Any) -> list[bytes]:
    received: list[bytes] = []
    node.create_subscription(msg_type, topic, received.append, qos, raw=True)
    return received


def test_round_trip_counts_bytes_tf_and_replay(node: Any, spin: Any, spawn: Any,
                                               tmp_path: Path) -> None:
    bag = tmp_path / 'run'
    tf_pub, static = frame_publishers(node)
    mount = tf_of(link('base_link', 'laser', 0.2, 5))
    static.publish(mount)  # before the recorder exists: it must get it as a late joiner
    pubs = {
        '/wheel_left/velocity': node.create_publisher(Float64, 'wheel_left/velocity', STATE),
        '/tf': tf_pub,
        '/scan': node.create_publisher(LaserScan, 'scan', SENSOR),
        '/cmd_vel': node.create_publisher(TwistStamped, 'cmd_vel', COMMAND),
    }
    types = {'/wheel_left/velocity': Float64, '/tf': TFMessage, '/scan': LaserScan,
             '/cmd_vel': TwistStamped, '/tf_static': TFMessage}
    # a witness gets the bytes that went over the wire (CDR padding is not deterministic, so
    # serialize_message() of the same message may differ in padding bytes)
    wire = {name: raw_collector(node, cls, name, TF_STATIC_LISTENER if name == '/tf_static'
                                else DEEP_BEST_EFFORT if name == '/scan' else DEEP)
            for name, cls in types.items()}
    rec = spawn('bag_record', '-o', str(bag), '--status-interval', '0.2',
                '--exclude', '^/(rosout|parameter_events)$')
    wait_for(lambda: all(p.get_subscription_count() > 1 for p in pubs.values())
             and static.get_subscription_count() > 1, STARTUP, spin=spin)
    sent: dict[str, list[Any]] = {name: [] for name in pubs}
    sent['/tf_static'] = [mount]
    for i in range(40):
        stamp = 10**9 + i * 10**7
        twist = TwistStamped()
        twist.header = adapters.header('base_link', stamp)
        twist.twist.linear.x = 0.1 * i
        msgs = {
            '/wheel_left/velocity': Float64(data=0.25 * i),
            '/tf': tf_of(link('odom', 'base_link', 0.05 * i, stamp),
                         link('base_link', 'left_wheel', 0.01 * i, stamp)),
            '/scan': adapters.laser_scan(np.linspace(0.5, 4.0, 361) + 0.01 * i, 'laser',
                                         stamp, -np.pi / 2, np.pi / 360, 0.02, 30.0),
            '/cmd_vel': twist,
        }
        for name, msg in msgs.items():
            pubs[name].publish(msg)
            sent[name].append(msg)
        spin(0.005)  # about 200 Hz, serving the witness meanwhile
    for name, pub in pubs.items():
        if name != '/scan':
            assert pub.wait_for_all_acked(), name
    wait_for(lambda: all(len(wire[k]) == len(v) for k, v in sent.items()), 10.0, spin=spin)
    total = sum(len(v) for v in sent.values())
    wait_for(lambda: recorded_count(rec) >= total, 10.0, spin=spin)
    assert rec.stop(signal.SIGINT) == 0, rec.output

    counts, data = read_rosbags(bag)
    assert counts == {k: len(v) for k, v in sent.items()}
    assert data == wire
    for name, msgs in sent.items():  # the recorded messages are the published ones
        canonical = [deserialize_message(serialize_message(m), types[name]) for m in msgs]
        assert [deserialize_message(raw, types[name]) for raw in data[name]] == canonical, name
    info = read_metadata(bag)
    assert info['message_count'] == total
    mcap_data = read_mcap(bag / info['relative_file_paths'][0])
    assert mcap_data == data
    # /tf and /tf_static as rosbags decodes them (tf2_msgs/TFMessage): the published links
    with AnyReader([bag], default_typestore=STORE) as reader:
        conns = {c.topic: c for c in reader.connections}
        offered = {t: c.ext.offered_qos_profiles for t, c in conns.items()}
        tfs = [reader.deserialize(raw, c.msgtype).transforms
               for c, _t, raw in reader.messages(connections=[conns['/tf']])]
        static_tf = [reader.deserialize(raw, c.msgtype).transforms
                     for c, _t, raw in reader.messages(connections=[conns['/tf_static']])]
    assert conns['/tf'].msgtype == conns['/tf_static'].msgtype == 'tf2_msgs/msg/TFMessage'
    assert [len(t) for t in tfs] == [2] * len(sent['/tf'])
    for recorded, sent_tf in zip(tfs, sent['/tf']):
        for tf, sent_link in zip(recorded, sent_tf.transforms):
            assert (tf.header.frame_id, tf.child_frame_id) == (sent_link.header.frame_id,
                                                               sent_link.child_frame_id)
            assert adapters.stamp_to_ns(sent_link.header.stamp) == (
                tf.header.stamp.sec * 10**9 + tf.header.stamp.nanosec)
            assert tf.transform.translation.x == sent_link.transform.translation.x
            assert tf.transform.rotation.z == sent_link.transform.rotation.z
    assert static_tf[0][0].child_frame_id == 'laser'
    assert static_tf[0][0].transform.translation.x == 0.2
    assert [q.durability.name for q in offered['/tf_static']] == ['TRANSIENT_LOCAL']
    assert [q.reliability.name for q in offered['/scan']] == ['BEST_EFFORT']
    assert [q.reliability.name for q in offered['/tf']] == ['RELIABLE']

    # replay: the identical CDR bytes, in order, per topic (publishers gone first; the
    # witness hears the replay: keep what it heard while recording, then listen again)
    recorded_wire = {k: list(v) for k, v in wire.items()}
    for pub in [*pubs.values(), static]:
        node.destroy_publisher(pub)
    got = wire
    for received in got.values():
        received.clear()
    play = spawn('bag_play', str(bag), '--wait-for-subscribers', str(STARTUP))
    try:
        wait_for(lambda: all(len(got[k]) >= len(v) for k, v in sent.items()), STARTUP,
                 spin=spin)
    except TimeoutError:
        counts = {k: (len(got[k]), len(v)) for k, v in sent.items()}
        raise AssertionError(f'replay (received, sent): {counts}\n{play.output}') from None
    assert play.wait(STARTUP) == 0, play.output
    assert got == recorded_wire
    assert 'playing /tf [tf2_msgs/msg/TFMessage]' in play.output
    assert 'playing /tf_static [tf2_msgs/msg/TFMessage] (transient local)' in play.output


def publish_counter(node: Any, spin: Any, pub: Any, start: int, count: int) -> int:
    """Publish Float64 start .. start+count-1 at about 1 kHz; return the next value."""
    for i in range(start, start + count):
        pub.publish(Float64(data=float(i)))
        spin(0.001)
    return start + count


def float_values(bag: Path) -> list[float]:
    with AnyReader([bag], default_typestore=STORE) as reader:
        return [reader.deserialize(raw, c.msgtype).data for c, _t, raw in reader.messages()
                if c.topic == '/counter']


@pytest.mark.realtime  # bounds the median transport delay
def test_sigint_mid_run_gives_a_complete_bag(node: Any, spin: Any, spawn: Any,
                                             tmp_path: Path) -> None:
    bag = tmp_path / 'sigint'
    pub = node.create_publisher(Float64, 'counter', DEEP)
    rec = spawn('bag_record', '-o', str(bag), '--topics', 'counter')
    wait_for(lambda: pub.get_subscription_count() > 0, STARTUP, spin=spin)
    n = publish_counter(node, spin, pub, 0, 300)
    assert pub.wait_for_all_acked()
    rec.popen.send_signal(signal.SIGINT)
    while rec.popen.poll() is None:  # keep publishing while it finishes
        n = publish_counter(node, spin, pub, n, 10)
    assert rec.stop() == 0, rec.output
    finished = re.search(r'finished: (\d+) messages', rec.output)
    assert finished, rec.output
    with open(bag / read_metadata(bag)['relative_file_paths'][0], 'rb') as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.statistics.message_count >= 300
    values = float_values(bag)
    assert 300 <= len(values) <= n
    assert values == list(range(len(values)))  # in order, none lost or doubled
    assert len(values) == int(finished.group(1)) == read_metadata(bag)['message_count']
    # the recorder takes messages in batches (up to BATCH_MAX_S apart), but logs each at its
    # DDS reception: log time - publish (source) time is the transport delay, not the batch's
    with open(bag / read_metadata(bag)['relative_file_paths'][0], 'rb') as fh:
        delays = [m.log_time - m.publish_time for _s, _c, m in make_reader(fh).iter_messages()]
    assert min(delays) >= 0 and np.median(delays) < BATCH_MAX_S * 1e9 / 10, np.median(delays)


def test_sigkill_then_repair_gives_a_prefix(node: Any, spin: Any, spawn: Any, ros_env: Any,
                                            tmp_path: Path) -> None:
    bag = tmp_path / 'killed'
    pub = node.create_publisher(Float64, 'counter', DEEP)
    # not through spawn(): its teardown would SIGINT it again and dump its log as an error
    with open(tmp_path / 'killed.log', 'w') as log:
        rec = subprocess.Popen([executable('bag_record'), '-o', str(bag), '--topics', 'counter',
                                '--chunk-interval', '0.2'], env=ros_env, stdout=log,
                               stderr=subprocess.STDOUT)
        try:
            wait_for(lambda: pub.get_subscription_count() > 0, STARTUP, spin=spin)
            n = publish_counter(node, spin, pub, 0, 800)
        finally:
            rec.kill()
            assert rec.wait(STARTUP) == -signal.SIGKILL
    assert not (bag / 'metadata.yaml').exists()
    repair = spawn('bag_repair', str(bag))
    assert repair.wait(STARTUP) == 0, repair.output
    values = float_values(bag)
    assert 0 < len(values) <= n
    assert values == list(range(len(values)))  # a prefix of what was published
    assert read_metadata(bag)['message_count'] == len(values)
    assert f'{len(values)} messages readable' in repair.output
    assert len(read_mcap(bag / 'killed_0.mcap')['/counter']) == len(values)


def mcap_prefix(path: Path) -> list[float]:
    """Float64 values of the complete chunks of a truncated file, via the mcap stream reader.

    The stream must end at the cut: the mcap library raises ``EndOfFile`` there, or
    ``struct.error`` when the cut falls inside a record's 9-byte opcode and length.
    """
    values: list[float] = []
    channels: dict[int, Channel] = {}
    with open(path, 'rb') as fh, pytest.raises((EndOfFile, struct.error)):
        for record in StreamReader(fh, emit_chunks=True).records:
            if not isinstance(record, Chunk):
                continue
            for inner in breakup_chunk(record, validate_crc=True):
                if isinstance(inner, Channel):
                    channels[inner.id] = inner
                elif isinstance(inner, Message) and channels[inner.channel_id].topic == (
                        '/value'):
                    values.append(decode(inner.data, 'std_msgs/msg/Float64').data)
    return values


def run_to_exit(env: dict[str, str], spin: Any, name: str, *args: str,
                ) -> subprocess.CompletedProcess[str]:
    """Run a package executable to its end while spinning the test node; its result.

    Not through spawn(): its teardown takes any exit status but 0 or SIGINT for a failure.
    """
    proc = subprocess.Popen([executable(name), *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        wait_for(lambda: proc.poll() is not None, STARTUP + 10.0, spin=spin)
    finally:
        if proc.poll() is None:
            proc.kill()
    out, _ = proc.communicate()
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, '')


def test_truncated_mcap_plays_the_prefix_and_fails(node: Any, spin: Any, ros_env: Any,
                                                   tmp_path: Path) -> None:
    qos = [qos_yaml.profile(history='keep_last', depth=10, reliability='reliable',
                 durability='volatile', deadline_ns=INF, lifespan_ns=INF,
                 liveliness='automatic', lease_ns=INF)]
    with BagWriter(tmp_path / 'bag', WriterOptions(chunk_size=2048)) as writer:
        writer.add_topic('/value', 'std_msgs/msg/Float64', qos)
        for i in range(400):
            writer.write('/value', 10**18 + i * 10**6, serialize_message(Float64(data=float(i))))
    lone = tmp_path / 'cut.mcap'
    data = (tmp_path / 'bag' / 'bag_0.mcap').read_bytes()
    lone.write_bytes(data[:int(len(data) * 0.6)])
    prefix = mcap_prefix(lone)
    assert 0 < len(prefix) < 400
    got = raw_collector(node, Float64, 'value', DEEP)
    done = run_to_exit(ros_env, spin, 'bag_play', str(lone), '--wait-for-subscribers',
                       str(STARTUP))
    wait_for(lambda: len(got) >= len(prefix), 5.0, spin=spin)
    assert done.returncode == 1, done.stdout
    assert [decode(raw, 'std_msgs/msg/Float64').data for raw in got] == prefix
    assert re.search(r'error: .*cut\.mcap is damaged: played the readable part '
                     rf'\({len(prefix)} messages\); lost: .*truncated', done.stdout), done.stdout


def test_clock_drives_a_use_sim_time_node(ros_context: Any, spawn: Any,
                                          tmp_path: Path) -> None:
    import rclpy

    t0 = 1000 * 10**9
    qos = [qos_yaml.profile(history='keep_last', depth=10, reliability='reliable',
                 durability='volatile', deadline_ns=INF, lifespan_ns=INF,
                 liveliness='automatic', lease_ns=INF)]
    with BagWriter(tmp_path / 'bag') as writer:
        writer.add_topic('/value', 'std_msgs/msg/Float64', qos)
        for i in range(150):  # 3 s of bag time
            writer.write('/value', t0 + i * 20 * 10**6, serialize_message(Float64(data=float(i))))
    sim = rclpy.create_node('sim_follower', context=ros_context,
                            parameter_overrides=[Parameter('use_sim_time', value=True)])
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(sim)
    try:
        values = raw_collector(sim, Float64, 'value', DEEP)
        assert sim.get_clock().now().nanoseconds == 0  # no /clock yet
        play = spawn('bag_play', str(tmp_path / 'bag'), '--clock', '100',
                     '--wait-for-subscribers', str(STARTUP))

        def now() -> int:
            return sim.get_clock().now().nanoseconds

        wait_for(lambda: now() >= t0, STARTUP, spin=lambda p: executor.spin_once(p))
        first = now()
        wait_for(lambda: now() >= first + 5 * 10**8, 10.0, spin=lambda p: executor.spin_once(p))
        assert t0 <= first < t0 + 3 * 10**9
        assert play.wait(STARTUP) == 0, play.output
        wait_for(lambda: len(values) >= 150, 5.0, spin=lambda p: executor.spin_once(p))
        # the last /clock carries the end of the bag, within a 10 ms clock period (+ slack)
        assert now() == pytest.approx(t0 + 149 * 20 * 10**6, abs=3 * 10**7)
        assert [decode(v, 'std_msgs/msg/Float64').data for v in values] == list(range(150))
    finally:
        executor.shutdown()
        sim.destroy_node()



TALKER_BAG = Path(__file__).resolve().parents[1] / 'data' / 'rosbag2_talker'
"""Recorded by the real rosbag2 (its own test data, see test/data/rosbag2_talker/README.md)."""


def test_a_rosbag2_talker_bag_replays_every_message_to_a_running_subscriber(
        node: Any, spin: Any, ros_env: dict[str, str]) -> None:
    """No wait flag: bag_play waits for the subscription the graph shows, then plays at once.

    Five runs in a row, so that it is not luck: each gets all 10 messages, the first too.
    """
    if not (TALKER_BAG / 'talker.mcap').is_file():
        pytest.skip(f'{TALKER_BAG}/talker.mcap is not in the repository (recorded bags are kept '
                    'out of git): copy it from ros2/rosbag2, see its README.md')
    with open(TALKER_BAG / 'talker.mcap', 'rb') as fh:  # what rosbag2 recorded, read by mcap
        expected = [STORE.deserialize_cdr(m.data, 'std_msgs/msg/String').data
                    for _s, c, m in make_reader(fh).iter_messages() if c.topic == '/topic']
    assert expected == [f'Hello, world! {i}' for i in range(10)]
    received: list[str] = []
    node.create_subscription(String, 'topic', lambda m: received.append(m.data), 10)
    waits = []
    for run in range(5):
        received.clear()
        done = run_to_exit(ros_env, spin, 'bag_play', str(TALKER_BAG), '--rate', '10')
        assert done.returncode == 0, done.stdout
        try:
            wait_for(lambda: len(received) >= len(expected), 5.0, spin=spin)
        except TimeoutError:
            pass  # the comparison below says what arrived
        assert received == expected, f'run {run}: {received}\n{done.stdout}'
        # ended on the condition (the subscription matched), not on the 4 s bound; /rosout
        # and /parameter_events have no subscriber and were not waited for
        found = re.search(r'matched 1 subscription on /topic in ([\d.]+) s', done.stdout)
        assert found, done.stdout
        waits.append(float(found.group(1)))
    print(f'\ntalker bag, 5 runs: 10 of 10 each; waited {waits} s for the match')


def test_use_sim_time_logs_each_message_at_the_clock_shown_when_it_came(
        node: Any, spin: Any, spawn: Any, tmp_path: Path) -> None:
    """bag_record --use-sim-time: log times from /clock, as rosbag2's flag gives them."""
    from rosgraph_msgs.msg import Clock

    from planar_robot.qos import CLOCK

    clock = node.create_publisher(Clock, '/clock', CLOCK)
    value = node.create_publisher(Float64, 'value', COMMAND)
    bag = tmp_path / 'bag'
    rec = spawn('bag_record', '-o', str(bag), '--topics', '/value', '--use-sim-time',
                '--polling-interval', '0.1')
    wait_for(lambda: value.get_subscription_count() > 0 and clock.get_subscription_count() > 0,
             STARTUP, spin=spin)
    sent = []
    for k, sim_s in enumerate((100.0, 100.25, 250.0)):
        clock.publish(Clock(clock=adapters.ns_to_stamp(round(sim_s * 1e9))))
        spin(0.3)  # the clock reaches the recorder before the message does
        value.publish(Float64(data=float(k)))
        sent.append(round(sim_s * 1e9))
        spin(0.3)
    assert rec.stop() == 0, rec.output
    logged = []
    for path in sorted(bag.glob('*.mcap')):
        with path.open('rb') as fh:
            logged += [(decode(m.data, 'std_msgs/msg/Float64').data, m.log_time)
                       for _, _, m in make_reader(fh).iter_messages(log_time_order=True)]
    assert logged == [(float(k), t) for k, t in enumerate(sent)]
