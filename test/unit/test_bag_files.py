"""Bag files without ROS: BagWriter output read back by rosbags and the mcap library, damage."""

from __future__ import annotations

from collections.abc import Callable
import errno
import io
import json
import os
from pathlib import Path
import shutil
import time
from typing import Any

from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
import numpy as np
import pytest
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader as Rosbag2Reader
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as RosbagsWriter
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
import yaml
from zstandard import ZstdError

from planar_robot.bag import qos_yaml
from planar_robot.bag.errors import BagReadError, BagWriteError
from planar_robot.bag.info_cli import main as info_main
from planar_robot.bag.mcap_file import McapFile
from planar_robot.bag.metadata import NO_TIME, read_metadata
from planar_robot.bag.reader import BagMessage, BagReader
from planar_robot.bag.repair import repair_bag
from planar_robot.bag.repair_cli import main as repair_main
from planar_robot.bag.writer import BagWriter, WriterOptions
from planar_robot.msgtypes import TF_TYPE, decode, message_definition

STORE = get_typestore(Stores.ROS2_JAZZY)
T0 = 1_700_000_000_000_000_000
INF = 2**63 - 1


def read_all(path: Path | str) -> list[BagMessage]:
    """Every readable message of a bag."""
    with BagReader(path) as bag:
        return list(bag.messages())


def offered(history: str, depth: int, reliability: str, durability: str,
            ) -> qos_yaml.QosDict:
    """An offered profile with infinite deadline, lifespan and lease (rclpy's defaults)."""
    return qos_yaml.profile(history=history, depth=depth, reliability=reliability,
                            durability=durability, deadline_ns=INF, lifespan_ns=INF,
                            liveliness='automatic', lease_ns=INF)


RELIABLE = [offered('keep_last', 10, 'reliable', 'volatile')]
LATCHED = [offered('unknown', 0, 'reliable', 'transient_local')]


def float64(value: float) -> bytes:
    msg = STORE.types['std_msgs/msg/Float64'](data=value)
    return bytes(STORE.serialize_cdr(msg, 'std_msgs/msg/Float64'))


def link(parent: str, child: str, x: float, stamp_ns: int) -> bytes:
    t = STORE.types
    sec, nsec = divmod(stamp_ns, 10**9)
    msg = t['geometry_msgs/msg/TransformStamped'](
        header=t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](sec, nsec),
                                        frame_id=parent),
        child_frame_id=child,
        transform=t['geometry_msgs/msg/Transform'](
            translation=t['geometry_msgs/msg/Vector3'](x, 0.5, 0.0),
            rotation=t['geometry_msgs/msg/Quaternion'](0.0, 0.0, 0.0, 1.0)))
    return bytes(STORE.serialize_cdr(msg, 'geometry_msgs/msg/TransformStamped'))


def transform_to_tf(cdr: bytes) -> bytes:
    """A TransformStamped CDR message as a one-link TFMessage (rosbags' typestore)."""
    one = STORE.deserialize_cdr(cdr, 'geometry_msgs/msg/TransformStamped')
    return bytes(STORE.serialize_cdr(STORE.types[TF_TYPE](transforms=[one]), TF_TYPE))


def write_bag(path: Path, n: int = 300, options: WriterOptions | None = None,
              ) -> dict[str, list[bytes]]:
    """A bag with a Float64 stream, dynamic and static links (+ /tf, /tf_static); its bytes."""
    sent: dict[str, list[bytes]] = {'/value': [], '/frames': [], '/frames_static': [],
                                    '/tf': [], '/tf_static': []}
    with BagWriter(path, options or WriterOptions(chunk_size=4096)) as bag:
        bag.add_topic('/value', 'std_msgs/msg/Float64', RELIABLE)
        bag.add_topic('/frames', 'geometry_msgs/msg/TransformStamped', RELIABLE)
        bag.add_topic('/tf', TF_TYPE, RELIABLE)
        bag.add_topic('/frames_static', 'geometry_msgs/msg/TransformStamped', LATCHED)
        bag.add_topic('/tf_static', TF_TYPE, LATCHED)
        mount = link('base_link', 'laser', 0.2, T0)
        for topic, data in (('/frames_static', mount), ('/tf_static', transform_to_tf(mount))):
            bag.write(topic, T0, data)
            sent[topic].append(data)
        for i in range(n):
            t = T0 + (i + 1) * 10_000_000
            for topic, data in (('/value', float64(i)), ('/frames', link('odom', 'base_link',
                                                                          0.01 * i, t))):
                bag.write(topic, t, data)
                sent[topic].append(data)
            bag.write('/tf', t, transform_to_tf(sent['/frames'][-1]))
            sent['/tf'].append(transform_to_tf(sent['/frames'][-1]))
    return sent


