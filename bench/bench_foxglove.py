"""Benchmark: foxglove_server's overhead for the lab's live load, publish -> client receipt.

The lab's topics at the lab's rates come from a publisher process (this file with
``--publish``): ``/odom`` (Odometry) and the dynamic frame link at 50 Hz (reliable), ``/scan``
(361-beam LaserScan) and ``/cloud`` (361-point PointCloud2) at 10 Hz (best effort), the static
mount once (transient local). Each message is serialized once; every publish writes the wall
time (``time.time_ns``) into its header stamp, so a client's receipt time minus the stamp is
the latency from the publish to the client's receipt: DDS, the server (rclpy callback, SDK
channel, WebSocket), loopback TCP and the client's parsing (a Python reader thread stamping
each frame on arrival; it shares this process's GIL with nothing else).

Figures: latency p50 / p99 / max per topic and over all; the server's CPU (user + system,
psutil) idle, under the load with no client, with one client subscribed to everything (per
message forwarded and in % of one core), and with that client also publishing a Twist on
``/cmd_vel`` at 20 Hz (Foxglove's Teleop panel), with the count the server published on ROS.
Goal: p99 < 5 ms, < 5 % of a core. Asserts nothing. About 75 s. The machine is shared: the
figures are preliminary, and the CPU other processes took during the run is printed beside
them. The server spins the EventsExecutor (its choice); ``--executor single`` runs it on the
SingleThreadedExecutor (``bench/executor_launch.py``) for the comparison. Run: ``source
setup.bash && python bench/bench_foxglove.py [--seconds 20] [--executor single]``.
DDS stays on loopback, on a private domain id.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import re
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
# The protocol client the tests use (test/foxglove_client.py, not installed with the package).
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))

from executor_launch import KINDS, prefix  # noqa: E402
from foxglove_client import FoxgloveClient  # noqa: E402
import numpy as np  # noqa: E402
import psutil  # noqa: E402

from planar_robot.domains import claim_domain_id  # noqa: E402
from planar_robot.nodes.common import executor_kind  # noqa: E402
from planar_robot.nodes.foxglove_server import (  # noqa: E402
    EXECUTOR,
    READY_PATTERN,
    server_args,
)
from planar_robot.processes import Process, domain_env  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
# The frame links' topics, named once (the move to /tf, /tf_static changes these lines).
FRAMES = '/tf'
FRAMES_STATIC = '/tf_static'
RATES = {'/odom': 50.0, FRAMES: 50.0, '/scan': 10.0, '/cloud': 10.0}
TICK = 1.0 / 50.0
STAMP = struct.Struct('<iI')
"""A header's stamp (sec, nanosec)."""


def stamp_at(topic: str) -> int:
    """CDR offset of the first header stamp (a TFMessage's first link's, after its length)."""
    return 8 if topic == FRAMES else 4
TELEOP_HZ = 20.0
"""How often the client publishes a command (Foxglove's Teleop panel: its publish rate)."""
PUBLISHED = re.compile(r'stopped publishing /cmd_vel \((\d+) messages\)')
SETTLE = 2.0
"""Seconds of load before a measurement starts (discovery, first messages)."""


# -- the load ---------------------------------------------------------------------------------
def publish(seconds: float) -> None:
    """The publisher process: the lab's topics at the lab's rates for ``seconds``."""
    import rclpy
    from rclpy.serialization import serialize_message
    from rclpy.signals import SignalHandlerOptions

    from planar_robot import adapters
    from planar_robot.projection import cloud_array, project_scan
    from planar_robot.qos import SENSOR, STATE, TF, TF_STATIC
    from planar_robot.scan import angle_increment_for, load_scan
    from planar_robot.se2 import pose_to_matrix

    # SIGINT (the end of the load) as KeyboardInterrupt, not rclpy's context shutdown: that
    # made the next publish raise "publisher's context is invalid"
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    # ... also when started from a background job, which inherits SIGINT ignored
    signal.signal(signal.SIGINT, signal.default_int_handler)
    node = rclpy.create_node('bench_lab_load')
    ranges = load_scan(ROOT / 'data' / 'laserscan.dat')[0]
    inc = angle_increment_for(ranges.size, -math.pi / 2, math.pi / 2)
    robot, mount = np.array([5.0, -7.0, -math.pi / 4]), np.array([0.2, 0.0, math.pi])
    laser2odom = pose_to_matrix(*robot) @ pose_to_matrix(*mount)
    points, index = project_scan(ranges, -math.pi / 2, inc, 0.02, 30.0, laser2odom)
    zeros = np.zeros(6)
    messages = {
        '/odom': adapters.odometry(robot, 0.0, 0.0, 'odom', 'base_link', 0, zeros, zeros),
        FRAMES: adapters.tf_message([adapters.pose_to_transform(robot, 'odom', 'base_link', 0)]),
        '/scan': adapters.laser_scan(ranges, 'laser', 0, -math.pi / 2, inc, 0.02, 30.0),
        '/cloud': adapters.point_cloud(cloud_array(points, index), 'odom', 0),
    }
    qos = {'/odom': STATE, FRAMES: TF, '/scan': SENSOR, '/cloud': SENSOR}
    pubs = {t: node.create_publisher(type(m), t, qos[t]) for t, m in messages.items()}
    raw = {t: bytearray(serialize_message(m)) for t, m in messages.items()}
    static = node.create_publisher(type(messages[FRAMES]), FRAMES_STATIC, TF_STATIC)
    static.publish(adapters.tf_message(
        [adapters.pose_to_transform(mount, 'base_link', 'laser', time.time_ns())]))
    every = {t: round(1.0 / (rate * TICK)) for t, rate in RATES.items()}
    start = time.monotonic()
    k = 0
    try:
        while time.monotonic() - start < seconds:
            for topic, pub in pubs.items():
                if k % every[topic] == 0:
                    STAMP.pack_into(raw[topic], stamp_at(topic),
                                    *divmod(time.time_ns(), 1_000_000_000))
                    pub.publish(bytes(raw[topic]))
            k += 1
            time.sleep(max(0.0, start + k * TICK - time.monotonic()))
    except KeyboardInterrupt:
        pass  # the benchmark is done with the load
    node.destroy_node()
    rclpy.try_shutdown()


