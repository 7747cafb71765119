"""Write rosbag2-compatible MCAP bag directories with the mcap library's Writer.

Layout as rosbag2 (Jazzy) writes it (``DIR/metadata.yaml``, ``DIR/DIR_<i>.mcap``). Unlike
rosbag2's, chunks carry CRCs and are closed by size *and* age, so a killed recorder leaves a
file readable up to its last complete chunk.
"""

from __future__ import annotations

from collections.abc import Callable
import contextlib
from dataclasses import dataclass
import errno
from io import BufferedWriter, RawIOBase
import os
from pathlib import Path
import time
from types import TracebackType
from typing import IO, TypeVar

from mcap.writer import CompressionType, Writer

from planar_robot.bag import metadata as meta
from planar_robot.bag import qos_yaml
from planar_robot.bag.errors import BagWriteError
from planar_robot.msgtypes import MESSAGE_ENCODING, SCHEMA_ENCODING, message_definition

PROFILE = 'ros2'
COMPRESSIONS = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                'none': CompressionType.NONE}

Opener = Callable[[Path, str], IO[bytes]]
T = TypeVar('T')


@dataclass(frozen=True)
class WriterOptions:
    """How to write: chunk compression, chunk bounds, optional split of the bag into files."""

    compression: str = 'zstd'
    chunk_size: int = 768 * 1024
    """Close a chunk once more than this many uncompressed bytes are in it (mcap's own rule)."""
    chunk_interval: float = 0.5
    """Close a chunk once it is this old (s), so a crash loses at most that much."""
    max_file_size: int = 0
    """Split: start a new file once the current one has this many bytes (0: never)."""
    max_file_duration: float = 0.0
    """Split: start a new file once it spans this much log time (s) (0: never)."""

    def __post_init__(self) -> None:
        """Validate the options (``ValueError`` names the bad one)."""
        if self.compression not in COMPRESSIONS:
            raise ValueError(f'compression must be one of {sorted(COMPRESSIONS)}, '
                             f'not {self.compression!r}')
        if self.chunk_size <= 0 or self.chunk_interval <= 0:
            raise ValueError('chunk_size and chunk_interval must be > 0')
        if self.max_file_size < 0 or self.max_file_duration < 0:
            raise ValueError('max_file_size and max_file_duration must be >= 0')


class _CountingStream:
    """The stream under the mcap Writer: counts what reaches it (its size, without a seek).

    The mcap Writer writes only when it closes a chunk (or the header and summary), so a change
    of ``position`` across ``add_message`` says that it closed the chunk by size.
    """

    def __init__(self, raw: IO[bytes]) -> None:
        self.inner: IO[bytes] = BufferedWriter(raw) if isinstance(raw, RawIOBase) else raw
        self.position = 0

    def write(self, data: bytes | memoryview) -> int:
        written = self.inner.write(data)
        self.position += len(data)
        return written

    def tell(self) -> int:
        """Bytes written so far (the file is written from its start, never seeked)."""
        return self.position

    def flush(self) -> None:
        self.inner.flush()

    def sync(self) -> None:
        """Flush, then fsync when the stream is a real file."""
        self.inner.flush()
        fileno = getattr(self.inner, 'fileno', None)
        if fileno is not None:
            try:
                fd = fileno()
            except OSError:  # io.UnsupportedOperation: an in-memory stream has no file
                return
            os.fsync(fd)

    def close(self) -> None:
        self.inner.close()