def by_topic(messages: list) -> dict[str, list[bytes]]:
    out: dict[str, list[bytes]] = {}
    for m in messages:
        out.setdefault(m.topic, []).append(m.data)
    return out


def test_rosbags_reads_every_message_in_order(tmp_path: Path) -> None:
    sent = write_bag(tmp_path / 'bag')
    got: dict[str, list[bytes]] = {}
    with AnyReader([tmp_path / 'bag'], default_typestore=STORE) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        for conn, _t, raw in reader.messages():
            got.setdefault(conn.topic, []).append(bytes(raw))
    assert counts == {k: len(v) for k, v in sent.items()}
    assert got == sent
    with Rosbag2Reader(tmp_path / 'bag') as reader:  # the metadata.yaml path (DirectoryReader)
        assert reader.message_count == sum(len(v) for v in sent.values())
        assert len(list(reader.messages())) == reader.message_count


def test_mcap_reader_validates_crcs_and_decodes_from_the_schema_alone(tmp_path: Path) -> None:
    sent = write_bag(tmp_path / 'bag')
    got: dict[str, list[bytes]] = {}
    with open(tmp_path / 'bag' / 'bag_0.mcap', 'rb') as fh:
        reader = make_reader(fh, validate_crcs=True)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes
        stores: dict[int, Any] = {}  # schema id -> a type store knowing that schema only
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            assert schema.encoding == 'ros2msg' and channel.message_encoding == 'cdr'
            if schema.id not in stores:
                stores[schema.id] = get_typestore(Stores.EMPTY)
                stores[schema.id].register(get_types_from_msg(schema.data.decode(), schema.name))
            stores[schema.id].deserialize_cdr(message.data, schema.name)  # the schema alone
            got.setdefault(channel.topic, []).append(message.data)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert got == sent
    info = yaml.safe_load(metadata['rosbag2']['serialized_metadata'])
    assert info['message_count'] == sum(len(v) for v in sent.values())


def wheel_type_hash(msgtype: str) -> str:
    """The RIHS01 hash rosidl generated for ``msgtype``, from its installed ``.json``.

    ``share/<pkg>/msg/<Type>.json`` of the ROS wheels (tf2_msgs: of the build ``make setup``
    does): ``type_hashes[0].hash_string``, the hash rclpy's publishers announce.
    """
    pkg, kind, name = msgtype.split('/')
    for prefix in filter(None, os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)):
        path = Path(prefix) / 'share' / pkg / kind / f'{name}.json'
        if path.is_file():
            hashes = {h['type_name']: h['hash_string']
                      for h in json.loads(path.read_text())['type_hashes']}
            return hashes[msgtype]
    raise AssertionError(f'no installed {pkg}/{kind}/{name}.json on AMENT_PREFIX_PATH')


def test_metadata_yaml_matches_channels(tmp_path: Path) -> None:
    sent = write_bag(tmp_path / 'bag')
    info = read_metadata(tmp_path / 'bag')
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['bag_0.mcap']
    assert info['compression_format'] == '' and info['compression_mode'] == ''
    assert info['starting_time']['nanoseconds_since_epoch'] == T0
    assert info['duration']['nanoseconds'] == 300 * 10_000_000
    with open(tmp_path / 'bag' / 'bag_0.mcap', 'rb') as fh:
        channels = {c.topic: c for c in make_reader(fh).get_summary().channels.values()}
    for entry in info['topics_with_message_count']:
        meta = entry['topic_metadata']
        assert entry['message_count'] == len(sent[meta['name']])
        channel = channels[meta['name']]
        # rosbags' DirectoryReader matches these exactly: they must be the same profiles
        assert yaml.safe_load(channel.metadata['offered_qos_profiles']) == (
            meta['offered_qos_profiles'])
        assert channel.metadata['topic_type_hash'] == meta['type_description_hash']
        assert meta['type_description_hash'] == wheel_type_hash(meta['type'])


