"""Read MCAP bags (our own, ``ros2 bag record -s mcap``'s, lone files) robustly, in log time order.

What could not be read is listed in ``BagReader.problems``, so callers can report it and fail.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
import re
from types import TracebackType

from planar_robot.bag import metadata as meta
from planar_robot.bag import qos_yaml
from planar_robot.bag.errors import BagReadError, EmptyFileError
from planar_robot.bag.mcap_file import EMPTY_FILE, FileSummary, McapFile


@dataclass(frozen=True)
class BagMessage:
    """One message read from a bag: topic, log and publish time (ns), serialized bytes."""

    topic: str
    log_time: int
    publish_time: int
    data: bytes


def bag_files(path: Path | str) -> list[Path]:
    """The ``.mcap`` files of a bag in recording order (metadata.yaml's, else the ``_<i>``)."""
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

    files = listed + sorted((p for p in path.glob('*.mcap') if p not in listed), key=index)
    if not files:
        raise BagReadError(f'{path}: no .mcap file in this bag directory')
    return files


class BagReader:
    """A bag (directory of ``.mcap`` files or a lone ``.mcap``) opened for reading.

    ``problems``: what could not be read (at open, and as ``messages()`` meets it); ``notes``:
    what is odd but harmless. Properties and ``messages()`` raise ``BagReadError`` unless open.
    """

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self.files: list[McapFile] = []
        self._summaries: list[FileSummary] = []
        self._topics: dict[str, meta.TopicInfo] = {}
        self.problems: list[str] = []
        self.notes: list[str] = []
        self._open = False

    def __enter__(self) -> BagReader:
        """Open; return self."""
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        """Close."""
        self.close()

    def _check_open(self) -> None:
        """Raise ``BagReadError`` unless the bag is open."""
        if not self._open:
            raise BagReadError(f'bag {self.path} is not open (call open(), or use '
                               f'`with BagReader(path) as bag:`)')

    def open(self) -> BagReader:
        """Open every file of the bag and merge their topics (again: a no-op)."""
        if self._open:
            return self
        if self.path.is_dir():
            try:
                meta.read_metadata(self.path)
            except FileNotFoundError:
                self.notes.append(f'{self.path.name}: no metadata.yaml (bag_repair writes one)')
            except (OSError, ValueError) as exc:
                self.notes.append(f'{self.path.name}: unreadable metadata.yaml ({exc})')
        for path in bag_files(self.path):
            file = McapFile(path)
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
            self._summaries.append(summary)
            self.problems.extend(summary.problems)
            merge_topics(self._topics, file, summary.counts, self.notes)
        self._open = True
        return self

    def close(self) -> None:
        """Close every file."""
        for file in self.files:
            file.close()
        self.files.clear()
        self._open = False

    @property
    def topics(self) -> dict[str, meta.TopicInfo]:
        """Topic name -> its ``TopicInfo``, merged over the files."""
        self._check_open()
        return self._topics

    @property
    def summaries(self) -> list[FileSummary]:
        """What each readable file holds, in recording order."""
        self._check_open()
        return self._summaries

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

    def messages(self, topics: Iterable[str] | None = None, start_ns: int | None = None,
                 stop_ns: int | None = None) -> Iterator[BagMessage]:
        """Messages of ``topics`` (default all) logged in ``[start_ns, stop_ns)``, file by file."""
        self._check_open()
        wanted = None if topics is None else list(topics)
        for file in self.files:
            found: list[str] = []
            try:
                for channel, message in file.messages(found, wanted, start_ns, stop_ns):
                    data = message.data
                    yield BagMessage(channel.topic, message.log_time, message.publish_time,
                                     data if isinstance(data, bytes) else bytes(data))
            finally:
                self.problems.extend(p for p in found if p not in self.problems)


def merge_topics(topics: dict[str, meta.TopicInfo], file: McapFile, counts: dict[int, int],
                 notes: list[str]) -> None:
    """Add the channels of ``file`` to ``topics`` with their ``counts``; the first one wins.

    An unreadable offered QoS is noted in ``notes`` and taken as none.
    """
    for cid, channel in sorted(file.channels.items()):
        topic = topics.get(channel.topic)
        if topic is None:
            schema = file.schemas.get(channel.schema_id)
            try:
                qos = qos_yaml.parse(channel.metadata.get('offered_qos_profiles', ''))
            except ValueError as exc:
                notes.append(f'{channel.topic}: unreadable offered QoS ({exc})')
                qos = []
            topic = meta.TopicInfo(channel.topic, schema.name if schema else '', qos,
                                   channel.metadata.get('topic_type_hash', ''),
                                   serialization_format=channel.message_encoding,
                                   schema_encoding=schema.encoding if schema else '')
            topics[channel.topic] = topic
        topic.count += counts.get(cid, 0)


__all__ = ['BagMessage', 'BagReadError', 'BagReader', 'EmptyFileError', 'bag_files',
           'merge_topics']
