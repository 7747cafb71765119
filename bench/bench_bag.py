"""Bag benchmark: the recorder's CPU per message beside the bare mcap writer's, loss, replay.

Prints figures, asserts nothing. About 4 minutes. Run: `source setup.bash && python
bench/bench_bag.py [--repeat N] [--rates 100,1000,10000,30000] [--quick]`. DDS stays on
loopback, on a private domain id.

CPU is whole-process CPU time (every thread: the DDS receive and event threads too), read with
the process's CPU clock (``clock_getcpuclockid``, ns; /proc's ticks are 10 ms). The machine is
shared: each figure is the median of ``--repeat`` runs, and all figures are preliminary.

- bare writer: the mcap Writer alone in this process (zstd, CRCs), the same bytes.
- recorder: a ``bag_record`` process recording a reliable keep-last ``PUBLISHER_DEPTH``
  publisher in this process, from the first publish until every message is acknowledged and
  two batch windows more.
- DDS + take: the same subscriptions and take loop (``bag.recorder.Recorder``) with a writer
  that keeps nothing: what receiving costs before the bag is written.
- public API only: the Recorder and BagWriter, every message taken through
  ``executor.spin_once`` (no private take): what the public API alone costs.
- idle: the recorder subscribed, nothing published.
"""

from __future__ import annotations

import argparse
import ctypes
import ctypes.util
import io
import os
from pathlib import Path
import signal
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from typing import Any

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

from mcap.writer import CompressionType, Writer  # noqa: E402
import numpy as np  # noqa: E402

from planar_robot.bag import qos_yaml  # noqa: E402
from planar_robot.bag.reader import BagReader  # noqa: E402
from planar_robot.bag.recorder import BATCH_MAX_S  # noqa: E402
from planar_robot.bag.writer import BagWriter, WriterOptions  # noqa: E402
from planar_robot.testing.fixtures import claim_domain_id, executable  # noqa: E402

INF = 2**63 - 1
QOS = [qos_yaml.profile(history='keep_last', depth=1000, reliability='reliable',
                        durability='volatile', deadline_ns=INF, lifespan_ns=INF,
                        liveliness='automatic', lease_ns=INF)]
RATES = (100, 1_000, 10_000, 30_000)
PUBLISHER_DEPTH = 10_000
"""Keep-last depth of the bench's publisher (as test_load's). With 1000, at 30k msg/s on the
shared 2-core machine (this publisher spins one core), 177..12877 of 90000 were lost in 3 runs:
the publisher overwrote samples before the recorder's DDS threads, short of CPU, acknowledged
them (the DDS + take floor, writing nothing, lost none)."""
_LIBC = ctypes.CDLL(ctypes.util.find_library('c'), use_errno=True)

# A receiver with the recorder's subscriptions and take loop, and a writer that keeps nothing.
FLOOR_SCRIPT = textwrap.dedent("""
    import signal, sys, time
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from planar_robot.bag.recorder import Recorder, RecordOptions

    class NullWriter:
        def add_topic(self, *args, **kwargs): pass
        def write(self, *args, **kwargs): pass
        def tick(self): pass

    stop = []
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
    node = rclpy.create_node('bag_floor', enable_rosout=False, start_parameter_services=False)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    recorder = Recorder(node, NullWriter(), RecordOptions(topics=[sys.argv[1]]),
                        log=lambda m: None, warn=lambda m: None)
    flowing = False
    while not stop:
        if flowing:
            time.sleep(recorder.batch_window())
            flowing = recorder.drain_all() > 0
        else:
            flowing = recorder.wait_for_data(executor)
        recorder.tick()
    recorder.drain_all()
    print(recorder.received, flush=True)
""")


# The same recorder on rclpy's public API only: every message through an executor cycle.
PUBLIC_SCRIPT = textwrap.dedent("""
    import signal, sys, time
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from planar_robot.bag.recorder import Recorder, RecordOptions
    from planar_robot.bag.writer import BagWriter

    stop = []
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
    node = rclpy.create_node('bag_public', enable_rosout=False, start_parameter_services=False)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    with BagWriter(sys.argv[2]) as writer:
        recorder = Recorder(node, writer, RecordOptions(topics=[sys.argv[1]]),
                            log=lambda m: None, warn=lambda m: None)
        while not stop:
            executor.spin_once(timeout_sec=0.5)
            recorder.tick()
        while recorder.wait_for_data(executor, timeout=0.0):
            pass
    print(writer.message_count, flush=True)
""")


def cpu_clock(pid: int) -> Any:
    """A function returning the CPU time (s) process ``pid`` has used, all its threads."""
    clock = ctypes.c_int()
    if _LIBC.clock_getcpuclockid(pid, ctypes.byref(clock)) != 0:
        raise OSError(ctypes.get_errno(), f'no CPU clock for process {pid}')
    return lambda: time.clock_gettime(clock.value)


