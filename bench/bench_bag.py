"""Bag benchmark: recording throughput with zero loss, overhead vs the mcap writer, replay timing.

Prints figures, asserts nothing. About 2 minutes. Run: `source setup.bash && python
bench/bench_bag.py`. DDS stays on loopback, on a private domain id.
"""

from __future__ import annotations

import io
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

from mcap.writer import CompressionType, Writer  # noqa: E402
import numpy as np  # noqa: E402
import psutil  # noqa: E402

from planar_robot.bag import qos_yaml  # noqa: E402
from planar_robot.bag.reader import BagReader  # noqa: E402
from planar_robot.bag.writer import BagWriter, WriterOptions  # noqa: E402
from planar_robot.testing.fixtures import claim_domain_id, executable  # noqa: E402

INF = 2**63 - 1
QOS = [qos_yaml.profile(history='keep_last', depth=1000, reliability='reliable',
                 durability='volatile', deadline_ns=INF, lifespan_ns=INF,
                 liveliness='automatic', lease_ns=INF)]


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


def float_bytes() -> tuple[str, bytes]:
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64

    return 'std_msgs/msg/Float64', serialize_message(Float64(data=1.5))


def writer_alone(data: bytes, n: int) -> float:
    """Seconds the mcap Writer alone (zstd, CRCs) takes for ``n`` messages of ``data``."""
    best = float('inf')
    for _ in range(3):
        out = io.BytesIO()
        t0 = time.perf_counter()
        w = Writer(out, chunk_size=768 * 1024, compression=CompressionType.ZSTD)
        w.start(profile='ros2')
        sid = w.register_schema('t', 'ros2msg', b'')
        cid = w.register_channel('/t', 'cdr', sid)
        for i in range(n):
            w.add_message(cid, i, data, i)
        w.finish()
        best = min(best, time.perf_counter() - t0)
    return best


def bagwriter(msgtype: str, data: bytes, n: int) -> float:
    """Seconds our BagWriter takes for ``n`` messages (incl. metadata.yaml), best of 3."""
    best = float('inf')
    for k in range(3):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            with BagWriter(Path(tmp) / f'b{k}', WriterOptions()) as bag:
                bag.add_topic('/t', msgtype, QOS)
                for i in range(n):
                    bag.write('/t', i, data, publish_time_ns=i)
            best = min(best, time.perf_counter() - t0)
    return best


def record_run(env: dict[str, str], msg_cls: type, msg: object, rate: float, n: int,
               tmp: Path, label: str) -> None:
    """Publish ``n`` messages at ``rate``/s to a bag_record process; print loss and cost."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message

    bag = tmp / f'rec_{label}_{int(rate)}'
    log = open(tmp / f'{bag.name}.log', 'w')  # noqa: SIM115
    proc = subprocess.Popen([executable('bag_record'), '-o', str(bag), '--topics', 'bench'],
                            env=env, stdout=log, stderr=subprocess.STDOUT)
    node = rclpy.create_node('bench_pub')
    pub = node.create_publisher(msg_cls, 'bench', QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    deadline = time.monotonic() + 20
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(1.0)  # let the recorder's reader match back (see Player.wait_for_subscribers)
    raw = serialize_message(msg)
    ps = psutil.Process(proc.pid)
    cpu0 = sum(ps.cpu_times()[:2])
    period = 1.0 / rate if rate else 0.0
    t0 = time.perf_counter()
    for i in range(n):
        if period:
            target = t0 + i * period
            while time.perf_counter() < target:
                pass
        pub.publish(raw)
    elapsed = time.perf_counter() - t0
    pub.wait_for_all_acked()
    time.sleep(0.3)  # the last chunk of work in the recorder (then SIGINT drains the rest)
    cpu = sum(ps.cpu_times()[:2]) - cpu0
    proc.send_signal(signal.SIGINT)
    proc.wait(30)
    log.close()
    node.destroy_node()
    with BagReader(bag) as reader:
        got = reader.topics['/bench'].count if '/bench' in reader.topics else 0
        size = sum(s.size for s in reader.summaries)
    mb = n * len(raw) / elapsed / 1e6
    alone = writer_alone(raw, n)
    print(f'  {label:<11} target {rate or float("inf"):>8.0f} msg/s: published {n / elapsed:8.0f}'
          f' msg/s ({mb:6.1f} MB/s payload), recorded {got}/{n}, lost {n - got}; '
          f'recorder CPU {cpu / n * 1e6:6.1f} us/msg = {cpu / alone:4.1f}x the mcap writer '
          f'alone ({alone / n * 1e6:.1f} us/msg); bag {size / 1e6:.1f} MB')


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
        stats = Player(node, reader, PlayOptions(record_timing=True), log=lambda m: None).play()
    node.destroy_node()
    late = np.array(stats.lateness_ns) / 1e3
    print(f'  replay at rate 1, {len(late)} msgs over {(times[-1] - times[0]) / 1e9:.1f} s: '
          f'timing error vs schedule (after publish) p50 {np.percentile(late, 50):.0f} us, '
          f'p99 {np.percentile(late, 99):.0f} us, max {late.max():.0f} us')


def main() -> int:
    import rclpy
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import Float64

    from planar_robot.bag.types import decode  # noqa: F401 (warm the typestore)

    print('bag writing, in process (zstd, CRCs), same bytes:')
    for msgtype, data, n in (float_bytes() + (100_000,), scan_cloud_bytes() + (20_000,)):
        alone, ours = writer_alone(data, n), bagwriter(msgtype, data, n)
        print(f'  {msgtype:<28} {len(data):5d} B: mcap Writer {n / alone:9.0f} msg/s, '
              f'BagWriter {n / ours:9.0f} msg/s ({n * len(data) / ours / 1e6:6.1f} MB/s), '
              f'overhead {ours / alone:.2f}x')
    with claim_domain_id() as did, tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        env = {**os.environ, 'ROS_DOMAIN_ID': str(did), 'ROS_AUTOMATIC_DISCOVERY_RANGE':
               'LOCALHOST'}
        rclpy.init(domain_id=did)
        try:
            _, cloud_raw = scan_cloud_bytes()
            from rclpy.serialization import deserialize_message
            cloud = deserialize_message(cloud_raw, PointCloud2)
            print('bag_record process, reliable publisher in this process:')
            for rate in (1_000, 10_000, 20_000, 30_000, 0):
                record_run(env, Float64, Float64(data=1.5), rate, 30_000, tmp, 'Float64')
            for rate in (1_000, 5_000, 10_000, 0):
                record_run(env, PointCloud2, cloud, rate, 10_000, tmp, 'PointCloud2')
            print('bag replay (Player in process, no subscriber):')
            replay_timing(tmp)
        finally:
            rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