class _File:
    """One open ``.mcap`` file of the bag."""

    def __init__(self, path: Path, options: WriterOptions, opener: Opener) -> None:
        self.path = path
        self.info = meta.FileInfo(path.name)
        self.stream = _CountingStream(opener(path, 'xb'))
        self.mcap = Writer(self.stream, chunk_size=options.chunk_size,  # type: ignore[arg-type]
                           compression=COMPRESSIONS[options.compression], enable_crcs=True)
        self.mcap.start(profile=PROFILE, library='planar_robot bag_record')
        self.schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self.chunk_open = False
        """True while the mcap Writer holds messages in a chunk it has not written yet."""
        self.chunk_since = 0.0
        """``time.monotonic()`` of the first message of the open chunk."""

    def add_topic(self, topic: meta.TopicInfo) -> None:
        if topic.type not in self.schemas:
            self.schemas[topic.type] = self.mcap.register_schema(
                topic.type, SCHEMA_ENCODING, message_definition(topic.type).encode())
        self.channels[topic.name] = self.mcap.register_channel(
            topic.name, MESSAGE_ENCODING, self.schemas[topic.type],
            {'offered_qos_profiles': qos_yaml.dump(topic.offered_qos),
             'topic_type_hash': topic.type_hash})

    def size(self) -> int:
        return self.stream.position

    def close(self, info: meta.BagInformation) -> None:
        try:
            self.mcap.add_metadata('rosbag2', {
                'serialized_metadata': meta.dump_information(info)})
            self.mcap.finish()
            self.stream.sync()
        finally:
            self.stream.close()