def test_tf_decodes_to_the_links(tmp_path: Path) -> None:
    write_bag(tmp_path / 'bag', n=5)
    with AnyReader([tmp_path / 'bag'], default_typestore=STORE) as reader:
        conns = [c for c in reader.connections if c.topic in ('/tf', '/tf_static')]
        links = [(c.topic, reader.deserialize(raw, c.msgtype).transforms)
                 for c, _t, raw in reader.messages(connections=conns)]
    assert [(t, len(x)) for t, x in links][:2] == [('/tf_static', 1), ('/tf', 1)]
    static = links[0][1][0]
    assert (static.header.frame_id, static.child_frame_id) == ('base_link', 'laser')
    xs = [x[0].transform.translation.x for t, x in links if t == '/tf']
    np.testing.assert_allclose(xs, 0.01 * np.arange(5), rtol=0, atol=1e-15)
    assert all(x[0].header.frame_id == 'odom' for t, x in links if t == '/tf')


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_compression_options(tmp_path: Path, compression: str) -> None:
    sent = write_bag(tmp_path / 'bag', n=50, options=WriterOptions(compression=compression))
    with BagReader(tmp_path / 'bag') as bag:
        assert bag.summaries[0].compressions == {compression}
        assert by_topic(list(bag.messages())) == sent
        assert not bag.problems


def test_split_by_size_and_duration(tmp_path: Path) -> None:
    sent = write_bag(tmp_path / 'a', n=400, options=WriterOptions(chunk_size=2048,
                                                                  max_file_size=8000))
    files = read_metadata(tmp_path / 'a')['relative_file_paths']
    assert len(files) >= 3 and files[:2] == ['a_0.mcap', 'a_1.mcap']
    with AnyReader([tmp_path / 'a'], default_typestore=STORE) as reader:
        assert sum(1 for _ in reader.messages()) == sum(len(v) for v in sent.values())
    assert by_topic(read_all(tmp_path / 'a')) == sent
    write_bag(tmp_path / 'b', n=400, options=WriterOptions(max_file_duration=1.0))
    info = read_metadata(tmp_path / 'b')
    # 2 static + 3 per 10 ms over 0.01 .. 4.00 s: files [0, 1), [1, 2), [2, 3), [3, 4), [4]
    assert [f['message_count'] for f in info['files']] == [299, 300, 300, 300, 3]
    assert all(f['duration']['nanoseconds'] < 10**9 for f in info['files'])


# what the mcap library raises for a flipped byte in a chunk: a CRC mismatch when the chunk is
# stored as it is; a failed decompression when the flip breaks the compressed stream
CHUNK_DAMAGE = {'none': CRCValidationError, 'zstd': ZstdError, 'lz4': RuntimeError}


def chunk_messages(path: Path) -> list[list[tuple[str, int, bytes]]]:
    """Each chunk's messages (topic, log time, bytes), by the mcap library; None if damaged."""
    out = []
    with open(path, 'rb') as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            fh.seek(index.chunk_start_offset)
            chunk = next(StreamReader(fh, skip_magic=True, emit_chunks=True).records)
            try:
                records = breakup_chunk(chunk, validate_crc=True)
            except tuple(CHUNK_DAMAGE.values()):
                out.append(None)
                continue
            out.append([(summary.channels[r.channel_id].topic, r.log_time, r.data)
                        for r in records if isinstance(r, Message)])
    return out


