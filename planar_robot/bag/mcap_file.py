"""One ``.mcap`` file read robustly: through its summary, or scanned up to its damage.

A file without a valid summary (killed recorder, truncated copy) is read sequentially up to
its last complete chunk. Chunks that fail their CRC or decompression are skipped and reported.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
import copy
from dataclasses import dataclass, field
import heapq
from pathlib import Path
import struct
from types import TracebackType
from typing import IO, Any
import zlib

from mcap.exceptions import EndOfFile, McapError
from mcap.reader import FOOTER_SIZE, SeekingReader
from mcap.records import Channel, Chunk, ChunkIndex, Footer, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.summary import Summary
from mcap.writer import MCAP0_MAGIC as MAGIC

from planar_robot._typing import seconds
from planar_robot.bag import metadata as meta
from planar_robot.bag.errors import BagReadError, EmptyFileError

FOOTER_TAIL = 8 + 4
"""Bytes after the summary CRC region: the footer's CRC field and the closing magic."""
EMPTY_FILE = 'empty file (0 B): nothing was written to it (its recorder killed at once?)'

# What damaged bytes make the mcap library raise (CRCValidationError is a ValueError); not
# KeyError & co: those are bugs.
READ_ERRORS: tuple[type[BaseException], ...] = (McapError, ValueError, struct.error, EOFError,
                                                 OSError, UnicodeDecodeError)
# What a damaged compressed chunk makes zstandard and lz4.frame (a bare RuntimeError) raise:
# caught around chunk decompression only, or once a chunk check confirmed the damage.
DECOMPRESS_ERRORS: tuple[type[BaseException], ...] = (RuntimeError,)
try:
    import zstandard
    DECOMPRESS_ERRORS += (zstandard.ZstdError,)
except ImportError:  # pragma: no cover (mcap depends on zstandard)
    pass
CHUNK_ERRORS = READ_ERRORS + DECOMPRESS_ERRORS


@dataclass
class FileSummary:
    """What one ``.mcap`` file holds, from its summary or from a scan of its readable part."""

    path: Path
    size: int
    indexed: bool
    """True when the file has a valid summary; False when it was scanned."""
    compressions: set[str] = field(default_factory=set)
    chunk_count: int = 0
    counts: dict[int, int] = field(default_factory=dict)
    start_ns: int = meta.NO_TIME
    end_ns: int = 0
    problems: list[str] = field(default_factory=list)
    """What is wrong with the file: truncation, damaged chunks, a missing summary."""

    @property
    def message_count(self) -> int:
        """Messages in the readable part of the file."""
        return sum(self.counts.values())


def _verify_summary_crc(fh: IO[bytes], footer: Footer, size: int) -> bool:
    """True iff the footer's summary CRC is unset or matches the summary bytes."""
    if not footer.summary_crc or not footer.summary_start:
        return True
    fh.seek(footer.summary_start)
    region = fh.read(size - FOOTER_TAIL - footer.summary_start)
    return zlib.crc32(region) == footer.summary_crc


def _chunk_records(chunk: Chunk) -> list[Any]:
    """The records of a chunk; raises on truncation, decompression or CRC failure."""
    if not chunk.compression and len(chunk.data) != chunk.uncompressed_size:
        raise ValueError(f'chunk truncated ({len(chunk.data)} of {chunk.uncompressed_size} B)')
    return breakup_chunk(chunk, validate_crc=True)


def _in_range(start: int, end: int, start_ns: int | None, stop_ns: int | None) -> bool:
    """True iff log times ``start..end`` (inclusive) meet ``[start_ns, stop_ns)``."""
    return (start_ns is None or end >= start_ns) and (stop_ns is None or start < stop_ns)


class _IndexedReader(SeekingReader):
    """mcap's ``SeekingReader`` over a given summary: the file's, less its damaged chunks."""

    def __init__(self, stream: IO[bytes], summary: Summary) -> None:
        stream.seek(0)
        super().__init__(stream, validate_crcs=True)
        self._given = summary

    def get_summary(self) -> Summary:
        """The summary given (never re-read from the file)."""
        return self._given