def float_bytes() -> tuple[str, bytes]:
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64

    return 'std_msgs/msg/Float64', serialize_message(Float64(data=1.5))


def scan_cloud_bytes() -> tuple[str, bytes]:
    """A PointCloud2 of a 361-beam scan (x, y, z float32), serialized."""
    from rclpy.serialization import serialize_message

    from planar_robot import adapters

    angles = np.linspace(-np.pi / 2, np.pi / 2, 361)
    r = 2.0 + np.sin(3 * angles)
    pts = np.zeros(361, dtype=[('x', np.float32), ('y', np.float32), ('z', np.float32)])
    pts['x'], pts['y'] = r * np.cos(angles), r * np.sin(angles)
    return 'sensor_msgs/msg/PointCloud2', serialize_message(
        adapters.point_cloud(pts, 'odom', 10**9))


def writer_alone(data: bytes, n: int, repeat: int = 3) -> float:
    """CPU seconds per message of the mcap Writer alone (zstd, CRCs), median of ``repeat``."""
    runs = []
    for _ in range(repeat):
        out = io.BytesIO()
        t0 = time.process_time()
        w = Writer(out, chunk_size=768 * 1024, compression=CompressionType.ZSTD)
        w.start(profile='ros2')
        sid = w.register_schema('t', 'ros2msg', b'')
        cid = w.register_channel('/t', 'cdr', sid)
        for i in range(n):
            w.add_message(cid, i, data, i)
        w.finish()
        runs.append((time.process_time() - t0) / n)
    return statistics.median(runs)


def bagwriter(msgtype: str, data: bytes, n: int, repeat: int = 3) -> float:
    """CPU seconds per message of our BagWriter (incl. metadata.yaml), median of ``repeat``."""
    runs = []
    for k in range(repeat):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.process_time()
            with BagWriter(Path(tmp) / f'b{k}', WriterOptions()) as bag:
                bag.add_topic('/t', msgtype, QOS)
                for i in range(n):
                    bag.write('/t', i, data, publish_time_ns=i)
            runs.append((time.process_time() - t0) / n)
    return statistics.median(runs)


def _publish_paced(pub: Any, raw: bytes, rate: float, n: int) -> float:
    """Publish ``n`` times at ``rate``/s (sleeping, the last ms spun); the seconds it took."""
    period = 1.0 / rate
    start = time.perf_counter()
    for i in range(n):
        target = start + i * period
        while (left := target - time.perf_counter()) > 0:
            if left > 0.002:
                time.sleep(left - 0.001)
        pub.publish(raw)
    return time.perf_counter() - start


def record_run(env: dict[str, str], node: Any, msg_cls: type, raw: bytes, rate: float,
               seconds: float, tmp: Path, label: str, kind: str = 'bag_record',
               ) -> dict[str, float]:
    """One recorder process: idle CPU, then ``seconds`` at ``rate``; its figures.

    ``kind``: ``bag_record``, ``floor`` (DDS + take, nothing written) or ``public``.
    """
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    n = max(int(rate * seconds), 300)
    bag = tmp / f'{label}_{int(rate)}_{time.monotonic_ns()}'
    if kind == 'floor':
        argv = [sys.executable, '-c', FLOOR_SCRIPT, '/bench']
    elif kind == 'public':
        argv = [sys.executable, '-c', PUBLIC_SCRIPT, '/bench', str(bag)]
    else:
        argv = [executable('bag_record'), '-o', str(bag), '--topics', 'bench']
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    pub = node.create_publisher(msg_cls, 'bench', QoSProfile(
        depth=PUBLISHER_DEPTH, reliability=ReliabilityPolicy.RELIABLE))
    try:
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        cpu = cpu_clock(proc.pid)
        time.sleep(1.0)  # startup work (discovery, imports) settles before the idle window
        c0, t0 = cpu(), time.monotonic()
        time.sleep(2.0)
        idle = (cpu() - c0) / (time.monotonic() - t0)
        c0 = cpu()
        elapsed = _publish_paced(pub, raw, rate, n)
        pub.wait_for_all_acked(Duration(seconds=10))
        time.sleep(2 * BATCH_MAX_S)  # the last batch window: then every message is taken
        used = cpu() - c0
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=60)
        node.destroy_publisher(pub)
    if kind != 'bag_record':
        got = int(out.split()[-1])
    else:
        with BagReader(bag) as reader:
            got = reader.topics['/bench'].count if '/bench' in reader.topics else 0
    return {'rate': n / elapsed, 'cpu': used / n, 'idle': idle, 'lost': n - got, 'n': n}


def median_runs(runs: list[dict[str, float]]) -> dict[str, float]:
    return {k: statistics.median(r[k] for r in runs) for k in runs[0]}