@pytest.mark.parametrize('compression', sorted(CHUNK_DAMAGE))
def test_flipped_byte_in_a_chunk_is_detected(tmp_path: Path, compression: str) -> None:
    write_bag(tmp_path / 'bag', options=WriterOptions(chunk_size=4096, compression=compression))
    path = tmp_path / 'bag' / 'bag_0.mcap'
    with open(path, 'rb') as fh:
        chunk = make_reader(fh).get_summary().chunk_indexes[2]
    data = bytearray(path.read_bytes())
    data[chunk.chunk_start_offset + chunk.chunk_length - 3] ^= 0x10  # inside the chunk data
    path.write_bytes(bytes(data))
    with pytest.raises(CHUNK_DAMAGE[compression]):
        with open(path, 'rb') as fh:
            list(make_reader(fh, validate_crcs=True).iter_messages())
    chunks = chunk_messages(path)
    assert [c is None for c in chunks].count(True) == 1 and chunks[2] is None
    expected = sorted((m for c in chunks if c is not None for m in c), key=lambda m: m[1])
    with BagReader(tmp_path / 'bag') as bag:
        got = [(m.topic, m.log_time, m.data) for m in bag.messages()]
        # every message but the damaged chunk's, in log time order, and the loss reported
        assert sorted(got, key=lambda m: m[1]) == expected
        assert [m[1] for m in got] == sorted(m[1] for m in got)
        assert len(got) == bag.message_count - chunk_size_of(tmp_path / 'bag', 2)
        assert len(bag.problems) == 1 and 'chunk' in bag.problems[0], bag.problems


def chunk_size_of(bag: Path, i: int) -> int:
    """How many messages the summary says chunk ``i`` (in file order) holds."""
    with open(bag / f'{bag.name}_0.mcap', 'rb') as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        index = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)[i]
        count = 0
        for channel_id, offset in index.message_index_offsets.items():
            fh.seek(offset)
            record = next(StreamReader(fh, skip_magic=True).records)
            assert record.channel_id == channel_id
            count += len(record.records)
    return count


def test_a_damaged_chunk_outside_the_time_range_is_not_read(tmp_path: Path) -> None:
    """Chunks wholly before start_ns are dropped from their index, undecompressed."""
    write_bag(tmp_path / 'bag', options=WriterOptions(chunk_size=4096, compression='none'))
    path = tmp_path / 'bag' / 'bag_0.mcap'
    with open(path, 'rb') as fh:
        chunk = sorted(make_reader(fh).get_summary().chunk_indexes,
                       key=lambda c: c.message_start_time)[1]
    data = bytearray(path.read_bytes())
    data[chunk.chunk_start_offset + chunk.chunk_length - 3] ^= 0x10
    path.write_bytes(bytes(data))
    with open(path, 'rb') as fh:  # the mcap library on the same window: what to expect
        expected = [(c.topic, m.log_time, m.data) for _s, c, m in make_reader(
            fh, validate_crcs=True).iter_messages(starting_at=chunk.message_end_time + 1)]
    with BagReader(tmp_path / 'bag') as bag:
        got = [(m.topic, m.log_time, m.data)
               for m in bag.messages(start_ns=chunk.message_end_time + 1)]
        assert not bag.problems
        assert got == expected and got
        list(bag.messages())  # the whole file meets the damaged chunk
        assert len(bag.problems) == 1 and 'chunk' in bag.problems[0]


def test_flipped_byte_in_the_summary_is_detected(tmp_path: Path) -> None:
    write_bag(tmp_path / 'bag')
    path = tmp_path / 'bag' / 'bag_0.mcap'
    data = bytearray(path.read_bytes())
    data[-60] ^= 0x01
    path.write_bytes(bytes(data))
    with McapFile(path) as file:
        assert not file.info.indexed  # summary CRC mismatch: fell back to a scan


def truncated_copy(src: Path, dst: Path, fraction: float) -> Path:
    shutil.copytree(src, dst)
    path = dst / f'{src.name}_0.mcap'
    path.rename(dst / f'{dst.name}_0.mcap')
    path = dst / f'{dst.name}_0.mcap'
    (dst / 'metadata.yaml').unlink()
    data = path.read_bytes()
    path.write_bytes(data[:int(len(data) * fraction)])
    return path


