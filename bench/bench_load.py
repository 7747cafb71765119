"""Load benchmark: diffdrive_sim beyond 1 kHz commands, bag_record's stall margin at 10k msg/s.

A. diffdrive_sim fed 1 kHz ``wheel_cmd`` *and* 1 kHz ``wheel_left/right`` Float64 pairs at
   once (3000 msg/s, 3x the goal of test_load.py), for each executor of the sim's spin
   loop (rclpy's EventsExecutor, the default; the SingleThreadedExecutor with
   ``PLANAR_ROBOT_EXECUTOR=single``): odom rate, ticks missed, largest stamp gap, sim CPU
   share, the publisher's largest lateness (it blocks when the sim's reader stops acking).
B. bag_record fed 10k msg/s (Float64 5000 + 3000/s, Odometry 2000/s) for 10 s by publishers
   with a history of 100, 1000 and 10000 (reliable keep-last): a recorder stall longer than
   ``depth / rate`` loses messages, so the losses bound the recorder's stalls.

The load comes from ``test/reliability/load_publisher.py`` in its own process. Prints
figures, asserts nothing. About 2 minutes. Run: ``source setup.bash && python
bench/bench_load.py``. DDS stays on loopback, on private domain ids.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import signal
import struct
import subprocess
import sys
import tempfile
import time
from typing import Any

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

from nav_msgs.msg import Odometry  # noqa: E402
import numpy as np  # noqa: E402
import psutil  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402

from planar_robot import adapters  # noqa: E402
from planar_robot.bag.reader import BagReader  # noqa: E402
from planar_robot.processes import claim_domain_id, domain_env, executable  # noqa: E402
from planar_robot.qos import STATE  # noqa: E402

PUBLISHER = Path(__file__).resolve().parents[1] / 'test' / 'reliability' / 'load_publisher.py'
S = 1_000_000_000
ODOM_RATE = 50.0
SIM_SECONDS = 20.0
RECORD_SECONDS = 10.0
STREAMS = {'/load/a': ('Float64', 5000), '/load/b': ('Float64', 3000),
           '/load/c': ('Odometry', 2000)}


def events(out: str) -> dict[str, dict[str, Any]]:
    return {e['event']: e for e in (json.loads(line) for line in out.splitlines()
                                    if line.startswith('{'))}


def stop(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def sim_run(executor: str) -> None:
    """A: the sim under 3000 msg/s of commands with ``executor``; print its figures."""
    with claim_domain_id() as did:
        env = domain_env(did)
        ctx = Context()
        rclpy.init(context=ctx, domain_id=did)
        node = rclpy.create_node('bench_load', context=ctx)
        spinner = SingleThreadedExecutor(context=ctx)
        spinner.add_node(node)
        stamps: list[int] = []
        node.create_subscription(
            Odometry, 'odom', lambda m: stamps.append(adapters.stamp_to_ns(m.header.stamp)),
            STATE)
        sim = subprocess.Popen([executable('diffdrive_sim'), '--ros-args', '--log-level',
                                'warn'], env={**env, 'PLANAR_ROBOT_EXECUTOR': executor})
        try:
            deadline = time.monotonic() + 20
            while len(stamps) < 5 and time.monotonic() < deadline:
                spinner.spin_once(timeout_sec=0.05)
            pub = subprocess.Popen([sys.executable, str(PUBLISHER), 'commands', '--duration',
                                    str(SIM_SECONDS), '--kinds', 'wheel_cmd,float64'],
                                   env=env, stdout=subprocess.PIPE, text=True)
            ps = psutil.Process(sim.pid)
            cpu0, wall0 = sum(ps.cpu_times()[:2]), time.monotonic()
            while pub.poll() is None:
                spinner.spin_once(timeout_sec=0.02)
            cpu = (sum(ps.cpu_times()[:2]) - cpu0) / (time.monotonic() - wall0)
            ev = events(pub.stdout.read() if pub.stdout else '')
        finally:
            stop(sim)
            spinner.shutdown()
            node.destroy_node()
            ctx.try_shutdown()
    t0, t1 = ev['start']['t0_ns'], ev['done']['end_ns']
    st = np.array([s for s in stamps if t0 <= s <= t1])
    span = (st[-1] - st[0]) / S
    missed = round(span * ODOM_RATE) + 1 - len(st)
    print(f'   {executor:7s} odom {(len(st) - 1) / span:6.2f} Hz, {missed:3d} ticks missed, '
          f'largest gap {np.diff(st).max() / 1e6:7.1f} ms; sim CPU {cpu * 100:3.0f} %; '
          f'publisher max lateness {ev["done"]["max_late_s"] * 1e3:6.1f} ms')


def record_run(depth: int, tmp: Path) -> None:
    """B: 10k msg/s into bag_record from publishers of history ``depth``; print the losses."""
    bag = tmp / f'depth{depth}'
    with claim_domain_id() as did:
        env = domain_env(did)
        rec = subprocess.Popen([executable('bag_record'), '-o', str(bag), '--topics',
                                *STREAMS], env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
        args = [sys.executable, str(PUBLISHER), 'counter', '--duration', str(RECORD_SECONDS),
                '--depth', str(depth)]
        for name, (kind, rate) in STREAMS.items():
            args += ['--topic', f'{name}:{kind}:{rate}']
        try:
            out = subprocess.run(args, env=env, capture_output=True, text=True,
                                 timeout=RECORD_SECONDS + 90).stdout
        finally:
            stop(rec)
    done = events(out)['done']
    got = {name: 0 for name in STREAMS}
    with BagReader(bag) as reader:
        for msg in reader.messages(list(STREAMS)):
            if STREAMS[msg.topic][0] == 'Float64':
                value = struct.unpack_from('<d', msg.data, 4)[0]
            else:
                value = deserialize_message(msg.data, Odometry).pose.pose.position.x
            got[msg.topic] += value >= 0
    lost = {name: done['published'][name] - got[name] for name in STREAMS}
    margin = min(depth / rate for _, rate in STREAMS.values())
    print(f'   depth {depth:5d} (stall margin {margin * 1e3:6.0f} ms): published '
          f'{sum(done["published"].values())} at {done["rate"]:.0f} msg/s, lost '
          + ', '.join(f'{name} {n}' for name, n in lost.items()))


def main() -> int:
    print(f'machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}')
    print(f'A. diffdrive_sim, 1 kHz wheel_cmd + 1 kHz Float64 pairs (3000 msg/s) for '
          f'{SIM_SECONDS:g} s, odom at {ODOM_RATE:g} Hz')
    for executor in ('events', 'single'):
        sim_run(executor)
    print(f'B. bag_record, 10000 msg/s over 3 topics for {RECORD_SECONDS:g} s, reliable '
          'publishers of history depth N')
    with tempfile.TemporaryDirectory() as tmp:
        for depth in (100, 1000, 10_000):
            record_run(depth, Path(tmp))
    return 0


if __name__ == '__main__':
    sys.exit(main())
