"""Read MCAP bags (our own, ``ros2 bag record -s mcap``'s, lone files) robustly, in log time order.

A complete file is read through its summary (chunk index); a file without a valid summary
(killed recorder, truncated copy) is read sequentially with the mcap library's stream reader
up to its last complete chunk. Chunks that fail their CRC or decompression are skipped. What
could not be read is listed in ``BagReader.problems``, so callers can report it and fail.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
import heapq
from pathlib import Path
import re
import struct
from types import TracebackType
from typing import IO, Any
import zlib

from mcap.exceptions import EndOfFile, McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Footer, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.summary import Summary

from planar_robot.bag import metadata as meta
from planar_robot.bag import qos_yaml

MAGIC = b'\x89MCAP0\r\n'
FOOTER_TAIL = 8 + 4
"""Bytes after the summary CRC region: the footer's CRC field and the closing magic."""
EMPTY_FILE = 'empty file (0 B): nothing was written to it (its recorder killed at once?)'

# Everything a damaged file can make the mcap library (or a decompressor) raise.
READ_ERRORS: tuple[type[BaseException], ...] = (McapError, ValueError, struct.error, EOFError,
                                                 OSError, KeyError, UnicodeDecodeError)
try:
    import zstandard
    READ_ERRORS += (zstandard.ZstdError,)
except ImportError:  # pragma: no cover (mcap depends on zstandard)
    pass


class BagReadError(RuntimeError):
    """The path is not a readable bag (no MCAP file, not MCAP at all)."""


class EmptyFileError(BagReadError):
    """An ``.mcap`` file of 0 bytes: its recorder was killed before its first write."""


@dataclass
class BagTopic:
    """One topic of a bag, merged over its files."""

    name: str
    type: str
    offered_qos: list[qos_yaml.QosDict] = field(default_factory=list)
    count: int = 0
    message_encoding: str = 'cdr'
    schema_encoding: str = 'ros2msg'
    type_hash: str = ''


@dataclass(frozen=True)
class BagMessage:
    """One message read from a bag: topic, log and publish time (ns), serialized bytes."""

    topic: str
    log_time: int
    publish_time: int
    data: bytes


@dataclass
class FileSummary:
    """What one ``.mcap`` file holds, from its summary or from a scan of its readable part."""

    path: Path
    size: int
    indexed: bool
    """True when the file has a valid summary (finished writer); False when it was scanned."""
    compressions: set[str] = field(default_factory=set)
    chunk_count: int = 0
    counts: dict[int, int] = field(default_factory=dict)
    start_ns: int = meta.NO_TIME
    end_ns: int = 0
    readable_bytes: int = 0
    problems: list[str] = field(default_factory=list)
    """What is wrong with the file: truncation, damaged chunks, a missing summary."""

    @property
    def message_count(self) -> int:
        """Messages in the readable part of the file."""
        return sum(self.counts.values())


