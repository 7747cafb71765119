"""``bag_info``: topics, types, counts, duration, size of a bag, like ``ros2 bag info``."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import datetime
import sys

from planar_robot._typing import seconds
from planar_robot.bag.errors import BagReadError
from planar_robot.bag.reader import BagReader
from planar_robot.bag.status import human_bytes

EXIT_OK = 0
EXIT_ERROR = 1


def parser() -> argparse.ArgumentParser:
    """The command line of bag_info."""
    p = argparse.ArgumentParser(prog='bag_info', description='Describe an MCAP bag.')
    p.add_argument('bag', help='bag directory or .mcap file')
    return p


def _time(ns: int) -> str:
    stamp = datetime.datetime.fromtimestamp(ns / 1e9, tz=datetime.UTC)
    return f'{stamp:%b %d %Y %H:%M:%S.%f}'[:-3] + f' UTC ({seconds(ns)})'


def describe(bag: BagReader) -> str:
    """The text ``bag_info`` prints for an open bag."""
    size = sum(s.size for s in bag.summaries)
    count = bag.message_count
    compressions = sorted({c for s in bag.summaries for c in s.compressions}) or ['none']
    lines = [
        f'Files:             {", ".join(s.path.name for s in bag.summaries)}',
        f'Bag size:          {human_bytes(size)}',
        'Storage id:        mcap',
        f'Chunk compression: {", ".join(compressions)} '
        f'({sum(s.chunk_count for s in bag.summaries)} chunks)',
    ]
    if count:
        lines += [f'Duration:          {seconds(bag.end_ns - bag.start_ns)}s',
                  f'Start:             {_time(bag.start_ns)}',
                  f'End:               {_time(bag.end_ns)}']
    else:
        lines.append('Duration:          0s')
    lines.append(f'Messages:          {count}')
    width = max((len(t.name) for t in bag.topics.values()), default=0)
    for i, topic in enumerate(sorted(bag.topics.values(), key=lambda t: t.name)):
        head = 'Topic information: ' if i == 0 else ' ' * 19
        lines.append(f'{head}Topic: {topic.name:<{width}} | Type: {topic.type} | '
                     f'Count: {topic.count} | Serialization Format: {topic.serialization_format}')
    if not bag.topics:
        lines.append('Topic information:')
    lines += [f'Problem:           {problem}' for problem in bag.problems]
    lines += [f'Note:              {note}' for note in bag.notes]
    return '\n'.join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``bag_info``; returns 1 when the bag is damaged or unreadable."""
    args = parser().parse_args(argv)
    try:
        with BagReader(args.bag) as bag:
            print(describe(bag))
            return EXIT_ERROR if bag.problems else EXIT_OK
    except BagReadError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return EXIT_ERROR


if __name__ == '__main__':
    sys.exit(main())
