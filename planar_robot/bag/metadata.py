"""rosbag2 ``metadata.yaml`` (format version 9, as Jazzy writes it) for MCAP bag directories."""

from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path
from typing import Any

import yaml

from planar_robot.bag import qos_yaml
from planar_robot.bag.types import MESSAGE_ENCODING

VERSION = 9
STORAGE_ID = 'mcap'
ROS_DISTRO = 'jazzy'
METADATA_FILE = 'metadata.yaml'
NO_TIME = 2**63 - 1
"""rosbag2's starting time of a bag without messages (time_point::max)."""


@dataclass
class TopicInfo:
    """One recorded topic: name, type, offered QoS (rosbag2 dicts), type hash, message count."""

    name: str
    type: str
    offered_qos: list[qos_yaml.QosDict] = field(default_factory=list)
    type_hash: str = ''
    count: int = 0
    serialization_format: str = MESSAGE_ENCODING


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
        self.start_ns = min(self.start_ns, log_time_ns)
        self.end_ns = max(self.end_ns, log_time_ns)


def _time_fields(start_ns: int, end_ns: int, count: int) -> dict[str, Any]:
    if not count:
        return {'starting_time': {'nanoseconds_since_epoch': NO_TIME},
                'duration': {'nanoseconds': 0}}
    return {'starting_time': {'nanoseconds_since_epoch': int(start_ns)},
            'duration': {'nanoseconds': int(end_ns - start_ns)}}


def bag_information(topics: list[TopicInfo], files: list[FileInfo],
                    custom_data: dict[str, str] | None = None) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping (also the MCAP ``rosbag2`` metadata record).

    Compression fields stay empty: MCAP chunk compression is a storage detail, as in rosbag2.
    """
    count = sum(f.count for f in files)
    start = min((f.start_ns for f in files if f.count), default=NO_TIME)
    end = max((f.end_ns for f in files if f.count), default=0)
    times = _time_fields(start, end, count)
    return {
        'version': VERSION,
        'storage_identifier': STORAGE_ID,
        'duration': times['duration'],
        'starting_time': times['starting_time'],
        'message_count': count,
        'topics_with_message_count': [
            {
                'topic_metadata': {
                    'name': t.name,
                    'type': t.type,
                    'serialization_format': t.serialization_format,
                    'offered_qos_profiles': [dict(p) for p in t.offered_qos],
                    'type_description_hash': t.type_hash,
                },
                'message_count': t.count,
            }
            for t in topics
        ],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f.path for f in files],
        'files': [
            {'path': f.path, **_time_fields(f.start_ns, f.end_ns, f.count),
             'message_count': f.count}
            for f in files
        ],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ROS_DISTRO,
    }


def dump_information(info: dict[str, Any]) -> str:
    """YAML text of a ``rosbag2_bagfile_information`` mapping."""
    return yaml.safe_dump(info, default_flow_style=False, sort_keys=False)


def write_metadata(bag_dir: Path, info: dict[str, Any]) -> Path:
    """Write ``bag_dir/metadata.yaml`` atomically (temp file, fsync, rename); return its path."""
    path = Path(bag_dir) / METADATA_FILE
    tmp = path.with_suffix('.yaml.tmp')
    with open(tmp, 'w', encoding='utf-8') as fh:
        fh.write(dump_information({'rosbag2_bagfile_information': info}))
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return path


def read_metadata(bag_dir: Path) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of ``bag_dir/metadata.yaml``.

    Raises ``FileNotFoundError`` without one, ``ValueError`` when it is not rosbag2 metadata.
    """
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
    return data['rosbag2_bagfile_information']
