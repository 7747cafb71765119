"""``bag_play``: publish a bag (directory or lone ``.mcap``) with its recorded timing."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from pathlib import Path
import sys
import time
from typing import TYPE_CHECKING

from planar_robot.entry import split_ros_args

if TYPE_CHECKING:
    from planar_robot.bag.player import MatchReport

EXIT_OK = 0
EXIT_DAMAGED = 1
EXIT_USAGE = 2
MATCH_TIMEOUT_S = 4.0
"""Default of --match-timeout (``player.MATCH_TIMEOUT_S``, kept here for a fast --help)."""


def parser() -> argparse.ArgumentParser:
    """The command line of bag_play."""
    p = argparse.ArgumentParser(
        prog='bag_play',
        description='Play an MCAP bag (a bag directory or a lone .mcap, also from `ros2 bag '
                    'record -s mcap`) with the recorded timing. A damaged bag is played as '
                    'far as it is readable; then what was lost is reported and the exit '
                    'status is 1.')
    p.add_argument('bag', nargs='?', help='bag directory or .mcap file (before or after the '
                                          'options)')
    p.add_argument('-r', '--rate', type=float, default=1.0, help='speed factor (default 1)')
    p.add_argument('-l', '--loop', action='store_true', help='play again and again')
    p.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                   help='start this many seconds after the first message')
    p.add_argument('--topics', nargs='+', metavar='TOPIC', help='play only these topics')
    p.add_argument('--remap', nargs='+', default=[], metavar='OLD:=NEW',
                   help='publish topic OLD as NEW')
    p.add_argument('--clock', nargs='?', type=float, const=40.0, default=None, metavar='HZ',
                   help='publish /clock with the bag time (default 40 Hz) for use_sim_time')
    p.add_argument('-d', '--delay', type=float, default=0.0, metavar='S',
                   help='wait this long after creating the publishers')
    p.add_argument('--match-timeout', type=float, default=MATCH_TIMEOUT_S, metavar='S',
                   help='before the first message, wait up to S seconds until every '
                        'subscription the graph shows for a played topic has matched, so '
                        'subscribers already running get every message (default '
                        f'{MATCH_TIMEOUT_S:g}; 0: play at once)')
    p.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='S',
                   help='wait up to S seconds until every played topic has a subscriber')
    return p


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    """``argv`` (without ``--ros-args``) parsed; the bag may come before or after the options.

    After ``--topics``/``--remap`` argparse takes the bag as their last value: it is the bag if
    it is a ``--remap`` without ``:=``, or an existing path after another topic. Exits 2 without.
    """
    p = parser()
    args = p.parse_args(argv)
    if args.bag is None:
        if args.remap and ':=' not in args.remap[-1]:
            args.bag = args.remap.pop()
        elif args.topics and len(args.topics) > 1 and Path(args.topics[-1]).exists():
            args.bag = args.topics.pop()
        else:
            hint = (f' (the last --topics value, {args.topics[-1]!r}, is no file or directory)'
                    if args.topics else '')
            p.error(f'the following arguments are required: bag{hint}')
    return args


def _remaps(items: list[str]) -> dict[str, str]:
    remap: dict[str, str] = {}
    for item in items:
        old, sep, new = item.partition(':=')
        if not sep or not old or not new:
            raise ValueError(f'--remap {item!r}: expected OLD:=NEW')
        old = old if old.startswith('/') else '/' + old
        remap[old] = new if new.startswith('/') else '/' + new
    return remap


def _say_matches(say: Callable[[str], None], report: MatchReport, timeout: float) -> None:
    """One line on what the wait before playing found."""
    matched = {t: n for t, n in report.matched.items() if n}
    if report.pending:
        say(f'warning: after {timeout:g} s, subscriptions not matched on '
            f'{", ".join(report.pending)} (may miss the first messages); playing')
    elif matched:
        subs = sum(matched.values())
        say(f'matched {subs} subscription{"s" * (subs != 1)} on {", ".join(sorted(matched))} '
            f'in {report.waited_s:.2f} s')
    else:
        say(f'no subscriber on the played topics after {report.waited_s:.1f} s; playing')


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``bag_play``; 0 when all played, 1 for a damaged bag, 2 for bad usage."""
    argv, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    args = parse_args(argv)

    from planar_robot.bag.errors import BagReadError
    from planar_robot.bag.player import Player, PlayOptions, ack_warning
    from planar_robot.bag.reader import BagReader

    try:
        options = PlayOptions(rate=args.rate, loop=args.loop, start_offset=args.start_offset,
                              topics=args.topics, remap=_remaps(args.remap),
                              clock=args.clock is not None,
                              clock_rate=args.clock if args.clock is not None else 40.0)
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return EXIT_USAGE
    try:
        bag = BagReader(args.bag).open()
    except BagReadError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return EXIT_DAMAGED

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    def say(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    from planar_robot.shutdown import STOP

    STOP.install()  # a player owns nothing to finish
    rclpy.init(args=['bag_play', *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('bag_play', enable_rosout=False, start_parameter_services=False)
    player = None
    code = EXIT_DAMAGED  # the status a forced exit in the teardown gives, until known
    try:
        for problem in bag.problems:
            say(f'warning: {problem}')
        player = Player(node, bag, options, log=say, warn=lambda m: say(f'warning: {m}'))
        if bag.topics and not player.publishers:
            why = '; '.join(f'{n}: {r}' for n, r in player.skipped.items()) or (
                'none of the --topics is in the bag')
            say(f'error: nothing to play in {args.bag}: {why}')
            return EXIT_DAMAGED
        if args.wait_for_subscribers > 0:
            report = player.wait_for_matches(args.wait_for_subscribers,
                                             lambda: STOP.requested, every_topic=True)
            if not report.ready and not STOP.requested:
                say('warning: not every topic has a subscriber; playing anyway')
        elif args.match_timeout > 0:
            report = player.wait_for_matches(args.match_timeout, lambda: STOP.requested)
            _say_matches(say, report, args.match_timeout)
        if args.delay > 0:
            deadline = time.monotonic() + args.delay
            while time.monotonic() < deadline and not STOP.requested:
                time.sleep(0.01)
        known = len(bag.problems)
        stats = player.play(lambda: STOP.requested)
        late = {} if stats.stopped else player.wait_for_acks()
        if late:
            say(f'warning: {ack_warning(late)}')
        say(f'played {stats.published} messages on {len(stats.per_topic)} topics'
            + (f', {stats.clock_messages} /clock' if options.clock else '')
            + (' (stopped)' if stats.stopped else ''))
        if bag.problems:
            for problem in bag.problems[known:]:
                say(f'warning: {problem}')
            expected = sum(t.count for n, t in bag.topics.items() if n in player.publishers)
            say(f'error: {args.bag} is damaged: played the readable part '
                f'({stats.published} messages'
                + (f' of {expected} indexed' if expected > stats.published else '')
                + f'); lost: {"; ".join(bag.problems)}')
            return EXIT_DAMAGED
        code = EXIT_OK
        return code
    finally:
        if player is not None:
            player.close()
        bag.close()
        with STOP.teardown(code):
            node.destroy_node()
            rclpy.try_shutdown()
        STOP.done()
        if sys.exc_info()[0] is None:  # not after an exception: its traceback follows
            STOP.exit(code)


if __name__ == '__main__':
    sys.exit(main())