# -- measuring --------------------------------------------------------------------------------
def cpu_seconds(proc: psutil.Process) -> float:
    times = proc.cpu_times()
    return times.user + times.system


def others_busy(before: psutil._common.scputimes, after: psutil._common.scputimes,
                ours: float) -> float:
    """Cores other processes kept busy between two ``psutil.cpu_times()`` samples."""
    busy = sum(getattr(after, f) - getattr(before, f) for f in before._fields
               if f not in ('idle', 'iowait', 'guest', 'guest_nice'))
    wall = sum(getattr(after, f) - getattr(before, f) for f in before._fields
               if f not in ('guest', 'guest_nice')) / psutil.cpu_count()
    return max(0.0, busy - ours) / max(wall, 1e-9)


def measure(server: psutil.Process, seconds: float) -> tuple[float, float, float]:
    """Server CPU seconds, wall seconds, and other processes' cores over ``seconds``."""
    cpu0, all0, t0 = cpu_seconds(server), psutil.cpu_times(), time.monotonic()
    me0 = cpu_seconds(psutil.Process())
    time.sleep(seconds)
    cpu1, all1, t1 = cpu_seconds(server), psutil.cpu_times(), time.monotonic()
    me1 = cpu_seconds(psutil.Process())
    return cpu1 - cpu0, t1 - t0, others_busy(all0, all1, (cpu1 - cpu0) + (me1 - me0))


def percentiles(values: list[float]) -> str:
    a = np.asarray(values) * 1e3
    return (f'{np.percentile(a, 50):7.3f} {np.percentile(a, 99):7.3f} {a.max():7.3f} ms'
            if a.size else '   no messages')


