"""``bag_repair``: make a bag left by a killed recorder readable (summary, metadata.yaml)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import sys

EXIT_OK = 0
EXIT_ERROR = 1


def parser() -> argparse.ArgumentParser:
    """The command line of bag_repair."""
    p = argparse.ArgumentParser(
        prog='bag_repair',
        description='Rebuild metadata.yaml of a bag directory and, for files without a valid '
                    'summary (recorder killed, disk full), rewrite them from every complete '
                    'chunk. The original of a rewritten file is kept as <file>.broken.')
    p.add_argument('bag', help='bag directory (or a lone .mcap file)')
    p.add_argument('--no-backup', action='store_true',
                   help='do not keep the original of a rewritten file')
    p.add_argument('--compression', choices=['zstd', 'lz4', 'none'], default='zstd',
                   help='chunk compression of rewritten files (default zstd)')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``bag_repair``; returns the exit status."""
    args = parser().parse_args(argv)
    from planar_robot.bag.errors import BagReadError
    from planar_robot.bag.repair import repair_bag

    try:
        report = repair_bag(args.bag, keep_broken=not args.no_backup,
                            compression=args.compression)
    except (BagReadError, OSError) as exc:
        print(f'error: cannot repair {args.bag}: {exc}', file=sys.stderr)
        return EXIT_ERROR
    for problem in report.problems:
        print(f'found: {problem}')
    for name in report.rewritten:
        print(f'rewrote {name} with a new summary'
              + ('' if args.no_backup else f' (original kept as {name}.broken)'))
    for name in report.kept:
        print(f'kept {name} (its summary is valid)')
    if report.metadata_path is not None:
        print(f'wrote {report.metadata_path}')
    print(f'{report.message_count} messages readable in {args.bag}')
    return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
