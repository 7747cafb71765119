"""Benchmark: diffdrive_sim's publish rate, command -> odom latency and CPU, over real DDS.

A. Achieved vs requested ``publish_rate`` at 50, 200 and 1000 Hz: odom messages received
   over a window, rate from their stamps, and the largest stamp gap; with the sim's CPU
   share (user + system time of its process / wall time) at each rate. The sim spins its
   SingleThreadedExecutor (its choice); rclpy's EventsExecutor is run too at 50 and 1000 Hz
   (``bench/executor_launch.py``) for comparison.
B. Command -> odom latency at 1000 Hz and 50 Hz: a ``wheel_left/velocity`` command with a
   unique speed is published at a random phase of the sim's tick, and the time until the
   first odom carrying it is received here. That odom is the sample the sim publishes at the
   speed change, stamped when the command was applied; it goes out at the next tick. Split at
   its stamp (same system clock): command -> applied (the DDS hop and the sim's executor) and
   applied -> received (the wait for the next tick, up to one period, and the hop back).
C. The model alone (no DDS): ``DriveModel.state_at`` and ``command`` + ``forget`` per call;
   and per command of a 1 kHz stream applied on arrival (as test_load.py sends), with the
   few-pieces path on Python floats (the default), with that path calling se2's array
   ``sinc`` and ``wrap_angle`` instead of its float ones, and with every regeneration
   vectorized.

Prints figures and ratios (goals: holds 1 kHz; p99 latency < 2 ms on loopback); asserts
nothing. Run: ``source setup.bash && python bench/bench_diffdrive.py`` (about a minute).
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
import timeit
from typing import Any

from executor_launch import prefix
from nav_msgs.msg import Odometry
import numpy as np
import psutil
import rclpy
from rclpy.context import Context
from rclpy.experimental.events_executor import EventsExecutor
from std_msgs.msg import Float64

from planar_robot import adapters, drive_model, drive_pieces, se2
from planar_robot.drive_config import DriveConfig
from planar_robot.drive_model import DriveModel
from planar_robot.nodes.diffdrive_sim import EXECUTOR
from planar_robot.qos import COMMAND, STATE
from planar_robot.testing.fixtures import claim_domain_id, executable

RATES = (50.0, 200.0, 1000.0)
WINDOW = 4.0
"""Seconds of odometry per rate."""
LATENCY_SAMPLES = 300
S = 1_000_000_000


class Bench:
    """A listener node on a private domain, and the sim under test as a process."""

    def __init__(self, domain_id: int) -> None:
        self.env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
                        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node('bench_diffdrive', context=self.ctx)
        self.executor = EventsExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.rng = np.random.default_rng(1)
        self.odoms: list[tuple[int, int, float]] = []  # (stamp ns, received ns, v)
        self.node.create_subscription(Odometry, 'odom', self._on_odom, STATE)
        self.left = self.node.create_publisher(Float64, 'wheel_left/velocity', COMMAND)

    def _on_odom(self, msg: Odometry) -> None:
        self.odoms.append((adapters.stamp_to_ns(msg.header.stamp), time.time_ns(),
                           msg.twist.twist.linear.x))

    def spin_until(self, predicate: Any, timeout: float) -> bool:
        """Spin until ``predicate()``; False after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.001)
        return True

    def start(self, rate: float, executor: str) -> subprocess.Popen:
        """Start the sim at ``rate`` Hz with ``executor`` (events or single); wait for it."""
        proc = subprocess.Popen(
            [*prefix(executor, EXECUTOR), executable('diffdrive_sim'), '--ros-args', '-p',
             f'publish_rate:={rate}', '-p', 'cmd_timeout:=0.0', '--log-level', 'warn'],
            env=self.env)
        self.odoms.clear()
        if not self.spin_until(lambda: len(self.odoms) > 10 and self.left
                               .get_subscription_count() > 0, 20.0):
            raise RuntimeError('diffdrive_sim did not come up within 20 s')
        return proc

    def rate_and_cpu(self, proc: subprocess.Popen) -> tuple[float, float, float]:
        """(achieved Hz, largest stamp gap s, sim CPU share) over WINDOW s."""
        ps = psutil.Process(proc.pid)
        self.odoms.clear()
        cpu0, wall0 = sum(ps.cpu_times()[:2]), time.monotonic()
        self.spin_until(lambda: time.monotonic() - wall0 > WINDOW, WINDOW + 1)
        cpu1, wall1 = sum(ps.cpu_times()[:2]), time.monotonic()
        stamps = np.array([o[0] for o in self.odoms])
        rate = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / S)
        return rate, float(np.diff(stamps).max()) / S, (cpu1 - cpu0) / (wall1 - wall0)

    def latencies(self, samples: int, rate: float) -> np.ndarray:
        """(N, 3) s: command -> odom received, command -> applied, applied -> received."""
        out = []
        for i in range(samples):
            # A random phase of the tick: wait 2 ms plus up to one period after the last odom.
            pause = time.monotonic() + 0.002 + self.rng.uniform(0.0, 1.0 / rate)
            self.spin_until(lambda t=pause: time.monotonic() > t, 1.0)
            speed = 0.001 * (i + 1)
            n = len(self.odoms)
            sent = time.time_ns()
            self.left.publish(Float64(data=speed))

            def seen(n: int = n, v: float = speed / 2) -> bool:
                return any(o[2] == v for o in self.odoms[n:])

            if not self.spin_until(seen, 2.0):
                continue
            stamp, received, _ = next(o for o in self.odoms[n:] if o[2] == speed / 2)
            out.append(((received - sent) / S, (stamp - sent) / S, (received - stamp) / S))
        return np.array(out)

    def close(self) -> None:
        """Shut the listener down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.ctx.try_shutdown()


def stop(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def model_costs() -> tuple[float, float]:
    """(state_at us, command + forget us) of the model, streaming 20 Hz, 0.2 s ahead."""
    model = DriveModel(DriveConfig(), [0.0, 0.0, 0.0], 0)
    now = [S]

    def command() -> None:
        now[0] += S // 20
        model.command(0.3, 0.2, now[0] + S // 5, now[0])
        model.forget(now[0])

    n = 3000
    cmd = timeit.timeit(command, number=n) / n
    state = timeit.timeit(lambda: model.state_at(now[0]), number=n) / n
    return state * 1e6, cmd * 1e6


def stream_cost(few: int, se2_math: bool = False) -> float:
    """Microseconds per command of a 1 kHz stream arriving 0.3 ms late (a 50 Hz tick included).

    ``few``: ``drive_model.FEW_PIECES`` for the run (0: every regeneration vectorized);
    ``se2_math``: the float path with ``se2.sinc`` and ``se2.wrap_angle`` (same bits).
    """
    saved = drive_model.FEW_PIECES, drive_pieces._sinc, drive_pieces._wrap
    drive_model.FEW_PIECES = few
    if se2_math:
        drive_pieces._sinc = lambda u: float(se2.sinc(u))
        drive_pieces._wrap = lambda a: float(se2.wrap_angle(a))
    try:
        model = DriveModel(DriveConfig(), [0.0, 0.0, 0.0], 0)
        now = [S]

        def command() -> None:
            now[0] += S // 1000
            model.command(0.2, 0.1, now[0] - 300_000, now[0])
            if now[0] % (S // 50) == 0:
                model.speed_changes(now[0] - S // 50, now[0])
                model.state_at(now[0])
                model.forget(now[0])

        n = 5000
        return min(timeit.repeat(command, number=n, repeat=3)) / n * 1e6
    finally:
        drive_model.FEW_PIECES, drive_pieces._sinc, drive_pieces._wrap = saved


def main() -> None:
    """Run A, B and C and print the figures."""
    print(f'machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}')
    runs = [(rate, 'single') for rate in RATES] + [(50.0, 'events'), (1000.0, 'events')]
    with claim_domain_id() as domain_id:
        bench = Bench(domain_id)
        try:
            print('A. publish rate (odom over real DDS, loopback)')
            print('   requested  executor  achieved   ratio   largest gap   sim CPU share')
            latency: dict[float, np.ndarray] = {}
            for rate, executor in runs:
                proc = bench.start(rate, executor)
                try:
                    got, gap, cpu = bench.rate_and_cpu(proc)
                    print(f'   {rate:6.0f} Hz  {executor:8s} {got:7.1f} Hz  {got / rate:6.3f}  '
                          f'{gap * 1e3:8.2f} ms   {cpu * 100:8.1f} %')
                    if executor == 'single' and rate in (50.0, 1000.0):
                        n = LATENCY_SAMPLES if rate == 1000.0 else LATENCY_SAMPLES // 3
                        latency[rate] = bench.latencies(n, rate)
                finally:
                    stop(proc)
            print('B. command -> odom latency (wheel_left/velocity published -> odom received)')
            for rate, lat in sorted(latency.items(), reverse=True):
                (t50, c50, d50), (t99, c99, d99) = np.percentile(lat, [50, 99], axis=0) * 1e3
                print(f'   at {rate:4.0f} Hz (n={len(lat)}): total p50 {t50:.3f} ms, p99 '
                      f'{t99:.3f} ms, max {lat[:, 0].max() * 1e3:.3f} ms')
                print(f'      command -> applied p50 {c50:.3f} / p99 {c99:.3f} ms; applied -> '
                      f'received p50 {d50:.3f} / p99 {d99:.3f} ms (the tick wait alone is up '
                      f'to {1e3 / rate:.0f} ms)')
        finally:
            bench.close()
    state_us, command_us = model_costs()
    print('C. model alone (no DDS, hot loop)')
    print(f'   state_at {state_us:.1f} us/call; command + forget {command_us:.1f} us/call')
    few = drive_model.FEW_PIECES
    print(f'   1 kHz stream on arrival: {stream_cost(few):.1f} us/command (few-pieces path), '
          f'{stream_cost(few, se2_math=True):.1f} us/command (that path with se2.sinc and '
          f'se2.wrap_angle), {stream_cost(0):.1f} us/command (vectorized)')


if __name__ == '__main__':
    main()
