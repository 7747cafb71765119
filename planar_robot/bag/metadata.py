"""rosbag2 ``metadata.yaml`` (format version 9, as Jazzy writes it) for MCAP bag directories.

What rosbags' ``Writer(version=9)`` writes (a golden test holds them together), plus what it
cannot do: per-file entries kept up to date as each file of a split bag closes, atomic writes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path
from typing import TYPE_CHECKING

import yaml

from planar_robot._typing import TIME_MAX_NS
from planar_robot.bag import qos_yaml
from planar_robot.msgtypes import MESSAGE_ENCODING, SCHEMA_ENCODING

if TYPE_CHECKING:  # at run time they would load rosbags' reader, which a recorder does not need
    from rosbags.rosbag2.metadata import Duration, FileInformation, StartingTime
    from rosbags.rosbag2.metadata import Metadata as BagInformation

VERSION = 9
STORAGE_ID = 'mcap'
ROS_DISTRO = 'jazzy'
METADATA_FILE = 'metadata.yaml'
NO_TIME = TIME_MAX_NS
"""rosbag2's starting time of a bag without messages (time_point::max)."""


@dataclass
class TopicInfo:
    """One topic of a bag: name, type, offered QoS (rosbag2 dicts), type hash, message count."""

    name: str
    type: str
    offered_qos: list[qos_yaml.QosDict] = field(default_factory=list)
    type_hash: str = ''
    count: int = 0
    serialization_format: str = MESSAGE_ENCODING
    schema_encoding: str = SCHEMA_ENCODING


@dataclass
class FileInfo:
    """One storage file of a bag: its name in the directory, log time range (ns) and count."""

    path: str
    start_ns: int = NO_TIME
    end_ns: int = 0
    count: int = 0

    def add(self, log_time_ns: int) -> None:
        """Account one message logged at ``log_time_ns``."""
        self.count += 1
        if log_time_ns < self.start_ns:
            self.start_ns = log_time_ns
        if log_time_ns > self.end_ns:
            self.end_ns = log_time_ns


def _span(start_ns: int, end_ns: int, count: int) -> tuple[StartingTime, Duration]:
    if not count:
        return {'nanoseconds_since_epoch': NO_TIME}, {'nanoseconds': 0}
    return {'nanoseconds_since_epoch': int(start_ns)}, {'nanoseconds': int(end_ns - start_ns)}


def bag_information(topics: list[TopicInfo], files: list[FileInfo],
                    custom_data: dict[str, str] | None = None) -> BagInformation:
    """The ``rosbag2_bagfile_information`` mapping (also the MCAP ``rosbag2`` metadata record)."""
    count = sum(f.count for f in files)
    start = min((f.start_ns for f in files if f.count), default=NO_TIME)
    end = max((f.end_ns for f in files if f.count), default=0)
    starting_time, duration = _span(start, end, count)
    file_entries: list[FileInformation] = []
    for f in files:
        f_start, f_duration = _span(f.start_ns, f.end_ns, f.count)
        file_entries.append({'path': f.path, 'starting_time': f_start, 'duration': f_duration,
                             'message_count': f.count})
    return {
        'version': VERSION,
        'storage_identifier': STORAGE_ID,
        'duration': duration,
        'starting_time': starting_time,
        'message_count': count,
        'topics_with_message_count': [
            {
                'topic_metadata': {
                    'name': t.name,
                    'type': t.type,
                    'serialization_format': t.serialization_format,
                    'offered_qos_profiles': list(t.offered_qos),
                    'type_description_hash': t.type_hash,
                },
                'message_count': t.count,
            }
            for t in topics
        ],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f.path for f in files],
        'files': file_entries,
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ROS_DISTRO,
    }


def dump_information(info: BagInformation) -> str:
    """YAML text of a ``rosbag2_bagfile_information`` mapping."""
    return yaml.safe_dump(dict(info), default_flow_style=False, sort_keys=False)


def write_metadata(bag_dir: Path, info: BagInformation) -> Path:
    """Write ``bag_dir/metadata.yaml`` atomically (temp file, fsync, rename); return its path."""
    path = Path(bag_dir) / METADATA_FILE
    tmp = path.with_suffix('.yaml.tmp')
    text = yaml.safe_dump({'rosbag2_bagfile_information': dict(info)},
                          default_flow_style=False, sort_keys=False)
    with open(tmp, 'w', encoding='utf-8') as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return path


def read_metadata(bag_dir: Path) -> BagInformation:
    """``bag_dir/metadata.yaml``; ``FileNotFoundError``, ``ValueError`` (not rosbag2, or > 9)."""
    path = Path(bag_dir) / METADATA_FILE
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except yaml.YAMLError as exc:
        where = getattr(exc, 'problem_mark', None)
        line = f' (line {where.line + 1})' if where is not None else ''
        raise ValueError(f'{path} is not YAML{line}') from None
    if not isinstance(data, dict) or not isinstance(
            data.get('rosbag2_bagfile_information'), dict):
        raise ValueError(f'{path} is not rosbag2 metadata (no rosbag2_bagfile_information)')
    info = data['rosbag2_bagfile_information']
    version = info.get('version')
    if not isinstance(version, int) or isinstance(version, bool):
        raise ValueError(f'{path}: no integer version ({version!r})')
    if version > VERSION:
        raise ValueError(f'{path}: rosbag2 metadata version {version} is newer than '
                         f'{VERSION}, the newest this reader knows')
    return info