def replay_timing(tmp: Path) -> None:
    import rclpy

    from planar_robot.bag.player import Player, PlayOptions

    bag = tmp / 'replay'
    _, raw = float_bytes()
    rng = np.random.default_rng(5)
    gaps = rng.uniform(0.2e6, 3e6, 2000).astype(np.int64)  # 0.2..3 ms between messages
    times = 10**18 + np.cumsum(gaps)
    with BagWriter(bag) as w:
        w.add_topic('/bench', 'std_msgs/msg/Float64', QOS)
        for t in times:
            w.write('/bench', int(t), raw)
    node = rclpy.create_node('bench_play')
    with BagReader(bag) as reader:
        player = Player(node, reader, PlayOptions(record_timing=True), log=lambda m: None)
        stats = player.play()
        player.close()
    node.destroy_node()
    late = np.array(stats.lateness_ns) / 1e3
    print(f'  replay at rate 1, {len(late)} msgs over {(times[-1] - times[0]) / 1e9:.1f} s: '
          f'timing error vs schedule (after publish) p50 {np.percentile(late, 50):.0f} us, '
          f'p99 {np.percentile(late, 99):.0f} us, max {late.max():.0f} us')


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--repeat', type=int, default=3, help='runs per figure (median)')
    parser.add_argument('--rates', default=','.join(map(str, RATES)),
                        help='msg/s to record at, comma separated')
    parser.add_argument('--seconds', type=float, default=3.0, help='publishing time per run')
    parser.add_argument('--quick', action='store_true',
                        help='recorder only: no floor, no PointCloud2, no replay')
    args = parser.parse_args(argv)
    rates = [float(r) for r in args.rates.split(',')]

    import rclpy
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import Float64

    from planar_robot.msgtypes import decode  # noqa: F401 (warm the typestore)

    print('bag writing, in process (zstd, CRCs), same bytes, CPU per message:')
    for msgtype, data, n in (float_bytes() + (100_000,), scan_cloud_bytes() + (20_000,)):
        alone, ours = writer_alone(data, n), bagwriter(msgtype, data, n)
        print(f'  {msgtype:<28} {len(data):5d} B: mcap Writer {alone * 1e6:5.2f} us, '
              f'BagWriter {ours * 1e6:5.2f} us ({ours / alone:.2f}x)')
    with claim_domain_id() as did, tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        env = {**os.environ, 'ROS_DOMAIN_ID': str(did),
               'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
        rclpy.init(domain_id=did)
        node = rclpy.create_node('bench_pub')
        try:
            cases = [('Float64', Float64, float_bytes()[1])]
            if not args.quick:
                cases.append(('PointCloud2', PointCloud2, scan_cloud_bytes()[1]))
            for label, cls, raw in cases:
                bare = writer_alone(raw, 50_000 if len(raw) < 1000 else 10_000)
                print(f'bag_record process, {label} ({len(raw)} B), reliable publisher; '
                      f'whole-process CPU per message, median of {args.repeat} (preliminary):')
                print(f'  bare mcap writer: {bare * 1e6:.2f} us/msg')
                for rate in rates if label == 'Float64' else [r for r in rates if r <= 10_000]:
                    rec = median_runs([record_run(env, node, cls, raw, rate, args.seconds, tmp,
                                                  label) for _ in range(args.repeat)])
                    line = (f'  {rate:>6.0f} msg/s (published {rec["rate"]:6.0f}/s, '
                            f'{rec["n"]:.0f} msgs): recorder {rec["cpu"] * 1e6:6.1f} us/msg = '
                            f'{rec["cpu"] / bare:5.1f}x the bare writer, lost {rec["lost"]:.0f}')
                    if not args.quick:
                        flo = median_runs([record_run(env, node, cls, raw, rate, args.seconds,
                                                      tmp, label, kind='floor')
                                           for _ in range(args.repeat)])
                        line += (f'; DDS + take alone {flo["cpu"] * 1e6:6.1f} us/msg, so the '
                                 f'writing {(rec["cpu"] - flo["cpu"]) * 1e6:5.1f} us/msg')
                    print(line)
                    if not args.quick and label == 'Float64' and rate <= 10_000:
                        pub = median_runs([record_run(env, node, cls, raw, rate, args.seconds,
                                                      tmp, label, kind='public')
                                           for _ in range(args.repeat)])
                        print(f'         public API only (an executor cycle per message): '
                              f'{pub["cpu"] * 1e6:6.1f} us/msg, lost {pub["lost"]:.0f}')
                    print(f'         idle (subscribed, nothing published): '
                          f'{rec["idle"] * 1e3:.2f} ms CPU/s = {rec["idle"] * 100:.2f} % of '
                          f'a core')
            if not args.quick:
                print('bag replay (Player in process, no subscriber):')
                replay_timing(tmp)
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
