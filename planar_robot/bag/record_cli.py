"""``bag_record``: record topics of the live graph to a rosbag2-compatible MCAP bag directory."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import datetime
import gc
import re
import sys
import time

from planar_robot.bag.errors import BagWriteError
from planar_robot.bag.status import StatusLine, human_bytes
from planar_robot.bag.writer import COMPRESSIONS, WriterOptions
from planar_robot.entry import split_ros_args
from planar_robot.shutdown import STOP

EXIT_OK = 0
EXIT_ERROR = 1
EXIT_USAGE = 2


def parser() -> argparse.ArgumentParser:
    """The command line of bag_record."""
    p = argparse.ArgumentParser(
        prog='bag_record',
        description='Record topics (all by default, discovered as they appear) to an MCAP '
                    'bag directory that ros2 bag and Foxglove open. Ctrl-C (SIGINT) or '
                    'SIGTERM finishes the bag.')
    p.add_argument('-o', '--output', help='bag directory to create (default: rosbag2_<time>)')
    p.add_argument('--topics', nargs='+', default=[], metavar='TOPIC',
                   help='record these topics (relative names resolve in the root namespace)')
    p.add_argument('-e', '--regex', help='record topics whose name matches this regex')
    p.add_argument('-x', '--exclude', help='do not record topics whose name matches this regex')
    p.add_argument('--include-hidden-topics', action='store_true',
                   help='with no --topics/--regex, also record hidden topics (/_...)')
    p.add_argument('--compression', choices=sorted(COMPRESSIONS), default='zstd',
                   help='MCAP chunk compression (default zstd)')
    p.add_argument('--chunk-size', type=int, default=768 * 1024, metavar='BYTES',
                   help='close a chunk at this many bytes (default 786432)')
    p.add_argument('--chunk-interval', type=float, default=0.5, metavar='S',
                   help='close a chunk at this age: the most a killed recorder loses '
                        '(default 0.5 s)')
    p.add_argument('-b', '--max-bag-size', type=int, default=0, metavar='BYTES',
                   help='split: new file at this size (0: never)')
    p.add_argument('-d', '--max-bag-duration', type=float, default=0.0, metavar='S',
                   help='split: new file after this much log time (0: never)')
    p.add_argument('--qos-depth', type=int, default=10_000, metavar='N',
                   help='subscription queue depth: the burst (or recorder stall) absorbed '
                        'without loss (default 10000)')
    p.add_argument('--polling-interval', type=float, default=0.5, metavar='S',
                   help='topic discovery period (default 0.5 s)')
    p.add_argument('--max-duration', type=float, default=0.0, metavar='S',
                   help='stop by itself after this long (0: until Ctrl-C)')
    p.add_argument('--status-interval', type=float, default=5.0, metavar='S',
                   help='status log period when not on a TTY (default 5 s)')
    p.add_argument('--use-sim-time', action='store_true',
                   help='log times from /clock (a simulated clock): the bag replays at the '
                        "simulated pace (rosbag2's flag)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``bag_record``; returns the exit status."""
    argv, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    args = parser().parse_args(argv)

    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from planar_robot.bag.recorder import Recorder, RecordOptions
    from planar_robot.bag.repair import repair_bag
    from planar_robot.bag.writer import BagWriter

    output = args.output or datetime.datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S')
    try:
        options = WriterOptions(args.compression, args.chunk_size, args.chunk_interval,
                                args.max_bag_size, args.max_bag_duration)
        rec_options = RecordOptions(
            topics=list(args.topics), regex=args.regex, exclude=args.exclude,
            include_hidden=args.include_hidden_topics, depth=args.qos_depth,
            discovery_period=args.polling_interval, use_sim_time=args.use_sim_time)
        for pattern in (args.regex, args.exclude):
            if pattern is not None:
                re.compile(pattern)
        if args.qos_depth < 1 or args.polling_interval <= 0:
            raise ValueError('--qos-depth must be >= 1 and --polling-interval > 0')
    except (ValueError, re.error) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return EXIT_USAGE

    STOP.install()  # the bag is finished first
    rclpy.init(args=['bag_record', *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('bag_record', enable_rosout=False,
                             start_parameter_services=False)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    status = StatusLine(sys.stderr, period=args.status_interval)

    def say(msg: str) -> None:
        status.end()
        print(msg, file=sys.stderr, flush=True)

    writer = BagWriter(output, options, custom_data={'recorder': 'planar_robot bag_record'})
    code = EXIT_OK
    try:
        STOP.hold()  # until the bag is closed (or repaired), a forced exit says it is not
        writer.open()
        recorder = Recorder(node, writer, rec_options, log=say,
                            warn=lambda msg: say(f'warning: {msg}'))
        say(f'recording to {output} (Ctrl-C to stop)')
        gc.freeze()  # what exists now (rclpy, typestore) is never traversed by a GC pause
        started = time.monotonic()
        last_count, last_time, rate = 0, started, 0.0
        try:
            flowing = False
            while not STOP.requested:
                if flowing:  # let a batch build, then take it whole (see bag/recorder.py)
                    time.sleep(recorder.batch_window())
                    flowing = recorder.drain_all() > 0
                else:  # block until a message comes (wakes at most every IDLE_WAKE_S)
                    flowing = recorder.wait_for_data(executor)
                recorder.tick()
                now = time.monotonic()
                if args.max_duration and now - started >= args.max_duration:
                    break
                if status.due(now):
                    count = writer.message_count
                    rate = (count - last_count) / max(now - last_time, 1e-9)
                    last_count, last_time = count, now
                    status.show(f'recording {output}: {len(recorder.topics)} topics, '
                                f'{count} msgs, {human_bytes(writer.size)}, {rate:.0f} msg/s')
            recorder.drain_all()
        except (KeyboardInterrupt, ExternalShutdownException):
            recorder.drain_all()
        finally:
            recorder.close()
        writer.close()
        status.end()
        say(f'bag {output} finished: {writer.message_count} messages on {len(writer.topics)} '
            f'topics, {human_bytes(writer.size)}')
    except BagWriteError as exc:
        status.end()
        print(f'error: {exc}', file=sys.stderr, flush=True)
        code = EXIT_ERROR
        if writer.files:
            try:
                report = repair_bag(output)
                print(f'bag_record: repaired {output}: {report.message_count} messages '
                      f'readable', file=sys.stderr)
            except (OSError, RuntimeError, ValueError) as rexc:
                print(f'error: could not repair {output} now ({rexc}); free space and run '
                      f'`bag_repair {output}`', file=sys.stderr)
    finally:
        STOP.release()
        with STOP.teardown(code):
            executor.shutdown(timeout_sec=0)
            node.destroy_node()
            rclpy.try_shutdown()
        STOP.done()
    STOP.exit(code)
    return code


if __name__ == '__main__':
    sys.exit(main())