def bag_files(path: Path | str) -> list[Path]:
    """The ``.mcap`` files of a bag: a lone file, or a directory's files in recording order.

    A directory's order comes from its metadata.yaml when present, else from the ``_<i>``
    index in the file names.
    """
    path = Path(path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise BagReadError(f'{path}: no such bag (not a directory or .mcap file)')
    try:
        names = meta.read_metadata(path).get('relative_file_paths') or []
        listed = [path / Path(n).name for n in names if (path / Path(n).name).is_file()]
    except (OSError, ValueError):
        listed = []

    def index(p: Path) -> tuple[int, str]:
        m = re.search(r'_(\d+)\.mcap$', p.name)
        return (int(m.group(1)) if m else -1, p.name)

    extra = sorted((p for p in path.glob('*.mcap') if p not in listed), key=index)
    files = listed + extra
    if not files:
        raise BagReadError(f'{path}: no .mcap file in this bag directory')
    return files


def _verify_summary_crc(fh: IO[bytes], footer: Footer, size: int) -> bool:
    """True iff the footer's summary CRC is unset or matches the summary bytes."""
    if not footer.summary_crc or not footer.summary_start:
        return True
    fh.seek(footer.summary_start)
    region = fh.read(size - FOOTER_TAIL - footer.summary_start)
    return zlib.crc32(region) == footer.summary_crc


def _chunk_records(chunk: Chunk, validate_crcs: bool) -> list[Any]:
    """The records of a chunk; raises on truncation, decompression or CRC failure."""
    if not chunk.compression and len(chunk.data) != chunk.uncompressed_size:
        raise ValueError(f'chunk truncated ({len(chunk.data)} of {chunk.uncompressed_size} B)')
    return breakup_chunk(chunk, validate_crc=validate_crcs)


def _ns(t: int) -> str:
    return f'{t / 1e9:.3f} s'


class McapFile:
    """One ``.mcap`` file opened for reading; use as a context manager."""

    def __init__(self, path: Path | str, validate_crcs: bool = True) -> None:
        self.path = Path(path)
        self.validate_crcs = validate_crcs
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self._fh: IO[bytes] | None = None
        self._summary: Summary | None = None
        self.info: FileSummary | None = None

    def __enter__(self) -> McapFile:
        """Open; return self."""
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        """Close."""
        self.close()

    def close(self) -> None:
        """Close the file."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def open(self) -> FileSummary:
        """Open the file and learn its channels and counts (summary, or a scan); return them."""
        try:
            self._fh = open(self.path, 'rb')  # noqa: SIM115 (closed in close())
        except OSError as exc:
            raise BagReadError(f'{self.path}: {exc.strerror}') from exc
        size = self.path.stat().st_size
        if size == 0:
            self.close()
            raise EmptyFileError(f'{self.path}: {EMPTY_FILE}')
        if self._fh.read(len(MAGIC)) != MAGIC:
            self.close()
            raise BagReadError(f'{self.path}: not an MCAP file (bad magic)')
        summary = self._read_summary(size)
        if summary is not None:
            self._summary = summary
            self.info = self._info_from_summary(summary, size)
        else:
            self.info = self._scan(size)
        return self.info

    # -- summary -----------------------------------------------------------------------------
    def _read_summary(self, size: int) -> Summary | None:
        fh = self._fh
        assert fh is not None
        try:
            fh.seek(size - len(MAGIC))
            if fh.read(len(MAGIC)) != MAGIC:
                return None
            fh.seek(0)
            reader = SeekingReader(fh)
            summary = reader.get_summary()
            fh.seek(size - len(MAGIC) - 29)
            footer = next(StreamReader(fh, skip_magic=True).records)
            if (summary is None or summary.statistics is None or not isinstance(footer, Footer)
                    or not _verify_summary_crc(fh, footer, size)):
                return None
            for index in summary.metadata_indexes:
                fh.seek(index.offset)
                record = next(StreamReader(fh, skip_magic=True).records)
                self.metadata[record.name] = dict(record.metadata)
        except READ_ERRORS:
            return None
        return summary

    def _info_from_summary(self, summary: Summary, size: int) -> FileSummary:
        stats = summary.statistics
        assert stats is not None
        self.schemas = dict(summary.schemas)
        self.channels = dict(summary.channels)
        info = FileSummary(self.path, size, indexed=True, readable_bytes=size,
                           chunk_count=len(summary.chunk_indexes),
                           counts=dict(stats.channel_message_counts))
        info.compressions = {c.compression or 'none' for c in summary.chunk_indexes}
        if stats.message_count:
            info.start_ns, info.end_ns = stats.message_start_time, stats.message_end_time
        return info

    # -- sequential scan ---------------------------------------------------------------------
    def _records(self, report: list[str]) -> Iterator[tuple[int, list[Any], Chunk | None]]:
        """``(message_start_time, records, chunk)`` per chunk or lone record, readable part only.

        Stops at the first framing error (truncation); skips chunks that fail their checks.
        Describes every loss in ``report``; ``self.readable_bytes`` ends at the last good record.
        """
        fh = self._fh
        assert fh is not None
        fh.seek(0)
        size = self.path.stat().st_size
        records = StreamReader(fh, emit_chunks=True, record_size_limit=size).records
        self.readable_bytes = len(MAGIC)
        while True:
            try:
                record = next(records)
            except StopIteration:
                return
            except READ_ERRORS as exc:
                cut = isinstance(exc, EndOfFile | struct.error)
                detail = '' if cut else f': {type(exc).__name__} {exc}'.rstrip()
                report.append(f'{self.path.name}: {"truncated" if cut else "damaged"} after '
                              f'byte {self.readable_bytes} of {size} '
                              f'({size - self.readable_bytes} B unreadable{detail})')
                return
            if isinstance(record, Chunk):
                try:
                    inner = _chunk_records(record, self.validate_crcs)
                except READ_ERRORS as exc:
                    report.append(f'{self.path.name}: chunk {_ns(record.message_start_time)}..'
                                  f'{_ns(record.message_end_time)} at byte '
                                  f'{self.readable_bytes} unreadable ({exc})')
                    self.readable_bytes = fh.tell()
                    continue
                self.readable_bytes = fh.tell()
                yield record.message_start_time, inner, record
            else:
                self.readable_bytes = fh.tell()
                if isinstance(record, Footer):
                    return
                yield (record.log_time if isinstance(record, Message) else 0), [record], None

    def _scan(self, size: int) -> FileSummary:
        info = FileSummary(self.path, size, indexed=False)
        for _start, records, chunk in self._records(info.problems):
            if chunk is not None:
                info.chunk_count += 1
                info.compressions.add(chunk.compression or 'none')
            for record in records:
                self._learn(record)
                if isinstance(record, Message):
                    info.counts[record.channel_id] = info.counts.get(record.channel_id, 0) + 1
                    info.start_ns = min(info.start_ns, record.log_time)
                    info.end_ns = max(info.end_ns, record.log_time)
        info.readable_bytes = self.readable_bytes
        if not info.problems:
            info.problems.append(f'{self.path.name}: unfinished (no summary: the recorder was '
                                 f'killed?); messages not yet in a complete chunk are lost')
        return info

    def _learn(self, record: Any) -> None:
        if isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Channel):
            self.channels[record.id] = record

    # -- messages ----------------------------------------------------------------------------
    def _indexed_chunks(self, report: list[str]) -> Iterator[tuple[int, list[Any]]]:
        fh = self._fh
        summary = self._summary
        assert fh is not None and summary is not None
        for index in sorted(summary.chunk_indexes, key=lambda c: c.message_start_time):
            try:
                fh.seek(index.chunk_start_offset)
                chunk = next(StreamReader(fh, skip_magic=True, emit_chunks=True).records)
                if not isinstance(chunk, Chunk):
                    raise ValueError(f'no chunk at byte {index.chunk_start_offset}')
                yield index.message_start_time, _chunk_records(chunk, self.validate_crcs)
            except READ_ERRORS as exc:
                report.append(f'{self.path.name}: chunk {_ns(index.message_start_time)}..'
                              f'{_ns(index.message_end_time)} at byte '
                              f'{index.chunk_start_offset} unreadable ({exc})')

    def messages(self, report: list[str], topics: Iterable[str] | None = None,
                 start_ns: int | None = None) -> Iterator[tuple[Channel, Message]]:
        """``(channel, message)`` in log time order from the readable chunks of the file."""
        wanted = None if topics is None else set(topics)
        if self._summary is not None and self._summary.chunk_indexes:
                chunks: Iterator[tuple[int, list[Any]]] = self._indexed_chunks(report)
        else:
            chunks = ((start, records) for start, records, _ in self._records(report))
        heap: list[tuple[int, int, Message]] = []
        seq = 0
        for chunk_start, records in chunks:
            while heap and heap[0][0] < chunk_start:
                _, _, message = heapq.heappop(heap)
                yield self.channels[message.channel_id], message
            for record in records:
                if not isinstance(record, Message):
                    self._learn(record)
                    continue
                channel = self.channels.get(record.channel_id)
                if channel is None:
                    continue
                if wanted is not None and channel.topic not in wanted:
                    continue
                if start_ns is not None and record.log_time < start_ns:
                    continue
                heapq.heappush(heap, (record.log_time, seq, record))
                seq += 1
        while heap:
            _, _, message = heapq.heappop(heap)
            yield self.channels[message.channel_id], message


class BagReader:
    """A bag (directory of ``.mcap`` files or a lone ``.mcap``) opened for reading.

    ``topics`` (name -> BagTopic) is known after opening. ``problems`` lists what could not be
    read (damaged or unfinished files at open, damaged chunks as ``messages()`` meets them);
    ``notes`` what is odd but harmless (a directory without metadata.yaml).
    """

    def __init__(self, path: Path | str, validate_crcs: bool = True) -> None:
        self.path = Path(path)
        self.validate_crcs = validate_crcs
        self.files: list[McapFile] = []
        self.summaries: list[FileSummary] = []
        self.topics: dict[str, BagTopic] = {}
        self.problems: list[str] = []
        self.notes: list[str] = []
        self.metadata: dict[str, Any] | None = None

    def __enter__(self) -> BagReader:
        """Open; return self."""
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        """Close."""
        self.close()

    def open(self) -> BagReader:
        """Open every file of the bag and merge their topics."""
        if self.path.is_dir():
            try:
                self.metadata = meta.read_metadata(self.path)
            except FileNotFoundError:
                self.notes.append(f'{self.path.name}: no metadata.yaml (bag_repair writes one)')
            except (OSError, ValueError) as exc:
                self.notes.append(f'{self.path.name}: unreadable metadata.yaml ({exc})')
        for path in bag_files(self.path):
            file = McapFile(path, self.validate_crcs)
            try:
                summary = file.open()
            except EmptyFileError:
                if not self.path.is_dir():
                    raise
                self.problems.append(f'{path.name}: {EMPTY_FILE}')
                continue  # the other files of the bag are still readable
            except BagReadError:
                self.close()
                raise
            self.files.append(file)
            self.summaries.append(summary)
            self.problems.extend(summary.problems)
            self._merge_topics(file, summary)
        return self

    def close(self) -> None:
        """Close every file."""
        for file in self.files:
            file.close()
        self.files.clear()

    def _merge_topics(self, file: McapFile, summary: FileSummary) -> None:
        for cid, channel in file.channels.items():
            schema = file.schemas.get(channel.schema_id)
            topic = self.topics.get(channel.topic)
            if topic is None:
                try:
                    qos = qos_yaml.parse(channel.metadata.get('offered_qos_profiles', ''))
                except (ValueError, TypeError, AttributeError) as exc:
                    self.notes.append(f'{channel.topic}: unreadable offered QoS ({exc})')
                    qos = []
                topic = BagTopic(channel.topic, schema.name if schema else '', qos,
                                 message_encoding=channel.message_encoding,
                                 schema_encoding=schema.encoding if schema else '',
                                 type_hash=channel.metadata.get('topic_type_hash', ''))
                self.topics[channel.topic] = topic
            topic.count += summary.counts.get(cid, 0)

    @property
    def message_count(self) -> int:
        """Messages in the readable part of the bag."""
        return sum(s.message_count for s in self.summaries)

    @property
    def start_ns(self) -> int:
        """Log time of the first readable message (``NO_TIME`` for an empty bag)."""
        return min((s.start_ns for s in self.summaries if s.message_count), default=meta.NO_TIME)

    @property
    def end_ns(self) -> int:
        """Log time of the last readable message."""
        return max((s.end_ns for s in self.summaries if s.message_count), default=0)

    def messages(self, topics: Iterable[str] | None = None,
                 start_ns: int | None = None) -> Iterator[BagMessage]:
        """Messages of ``topics`` (all by default) logged at/after ``start_ns``, in log time order.

        Files are read one after the other (a split bag's files follow each other in time).
        """
        wanted = None if topics is None else list(topics)
        for file in self.files:
            found: list[str] = []
            try:
                for channel, message in file.messages(found, wanted, start_ns):
                    yield BagMessage(channel.topic, message.log_time, message.publish_time,
                                     bytes(message.data))
            finally:
                self.problems.extend(p for p in found if p not in self.problems)


def read_all(path: Path | str, topics: Iterable[str] | None = None) -> list[BagMessage]:
    """Every readable message of a bag (convenience for tests and small bags)."""
    with BagReader(path) as bag:
        return list(bag.messages(topics))


__all__ = ['BagMessage', 'BagReadError', 'BagReader', 'BagTopic', 'EmptyFileError',
           'FileSummary', 'McapFile', 'bag_files', 'read_all']
