"""Repair a bag left by a killed recorder: a proper summary for each file, a new metadata.yaml.

A file without a valid summary is rewritten from its complete, intact chunks (the original
kept as ``<file>.broken`` unless asked otherwise); metadata.yaml is rebuilt from the files.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path

from mcap.writer import Writer

from planar_robot.bag import metadata as meta
from planar_robot.bag.errors import BagReadError, EmptyFileError
from planar_robot.bag.mcap_file import EMPTY_FILE, McapFile
from planar_robot.bag.reader import bag_files, merge_topics
from planar_robot.bag.writer import COMPRESSIONS, PROFILE


@dataclass
class RepairReport:
    """What a repair did, file by file."""

    bag: Path
    rewritten: list[str] = field(default_factory=list)
    kept: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    message_count: int = 0
    metadata_path: Path | None = None


def _rewrite(file: McapFile | None, out_path: Path, compression: str) -> None:
    """Write the readable messages of ``file`` (None: a 0-byte one) into a finished MCAP."""
    with open(out_path, 'xb') as stream:
        writer = Writer(stream, compression=COMPRESSIONS[compression], enable_crcs=True)
        writer.start(profile=PROFILE, library='planar_robot bag_repair')
        if file is not None:
            schema_ids = {sid: writer.register_schema(s.name, s.encoding, s.data)
                          for sid, s in sorted(file.schemas.items())}
            channel_ids = {cid: writer.register_channel(
                c.topic, c.message_encoding, schema_ids.get(c.schema_id, 0), dict(c.metadata))
                for cid, c in sorted(file.channels.items())}
            for channel, message in file.messages([]):
                writer.add_message(channel_ids[channel.id], message.log_time, message.data,
                                   message.publish_time, message.sequence)
        writer.finish()
        stream.flush()
        os.fsync(stream.fileno())


def repair_bag(path: Path | str, keep_broken: bool = True,
               compression: str = 'zstd') -> RepairReport:
    """Repair the bag directory (or lone ``.mcap``) at ``path``; ``BagReadError`` without one."""
    path = Path(path)
    bag_dir = path if path.is_dir() else path.parent
    report = RepairReport(path)
    files: list[McapFile] = []
    infos: list[meta.FileInfo] = []
    try:
        for file_path in bag_files(path):
            file = McapFile(file_path)
            try:
                info = file.open()
            except EmptyFileError:  # nothing to keep: an MCAP file without messages
                info = None
            if info is not None and info.indexed:
                report.kept.append(file_path.name)
                files.append(file)
            else:
                report.problems.extend(info.problems if info is not None
                                       else [f'{file_path.name}: {EMPTY_FILE}'])
                tmp = file_path.with_suffix('.mcap.repairing')
                tmp.unlink(missing_ok=True)
                try:
                    _rewrite(None if info is None else file, tmp, compression)
                except BaseException:
                    file.close()
                    tmp.unlink(missing_ok=True)  # a full disk: give back the space it took
                    raise
                file.close()
                if keep_broken:
                    os.replace(file_path, file_path.with_suffix('.mcap.broken'))
                os.replace(tmp, file_path)
                report.rewritten.append(file_path.name)
                file = McapFile(file_path)
                file.open()
                files.append(file)
            assert file.info is not None
            infos.append(meta.FileInfo(file_path.name, file.info.start_ns, file.info.end_ns,
                                       file.info.message_count))
        report.message_count = sum(f.count for f in infos)
        if path.is_dir():
            try:
                custom = meta.read_metadata(bag_dir).get('custom_data')
            except (OSError, ValueError):
                custom = None
            topics: dict[str, meta.TopicInfo] = {}
            for file in files:
                assert file.info is not None
                merge_topics(topics, file, file.info.counts, report.problems)
            info_map = meta.bag_information(list(topics.values()), infos, custom)
            report.metadata_path = meta.write_metadata(bag_dir, info_map)
    finally:
        for file in files:
            file.close()
    return report


__all__ = ['BagReadError', 'RepairReport', 'repair_bag']