@pytest.mark.parametrize('fraction', [0.3, 0.77])
def test_truncated_file_reads_as_a_prefix_and_repairs(tmp_path: Path, fraction: float) -> None:
    sent = write_bag(tmp_path / 'bag')
    truncated_copy(tmp_path / 'bag', tmp_path / 'cut', fraction)
    with BagReader(tmp_path / 'cut') as bag:
        got = by_topic(list(bag.messages()))
        assert any('truncated' in p for p in bag.problems)
    for topic, msgs in got.items():
        assert msgs == sent[topic][:len(msgs)]
    assert 0 < len(got['/value']) < len(sent['/value'])
    with pytest.raises(FileNotFoundError, match='metadata'):  # killed: no metadata.yaml
        AnyReader([tmp_path / 'cut']).open()
    shutil.copy(tmp_path / 'bag' / 'metadata.yaml', tmp_path / 'metadata.yaml')
    (tmp_path / 'cut' / 'metadata.yaml').write_text(
        (tmp_path / 'metadata.yaml').read_text().replace('bag_0.mcap', 'cut_0.mcap'))
    with pytest.raises(AnyReaderError, match='magic'):  # and no footer: rosbags refuses it
        AnyReader([tmp_path / 'cut']).open()
    (tmp_path / 'cut' / 'metadata.yaml').unlink()
    assert repair_main([str(tmp_path / 'cut')]) == 0
    assert (tmp_path / 'cut' / 'cut_0.mcap.broken').exists()
    with AnyReader([tmp_path / 'cut'], default_typestore=STORE) as reader:
        repaired: dict[str, list[bytes]] = {}
        for conn, _t, raw in reader.messages():
            repaired.setdefault(conn.topic, []).append(bytes(raw))
    assert repaired == got
    info = read_metadata(tmp_path / 'cut')
    assert info['message_count'] == sum(len(v) for v in got.values())
    with BagReader(tmp_path / 'cut') as bag:
        assert bag.summaries[0].indexed and not bag.problems


def test_repair_keeps_a_finished_bag(tmp_path: Path) -> None:
    write_bag(tmp_path / 'bag', n=20)
    before = (tmp_path / 'bag' / 'bag_0.mcap').read_bytes()
    report = repair_bag(tmp_path / 'bag')
    assert report.kept == ['bag_0.mcap'] and not report.rewritten
    assert (tmp_path / 'bag' / 'bag_0.mcap').read_bytes() == before


class FullDisk(io.RawIOBase):
    """A file that accepts ``room`` bytes, then fails with ENOSPC (as a full disk does)."""

    def __init__(self, path: Path, room: int) -> None:
        self.fh = open(path, 'wb')  # noqa: SIM115
        self.room = room

    def writable(self) -> bool:
        return True

    def write(self, data: bytes) -> int:
        if len(data) > self.room:
            self.fh.write(bytes(data[:self.room]))
            self.fh.flush()
            self.room = 0
            raise OSError(errno.ENOSPC, 'No space left on device')
        self.room -= len(data)
        return self.fh.write(data)

    def tell(self) -> int:
        return self.fh.tell()

    def close(self) -> None:
        self.fh.close()
        super().close()


def test_disk_full_gives_a_clear_error_and_a_readable_prefix(tmp_path: Path) -> None:
    bag = BagWriter(tmp_path / 'bag', WriterOptions(chunk_size=1024),
                    opener=lambda path, mode: FullDisk(path, 20_000))
    bag.open()
    bag.add_topic('/value', 'std_msgs/msg/Float64', RELIABLE)
    with pytest.raises(BagWriteError, match='disk is full.*bag_repair'):
        for i in range(100_000):
            bag.write('/value', T0 + i, float64(i))
    with pytest.raises(BagWriteError):
        bag.close()
    report = repair_bag(tmp_path / 'bag')
    values = [decode(m.data, 'std_msgs/msg/Float64').data for m in read_all(tmp_path / 'bag')]
    assert report.message_count == len(values) > 100
    assert values == list(range(len(values)))