def main() -> None:
    """Start the server and the load, measure, print."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=20.0, help='each measurement (s)')
    parser.add_argument('--executor', choices=KINDS, default=EXECUTOR,
                        help=f"the server's executor (default {EXECUTOR}, its choice)")
    parser.add_argument('--publish', type=float, metavar='S', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.publish is not None:
        publish(args.publish)
        return
    logs = Path(tempfile.mkdtemp(prefix='bench_foxglove_'))
    with claim_domain_id() as did:
        env = domain_env(did)
        server = Process('foxglove_server', server_args(0), env, logs,
                         prefix=prefix(args.executor, EXECUTOR))
        load: subprocess.Popen[str] | None = None
        try:
            deadline = time.monotonic() + 20
            while not (found := READY_PATTERN.search(server.output)):
                if time.monotonic() > deadline or server.exited() is not None:
                    raise SystemExit(f'foxglove_server did not start:\n{server.tail()}')
                time.sleep(0.05)
            url = found.group(1)
            ps = psutil.Process(server.popen.pid)
            idle = measure(ps, min(5.0, args.seconds))
            total = 3 * SETTLE + 3 * args.seconds + 20
            load = subprocess.Popen([sys.executable, __file__, '--publish', str(total)],
                                    env=env, stdout=subprocess.DEVNULL)
            while not all(f'serving {t} ' in server.output for t in [*RATES, FRAMES_STATIC]):
                if time.monotonic() > deadline + 20:
                    raise SystemExit(f'the topics were not served:\n{server.tail()}')
                time.sleep(0.05)
            time.sleep(SETTLE)
            no_client = measure(ps, args.seconds)
            with FoxgloveClient(url) as client:
                topics = [*RATES, FRAMES_STATIC]
                client.subscribe(*[client.channel(t)['id'] for t in topics])
                time.sleep(SETTLE)
                start_ns = time.time_ns()
                n0 = len(client.messages)
                with_client = measure(ps, args.seconds)
                got = [m for m in client.messages[n0:] if m.received_ns >= start_ns]
                publishing, sent = measure_publishing(client, ps, args.seconds)
            published = wait_published(server)
        finally:
            if load is not None:
                load.send_signal(signal.SIGINT)
                load.wait(timeout=15)
            server.stop()
    report(got, idle, no_client, with_client, args.seconds, args.executor)
    report_publishing(publishing, sent, published)


def measure_publishing(client: FoxgloveClient, server: psutil.Process,
                       seconds: float) -> tuple[tuple[float, float, float], int]:
    """The server's CPU while ``client`` also publishes a Twist on /cmd_vel at ``TELEOP_HZ``.

    As Foxglove's Teleop panel does; returns the measurement and the messages sent.
    """
    from geometry_msgs.msg import Twist
    from rclpy.serialization import serialize_message

    command = Twist()
    command.linear.x = 0.3
    data = serialize_message(command)
    cid = client.advertise('/cmd_vel', 'geometry_msgs/msg/Twist')
    stop = threading.Event()
    sent = [0]

    def teleop() -> None:
        start = time.monotonic()
        while not stop.is_set():
            client.publish(cid, data)
            sent[0] += 1
            stop.wait(max(0.0, start + sent[0] / TELEOP_HZ - time.monotonic()))

    thread = threading.Thread(target=teleop, daemon=True)
    thread.start()
    time.sleep(SETTLE)
    try:
        figures = measure(server, seconds)
    finally:
        stop.set()
        thread.join()
    client.unadvertise(cid)
    return figures, sent[0]


def wait_published(server: Process) -> int | None:
    """The messages the server says it published for the client (its unadvertise line)."""
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        found = PUBLISHED.search(server.output)
        if found:
            return int(found.group(1))
        time.sleep(0.05)
    return None


def report_publishing(figures: tuple[float, float, float], sent: int,
                      published: int | None) -> None:
    """The CPU with the client publishing, and whether every message reached ROS."""
    cpu, wall, others = figures
    print(f'{f"load, client + {TELEOP_HZ:.0f} Hz cmd_vel":<27} {100 * cpu / wall:7.2f} '
          f'{"":>8}   {others:.2f}')
    print(f'client published {sent} Twist on /cmd_vel, the server published '
          f'{published if published is not None else "?"} on ROS')


def report(got: list, idle: tuple[float, float, float], no_client: tuple[float, float, float],
           with_client: tuple[float, float, float], seconds: float, executor: str) -> None:
    """Print the latency table and the CPU figures."""
    print(f'foxglove_server, lab load: {", ".join(f"{t} {r:.0f} Hz" for t, r in RATES.items())}'
          f', {FRAMES_STATIC} once; one client, {seconds:.0f} s per measurement')
    print(f'server executor: {executor_kind(executor)} (--executor single|events)')
    print(f'\n{"latency publish -> client":<27} {"msgs":>6} {"expected":>8}   '
          f'{"p50":>7} {"p99":>7} {"max":>7}')
    every: list[float] = []
    for topic, rate in RATES.items():
        lat = [(m.received_ns - (lambda s: s[0] * 1_000_000_000 + s[1])(
            STAMP.unpack_from(m.data, stamp_at(topic)))) / 1e9 for m in got if m.topic == topic]
        every += lat
        print(f'{topic:<27} {len(lat):>6} {rate * seconds:>8.0f}   {percentiles(lat)}')
    print(f'{"all":<27} {len(every):>6} {sum(RATES.values()) * seconds:>8.0f}   '
          f'{percentiles(every)}')
    p99 = float(np.percentile(np.asarray(every), 99)) * 1e3 if every else math.nan
    print(f'goal: p99 < 5 ms: {"met" if p99 < 5 else "NOT met"} ({p99:.2f} ms)')

    print(f'\n{"server CPU":<27} {"% core":>7} {"us/msg":>8}   other processes (cores)')
    rows = [('idle (no topics, no client)', idle, 0), ('load, no client', no_client, 0),
            ('load, one client', with_client, len(every))]
    for name, (cpu, wall, others), msgs in rows:
        per = f'{cpu / msgs * 1e6:8.0f}' if msgs else f'{"":>8}'
        print(f'{name:<27} {100 * cpu / wall:7.2f} {per}   {others:.2f}')
    share = 100 * with_client[0] / with_client[1]
    print(f'goal: < 5 % of a core with a client: {"met" if share < 5 else "NOT met"} '
          f'({share:.2f} %); preliminary: shared 2-core machine')


if __name__ == '__main__':
    main()