class McapFile:
    """One ``.mcap`` file opened for reading; use as a context manager."""

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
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
        """The file's summary through mcap's reader, or None when it is missing or damaged."""
        fh = self._fh
        assert fh is not None
        try:
            fh.seek(size - len(MAGIC))
            if fh.read(len(MAGIC)) != MAGIC:
                return None
            fh.seek(0)
            summary = SeekingReader(fh).get_summary()
            fh.seek(size - len(MAGIC) - FOOTER_SIZE)
            footer = next(StreamReader(fh, skip_magic=True).records)
            if (summary is None or summary.statistics is None or not isinstance(footer, Footer)
                    or not _verify_summary_crc(fh, footer, size)):
                return None
        except READ_ERRORS:
            return None
        return summary

    def _info_from_summary(self, summary: Summary, size: int) -> FileSummary:
        stats = summary.statistics
        assert stats is not None
        self.schemas = dict(summary.schemas)
        self.channels = dict(summary.channels)
        info = FileSummary(self.path, size, indexed=True, chunk_count=len(summary.chunk_indexes),
                           counts=dict(stats.channel_message_counts))
        info.compressions = {c.compression or 'none' for c in summary.chunk_indexes}
        if stats.message_count:
            info.start_ns, info.end_ns = stats.message_start_time, stats.message_end_time
        return info

    # -- sequential scan ---------------------------------------------------------------------
    def _records(self, report: list[str], start_ns: int | None = None,
                 stop_ns: int | None = None) -> Iterator[tuple[int, list[Any], Chunk | None]]:
        """``(message_start_time, records, chunk)`` per chunk or lone record, readable part only.

        Stops at the first framing error (truncation); skips chunks that fail their checks,
        and, undecompressed, chunks wholly outside ``[start_ns, stop_ns)``. Describes every loss
        in ``report``.
        """
        fh = self._fh
        assert fh is not None
        fh.seek(0)
        size = self.path.stat().st_size
        records = StreamReader(fh, emit_chunks=True, record_size_limit=size).records
        readable = len(MAGIC)  # bytes up to the end of the last good record
        while True:
            try:
                record = next(records)
            except StopIteration:
                return
            except READ_ERRORS as exc:
                cut = isinstance(exc, EndOfFile | struct.error)
                detail = '' if cut else f': {type(exc).__name__} {exc}'.rstrip()
                report.append(f'{self.path.name}: {"truncated" if cut else "damaged"} after '
                              f'byte {readable} of {size} '
                              f'({size - readable} B unreadable{detail})')
                return
            at, readable = readable, fh.tell()
            if isinstance(record, Chunk):
                if not _in_range(record.message_start_time, record.message_end_time,
                                 start_ns, stop_ns):
                    continue
                try:
                    inner = _chunk_records(record)
                except CHUNK_ERRORS as exc:
                    report.append(self._chunk_problem(record, at, exc))
                    continue
                yield record.message_start_time, inner, record
            elif isinstance(record, Footer):
                return
            else:
                yield (record.log_time if isinstance(record, Message) else 0), [record], None

    def _chunk_problem(self, chunk: Chunk | ChunkIndex, at: int, why: BaseException) -> str:
        """The report line of a chunk at byte ``at`` that could not be read."""
        return (f'{self.path.name}: chunk {seconds(chunk.message_start_time)} s..'
                f'{seconds(chunk.message_end_time)} s at byte {at} unreadable ({why})')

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
        if not info.problems:
            info.problems.append(f'{self.path.name}: unfinished (no summary: the recorder was '
                                 f'killed?); messages not yet in a complete chunk are lost')
        return info

    def _learn(self, record: Any) -> None:
        if isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Channel):
            self.channels[record.id] = record

    def _scanned_messages(self, report: list[str], topics: set[str] | None,
                          start_ns: int | None, stop_ns: int | None,
                          ) -> Iterator[tuple[Channel, Message]]:
        """Messages of a file without a (valid) summary, merged into log time order.

        Not mcap's ``NonSeekingReader``: it sorts the whole file in memory and stops at the
        first damaged chunk. A heap holds what was read until no later chunk can come before it.
        """
        heap: list[tuple[int, int, Message]] = []
        seq = 0
        for chunk_start, records, _ in self._records(report, start_ns, stop_ns):
            while heap and heap[0][0] < chunk_start:
                message = heapq.heappop(heap)[2]
                yield self.channels[message.channel_id], message
            for record in records:
                if not isinstance(record, Message):
                    self._learn(record)
                    continue
                channel = self.channels.get(record.channel_id)
                if channel is None or (topics is not None and channel.topic not in topics):
                    continue
                if not _in_range(record.log_time, record.log_time, start_ns, stop_ns):
                    continue
                heapq.heappush(heap, (record.log_time, seq, record))
                seq += 1
        while heap:
            message = heapq.heappop(heap)[2]
            yield self.channels[message.channel_id], message

    # -- indexed reading ---------------------------------------------------------------------
    def _first_damaged_chunk(self, summary: Summary, topics: set[str] | None,
                             start_ns: int | None, stop_ns: int | None,
                             ) -> tuple[ChunkIndex, BaseException] | None:
        """The chunk mcap's reader failed on: the first bad one it would read, in its order."""
        fh = self._fh
        assert fh is not None
        wanted = None if topics is None else {
            cid for cid, ch in summary.channels.items() if ch.topic in topics}
        for index in sorted(summary.chunk_indexes,
                            key=lambda c: (c.message_start_time, c.chunk_start_offset)):
            if not _in_range(index.message_start_time, index.message_end_time,
                             start_ns, stop_ns):
                continue
            if wanted is not None and index.message_index_offsets and not (
                    wanted & set(index.message_index_offsets)):
                continue
            try:  # read, decompress and CRC-check it
                fh.seek(index.chunk_start_offset)
                chunk = next(StreamReader(fh, skip_magic=True, emit_chunks=True).records)
                if not isinstance(chunk, Chunk):
                    raise McapError(f'no chunk at byte {index.chunk_start_offset}')
                _chunk_records(chunk)
            except CHUNK_ERRORS as exc:
                return index, exc
        return None

    def _indexed_messages(self, report: list[str], topics: set[str] | None,
                          start_ns: int | None, stop_ns: int | None,
                          ) -> Iterator[tuple[Channel, Message]]:
        """Messages through mcap's ``SeekingReader.iter_messages(log_time_order=True)``.

        A damaged chunk stops its iteration: that chunk is found, reported, left out of the
        summary, and the iteration resumes where it stopped. An error no chunk check confirms
        is raised: a bug is not reported as damage.
        """
        fh = self._fh
        assert fh is not None and self._summary is not None
        summary = self._summary
        last_ns: int | None = None
        at_last = 0  # messages given with log time last_ns
        while True:
            skip = at_last
            resume = start_ns if last_ns is None else last_ns
            reader = _IndexedReader(fh, summary)
            try:
                for _schema, channel, message in reader.iter_messages(
                        topics, starting_at=resume, ending_before=stop_ns,
                        log_time_order=True):
                    if skip and message.log_time == last_ns:
                        skip -= 1
                        continue
                    skip = 0
                    if message.log_time == last_ns:
                        at_last += 1
                    else:
                        last_ns, at_last = message.log_time, 1
                    yield channel, message
                return
            except CHUNK_ERRORS:
                found = self._first_damaged_chunk(summary, topics, resume, stop_ns)
                if found is None:  # no chunk is damaged: not the file's fault, a bug
                    raise
                index, why = found
                report.append(self._chunk_problem(index, index.chunk_start_offset, why))
                summary = copy.copy(summary)
                summary.chunk_indexes = [c for c in summary.chunk_indexes if c is not index]

    def messages(self, report: list[str], topics: Iterable[str] | None = None,
                 start_ns: int | None = None, stop_ns: int | None = None,
                 ) -> Iterator[tuple[Channel, Message]]:
        """``(channel, message)`` logged in ``[start_ns, stop_ns)``, in order; losses to report."""
        if self._fh is None:
            raise BagReadError(f'{self.path} is not open')
        wanted = None if topics is None else set(topics)
        if self._summary is not None and self._summary.chunk_indexes:
            yield from self._indexed_messages(report, wanted, start_ns, stop_ns)
        else:
            yield from self._scanned_messages(report, wanted, start_ns, stop_ns)


__all__ = ['CHUNK_ERRORS', 'EMPTY_FILE', 'FileSummary', 'McapFile']