def test_empty_bag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with BagWriter(tmp_path / 'bag') as bag:
        bag.add_topic('/value', 'std_msgs/msg/Float64', RELIABLE)
    info = read_metadata(tmp_path / 'bag')
    assert info['message_count'] == 0
    assert info['starting_time']['nanoseconds_since_epoch'] == NO_TIME
    with AnyReader([tmp_path / 'bag'], default_typestore=STORE) as reader:
        assert [c.topic for c in reader.connections] == ['/value']
    assert info_main([str(tmp_path / 'bag')]) == 0
    assert 'Count: 0' in capsys.readouterr().out


def test_bag_info_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    sent = write_bag(tmp_path / 'bag', n=30)
    assert info_main([str(tmp_path / 'bag')]) == 0
    out = capsys.readouterr().out
    assert f'Messages:          {sum(len(v) for v in sent.values())}' in out
    assert 'Duration:          0.300000000s' in out
    assert 'Chunk compression: zstd' in out
    assert 'Topic: /tf            | Type: tf2_msgs/msg/TFMessage | Count: 30 |' in out
    truncated_copy(tmp_path / 'bag', tmp_path / 'cut', 0.5)
    assert info_main([str(tmp_path / 'cut')]) == 1
    assert 'Problem:' in capsys.readouterr().out


def test_writer_refuses_an_existing_bag_and_bad_options(tmp_path: Path) -> None:
    write_bag(tmp_path / 'bag', n=1)
    with pytest.raises(BagWriteError, match='exists'):
        BagWriter(tmp_path / 'bag').open()
    with pytest.raises(ValueError, match='compression'):
        WriterOptions(compression='bz2')


def test_qos_yaml_parses_both_metadata_versions() -> None:
    v9 = qos_yaml.parse(qos_yaml.dump(LATCHED))
    v8 = qos_yaml.parse('- history: 3\n  depth: 0\n  reliability: 1\n  durability: 1\n'
                        '  deadline: {sec: 9223372036, nsec: 854775807}\n'
                        '  lifespan: {sec: 9223372036, nsec: 854775807}\n  liveliness: 1\n'
                        '  liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}\n'
                        '  avoid_ros_namespace_conventions: false')
    assert v8 == v9 == LATCHED
    assert qos_yaml.is_latched(v8) and qos_yaml.is_reliable(v8)
    assert not qos_yaml.is_latched(RELIABLE) and not qos_yaml.is_latched([])


def test_message_definition_is_the_ros2msg_text() -> None:
    text = message_definition('geometry_msgs/msg/TransformStamped')
    assert text.startswith('std_msgs/Header header\n')
    assert '\nMSG: builtin_interfaces/Time\n' in text