class BagWriter:
    """A bag directory being written; use as a context manager.

    >>> with BagWriter(path) as bag:
    ...     bag.add_topic('/chatter', 'std_msgs/msg/String', offered_qos)
    ...     bag.write('/chatter', log_time_ns, cdr_bytes)
    """

    def __init__(self, bag_dir: Path | str, options: WriterOptions | None = None,
                 custom_data: dict[str, str] | None = None, opener: Opener = open) -> None:
        self.path = Path(bag_dir)
        self._opener = opener
        self.options = options or WriterOptions()
        self.custom_data = dict(custom_data or {})
        self.topics: dict[str, meta.TopicInfo] = {}
        self.files: list[meta.FileInfo] = []
        self._file: _File | None = None
        self._closed_size = 0
        self._broken: BagWriteError | None = None
        self._split_size = self.options.max_file_size
        self._split_ns = int(self.options.max_file_duration * 1e9)

    # -- lifecycle ---------------------------------------------------------------------------
    def open(self) -> BagWriter:
        """Create the bag directory (it must not exist, or be empty) and its first file."""
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise BagWriteError(f'{self.path} exists already and is not an empty directory')
        self.path.mkdir(parents=True, exist_ok=True)
        self._open_file()
        return self

    def __enter__(self) -> BagWriter:
        """Open; return self."""
        return self.open()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        """Close."""
        self.close()

    @property
    def message_count(self) -> int:
        """Messages accepted so far."""
        return sum(f.count for f in self.files)

    @property
    def size(self) -> int:
        """Bytes in the bag's files so far."""
        return self._closed_size + (self._file.size() if self._file else 0)

    def information(self) -> meta.BagInformation:
        """The current ``rosbag2_bagfile_information`` of the bag."""
        return meta.bag_information(list(self.topics.values()), self.files, self.custom_data)

    def close(self) -> None:
        """Finish the open file (summary, CRCs, ``rosbag2`` record) and write metadata.yaml.

        Raises ``BagWriteError`` when the disk refuses; what was flushed before stays readable.
        """
        file, self._file = self._file, None
        if file is None:
            return
        if self._broken is not None:
            with contextlib.suppress(OSError):  # the disk that broke the bag: said already
                file.stream.close()
            raise self._broken
        self._finish(file)

    # -- writing -----------------------------------------------------------------------------
    def add_topic(self, name: str, msgtype: str, offered_qos: list[qos_yaml.QosDict], *,
                  type_hash: str = '') -> meta.TopicInfo:
        """Register ``name`` (a channel in every file from now on); return its TopicInfo.

        ``type_hash`` defaults to the definition's. Raises ``UnknownTypeError`` when no
        definition of ``msgtype`` is known, ``BagWriteError`` when ``name`` is registered.
        """
        if name in self.topics:
            raise BagWriteError(f'topic {name!r} is registered already in bag {self.path}')
        if not type_hash:
            from planar_robot.msgtypes import type_hash as rihs01
            type_hash = rihs01(msgtype)
        topic = meta.TopicInfo(name, msgtype, list(offered_qos), type_hash)
        file = self._require_file()
        self._guard(lambda: file.add_topic(topic))
        self.topics[name] = topic
        return topic

    def write(self, topic: str, log_time_ns: int, data: bytes | memoryview, *,
              publish_time_ns: int | None = None) -> None:
        """Append a message of a registered ``topic``; ``BagWriteError`` (unknown topic, disk)."""
        file = self._file
        if file is None or self._broken is not None:
            file = self._require_file()
        if (self._split_size or self._split_ns) and self._should_split(file, log_time_ns):
            self._finish(file)
            file = self._open_file()
        channel = file.channels.get(topic)
        if channel is None:
            raise BagWriteError(f'topic {topic!r} is not registered in bag {self.path} '
                                f'(call add_topic first)')
        if not file.chunk_open:
            file.chunk_open = True
            file.chunk_since = time.monotonic()
        position = file.stream.position
        payload = data if isinstance(data, bytes) else bytes(data)
        try:
            file.mcap.add_message(channel, log_time_ns, payload,
                                  log_time_ns if publish_time_ns is None else publish_time_ns)
        except OSError as exc:
            raise self._failed(exc) from exc
        if file.stream.position != position:
            file.chunk_open = False  # the mcap Writer closed the chunk by size
        file.info.add(log_time_ns)
        self.topics[topic].count += 1

    def tick(self) -> None:
        """Close the open chunk when it is older than ``chunk_interval``; call it periodically."""
        file = self._file
        if file is not None and file.chunk_open and (
                time.monotonic() - file.chunk_since >= self.options.chunk_interval):
            self.flush()

    def flush(self) -> None:
        """Close the open chunk and hand everything written to the OS."""
        file = self._require_file()
        self._guard(file.mcap.flush)
        file.chunk_open = False

    # -- internals ---------------------------------------------------------------------------
    def _require_file(self) -> _File:
        if self._broken is not None:
            raise self._broken
        if self._file is None:
            raise BagWriteError(f'bag {self.path} is not open')
        return self._file

    def _failed(self, exc: OSError) -> BagWriteError:
        """Mark the bag broken by ``exc`` (the disk refused); the error to raise."""
        reason = 'the disk is full' if exc.errno == errno.ENOSPC else (
            exc.strerror or str(exc))
        self._broken = BagWriteError(
            f'cannot write bag {self.path}: {reason}; what was written before is '
            f'readable up to its last complete chunk (run `bag_repair {self.path}`)')
        return self._broken

    def _guard(self, action: Callable[[], T]) -> T:
        """Run ``action``; an ``OSError`` breaks the bag and is raised as ``BagWriteError``."""
        try:
            return action()
        except OSError as exc:
            raise self._failed(exc) from exc

    def _open_file(self) -> _File:
        path = self.path / f'{self.path.name}_{len(self.files)}.mcap'
        file = self._guard(lambda: _File(path, self.options, self._opener))
        self._file = file
        self.files.append(file.info)
        for topic in self.topics.values():
            self._guard(lambda t=topic: file.add_topic(t))
        return file

    def _should_split(self, file: _File, log_time_ns: int) -> bool:
        if not file.info.count:
            return False
        if self._split_size and file.size() >= self._split_size:
            return True
        return bool(self._split_ns) and log_time_ns - file.info.start_ns >= self._split_ns

    def _finish(self, file: _File) -> None:
        """Close ``file`` (summary, ``rosbag2`` record) and write metadata.yaml."""
        self._guard(lambda: file.close(self.information()))
        self._closed_size += file.size()
        self._guard(lambda: meta.write_metadata(self.path, self.information()))