def test_a_bug_is_raised_not_reported_as_damage(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """A KeyError while reading chunks is a bug: raised, not listed as a damaged chunk."""
    write_bag(tmp_path / 'bag', n=20)

    def buggy(chunk: object, validate_crc: bool = False) -> list:
        raise KeyError('a bug')

    monkeypatch.setattr('mcap.reader.breakup_chunk', buggy)
    monkeypatch.setattr('planar_robot.bag.mcap_file.breakup_chunk', buggy)
    with BagReader(tmp_path / 'bag') as bag:
        with pytest.raises(KeyError, match='a bug'):
            list(bag.messages())
        assert not bag.problems


def test_chunks_close_where_the_mcap_writer_closes_them(tmp_path: Path) -> None:
    """chunk_size is the mcap Writer's own: the same chunks as the bare writer's."""
    raw = [float64(i) for i in range(500)]
    with BagWriter(tmp_path / 'bag', WriterOptions(chunk_size=2000, compression='none')) as bag:
        bag.add_topic('/value', 'std_msgs/msg/Float64', RELIABLE)
        for i, data in enumerate(raw):
            bag.write('/value', T0 + i, data)
    out = io.BytesIO()
    bare = McapWriter(out, chunk_size=2000, compression=CompressionType.NONE)
    bare.start(profile='ros2')
    schema = bare.register_schema('std_msgs/msg/Float64', 'ros2msg',
                                  message_definition('std_msgs/msg/Float64').encode())
    channel = bare.register_channel('/value', 'cdr', schema, {
        'offered_qos_profiles': qos_yaml.dump(RELIABLE),
        'topic_type_hash': wheel_type_hash('std_msgs/msg/Float64')})
    for i, data in enumerate(raw):
        bare.add_message(channel, T0 + i, data, T0 + i)
    bare.finish()

    def chunks(fh: object) -> list[tuple[int, int, int]]:
        summary = make_reader(fh).get_summary()
        return [(c.message_start_time, c.message_end_time, c.uncompressed_size)
                for c in summary.chunk_indexes]

    out.seek(0)
    with open(tmp_path / 'bag' / 'bag_0.mcap', 'rb') as fh:
        ours = chunks(fh)
    assert len(ours) > 3 and ours == chunks(out)


def test_an_old_chunk_is_closed_by_tick(tmp_path: Path) -> None:
    """A chunk older than chunk_interval reaches the file on tick() (crash-safe up to it)."""
    with BagWriter(tmp_path / 'bag', WriterOptions(chunk_interval=0.05)) as bag:
        bag.add_topic('/value', 'std_msgs/msg/Float64', RELIABLE)
        bag.write('/value', T0, float64(1.0))
        size = bag.size  # the header only: the message is in the open chunk
        assert not read_all(tmp_path / 'bag')
        wait_until(lambda: (bag.tick(), bag.size > size)[1], 5.0)
        path = tmp_path / 'bag' / 'bag_0.mcap'
        assert path.stat().st_size == bag.size  # on the file, not in a buffer
        messages = [m.data for m in BagReader(tmp_path / 'bag').open().messages()]
        assert messages == [float64(1.0)]  # a scan of the unfinished file reads it


def wait_until(predicate: Callable[[], bool], timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, 'condition not met in time'
        time.sleep(0.005)


def test_writing_an_unregistered_topic_names_it(tmp_path: Path) -> None:
    with BagWriter(tmp_path / 'bag') as bag:
        bag.add_topic('/value', 'std_msgs/msg/Float64', RELIABLE)
        with pytest.raises(BagWriteError, match="'/other' is not registered"):
            bag.write('/other', T0, float64(1.0))
        with pytest.raises(BagWriteError, match="'/value' is registered already"):
            bag.add_topic('/value', 'std_msgs/msg/Float64', RELIABLE)
        with pytest.raises(TypeError):  # publish time is keyword-only
            bag.write('/value', T0, float64(1.0), T0)  # type: ignore[misc]
        bag.write('/value', T0, float64(2.0), publish_time_ns=T0 - 5)
    with open(tmp_path / 'bag' / 'bag_0.mcap', 'rb') as fh:
        (_, _, message), = make_reader(fh).iter_messages()
    assert (message.log_time, message.publish_time) == (T0, T0 - 5)


def test_reader_must_be_open(tmp_path: Path) -> None:
    write_bag(tmp_path / 'bag', n=5)
    reader = BagReader(tmp_path / 'bag')
    for use in (lambda: reader.topics, lambda: reader.message_count,
                lambda: list(reader.messages())):
        with pytest.raises(BagReadError, match='not open'):
            use()
    with reader.open() as bag:  # open, then with: each file once
        assert bag.message_count == len(list(bag.messages())) == 2 + 3 * 5
    with pytest.raises(BagReadError, match='not open'):  # closed again
        list(reader.messages())


def test_time_range_is_half_open_as_the_mcap_reader(tmp_path: Path) -> None:
    write_bag(tmp_path / 'bag', n=100)
    start, stop = T0 + 20 * 10_000_000, T0 + 60 * 10_000_000
    with open(tmp_path / 'bag' / 'bag_0.mcap', 'rb') as fh:
        expected = [(c.topic, m.log_time, m.data) for _s, c, m in make_reader(fh).iter_messages(
            ['/value', '/tf'], starting_at=start, ending_before=stop)]
    with BagReader(tmp_path / 'bag') as bag:
        got = [(m.topic, m.log_time, m.data)
               for m in bag.messages(['/value', '/tf'], start_ns=start, stop_ns=stop)]
    assert got == expected
    assert len(got) == 2 * 40 and got[0][1] == start and got[-1][1] == stop - 10_000_000


def test_metadata_newer_than_version_9_is_refused(tmp_path: Path) -> None:
    write_bag(tmp_path / 'bag', n=5)
    path = tmp_path / 'bag' / 'metadata.yaml'
    path.write_text(path.read_text().replace('version: 9', 'version: 10'))
    with pytest.raises(ValueError, match='version 10 is newer than 9'):
        read_metadata(tmp_path / 'bag')
    with BagReader(tmp_path / 'bag') as bag:  # the MCAP files are still read
        assert any('version 10' in n for n in bag.notes)
        assert bag.message_count == 2 + 3 * 5


def rosbags_qos(profile: qos_yaml.QosDict) -> Qos:
    """The same profile as rosbags' Qos."""
    def t(d: qos_yaml.QosTimeDict) -> QosTime:
        return QosTime(d['sec'], d['nsec'])

    return Qos(QosHistory[profile['history'].upper()], profile['depth'],
               QosReliability[profile['reliability'].upper()],
               QosDurability[profile['durability'].upper()], t(profile['deadline']),
               t(profile['lifespan']), QosLiveliness[profile['liveliness'].upper()],
               t(profile['liveliness_lease_duration']),
               profile['avoid_ros_namespace_conventions'])


def test_metadata_yaml_is_what_rosbags_writes(tmp_path: Path) -> None:
    """Golden: rosbags' own Writer(version=9) for the same topics, QoS and messages."""
    topics = [('/value', 'std_msgs/msg/Float64', RELIABLE),
              ('/tf_static', TF_TYPE, LATCHED + RELIABLE),  # two publishers
              ('/quiet', 'std_msgs/msg/String', [])]  # no profile, no message
    messages = [('/value', T0 + 5, float64(1.0)), ('/tf_static', T0 + 7, transform_to_tf(
        link('base_link', 'laser', 0.2, T0))), ('/value', T0 + 11, float64(2.0))]
    with BagWriter(tmp_path / 'ours') as bag:
        for name, msgtype, qos in topics:
            bag.add_topic(name, msgtype, qos)
        for name, t, data in messages:
            bag.write(name, t, data)
    with RosbagsWriter(tmp_path / 'theirs', version=9,
                       storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {name: writer.add_connection(name, msgtype, typestore=STORE,
                                             offered_qos_profiles=[rosbags_qos(q) for q in qos])
                 for name, msgtype, qos in topics}
        for name, t, data in messages:
            writer.write(conns[name], t, data)
    ours = yaml.safe_load((tmp_path / 'ours' / 'metadata.yaml').read_text())
    theirs = yaml.safe_load((tmp_path / 'theirs' / 'metadata.yaml').read_text())
    ours, theirs = ours['rosbag2_bagfile_information'], theirs['rosbag2_bagfile_information']
    # What differs on purpose: rosbag2's file naming (DIR_0.mcap, as `ros2 bag record`),
    # rosbags' distro string, and our recorder tag in custom_data.
    assert ours.pop('relative_file_paths') == ['ours_0.mcap']
    assert theirs.pop('relative_file_paths') == ['theirs.mcap']
    assert [f.pop('path') for f in ours['files']] == ['ours_0.mcap']
    assert [f.pop('path') for f in theirs['files']] == ['theirs.mcap']
    assert (ours.pop('ros_distro'), theirs.pop('ros_distro')) == ('jazzy', 'rosbags')
    assert ours == theirs
    assert ours['topics_with_message_count'][2]['topic_metadata']['offered_qos_profiles'] == []
    for name in ('ours', 'theirs'):  # the channels' QoS text: [] for none, as rosbags
        with open(next((tmp_path / name).glob('*.mcap')), 'rb') as fh:
            channels = {c.topic: c.metadata for c in make_reader(fh).get_summary().channels
                        .values()}
        assert channels['/quiet']['offered_qos_profiles'] == '[]'
        assert yaml.safe_load(channels['/tf_static']['offered_qos_profiles']) == (
            LATCHED + RELIABLE)
