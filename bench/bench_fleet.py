"""Benchmark: robots per core, N diffdrive_sim at 50 Hz until a robot misses ticks.

A. N processes (N = 1, 2, 4, 8, ...): each robot is its own ``diffdrive_sim`` process in its
   own namespace (``--ros-args -r __ns:=/robotK``), at the default 50 Hz, with its default
   executor (the SingleThreadedExecutor; ``--executor events`` for rclpy's EventsExecutor,
   through ``bench/executor_launch.py``).
B. N robots in one process: N ``DiffDriveSim`` nodes (``namespace=/robotK``) in one
   executor, run by this script in a child process (``--one-process N``).

A listener here (raw subscriptions, stamps read from the CDR bytes) takes every robot's
``odom`` for a window. Per robot: the odom rate from the stamps, the ticks missed (stamp
intervals of k periods count k - 1), the tick jitter (|stamp interval - period|) and the
receive gaps; per process the CPU share (psutil, user + system over the window), and the
CPU the rest of the machine took meanwhile. A step ends the curve when a robot misses more
than ``--miss`` of its ticks. A listener near a whole core (its CPU is printed) or a reliable
writer's history overrun (depth 50) would count as missed ticks too: read them with it.

Prints the curve; asserts nothing. Figures are preliminary on a shared machine (other
sessions' load is printed). DDS stays on loopback, on a private domain id. Run:
``source setup.bash && python bench/bench_fleet.py [--max 64] [--window 5] [--modes A B]``.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass
import os
import signal
import struct
import subprocess
import sys
import time

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

from executor_launch import prefix  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
import numpy as np  # noqa: E402
import psutil  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.experimental.events_executor import EventsExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402

from planar_robot.domains import claim_domain_id  # noqa: E402
from planar_robot.nodes.diffdrive_sim import EXECUTOR  # noqa: E402
from planar_robot.processes import domain_env, executable  # noqa: E402

RATE = 50.0
"""Hz: diffdrive_sim's default publish_rate."""
PERIOD_NS = round(1e9 / RATE)
LISTEN = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
"""Deep enough that the listener's own stalls lose nothing."""
SETTLE = 1.0
"""Seconds between every robot's first odom and the window."""
STARTUP = 30.0
"""Seconds for the first odom of every robot, plus 1 s per robot."""
SPIN = 0.05
"""Seconds mode B's child may block in the executor: how soon it notices SIGINT."""


def namespace(k: int) -> str:
    return f'/robot{k}'


class Listener:
    """Every robot's odom stamps and receive times, on a private domain."""

    def __init__(self, domain_id: int, robots: int) -> None:
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node('bench_fleet', context=self.ctx)
        self.executor = EventsExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.got: list[list[tuple[int, int]]] = [[] for _ in range(robots)]
        for k in range(robots):
            self.node.create_subscription(Odometry, f'{namespace(k + 1)}/odom',
                                          lambda raw, k=k: self._on_odom(k, raw), LISTEN,
                                          raw=True)

    def _on_odom(self, k: int, raw: bytes) -> None:
        # CDR little endian (encapsulation 00 01), then header.stamp: int32 sec, uint32 nanosec
        sec, nsec = struct.unpack_from('<iI', raw, 4)
        self.got[k].append((sec * 1_000_000_000 + nsec, time.monotonic_ns()))

    def spin_for(self, seconds: float) -> None:
        """Serve the subscriptions for ``seconds``."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def wait_all(self, timeout: float, procs: Sequence[subprocess.Popen]) -> None:
        """Serve until every robot has sent odom (``RuntimeError`` after ``timeout`` s)."""
        deadline = time.monotonic() + timeout
        while not all(len(g) >= 2 for g in self.got):
            for proc in procs:
                if proc.poll() is not None:
                    raise RuntimeError(f'a robot process exited {proc.returncode}')
            if time.monotonic() > deadline:
                late = [k + 1 for k, g in enumerate(self.got) if len(g) < 2]
                raise RuntimeError(f'no odom from robots {late} within {timeout:.0f} s')
            self.executor.spin_once(timeout_sec=0.01)

    def clear(self) -> None:
        """Forget what was received."""
        for g in self.got:
            g.clear()

    def close(self) -> None:
        """Shut the listener down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.ctx.try_shutdown()


@dataclass
class Step:
    """The figures of one N."""

    robots: int
    processes: int
    robots_cpu: float
    """CPU of the robots' processes, fraction of one core."""
    listener_cpu: float
    others_cpu: float
    """CPU of everything else on the machine meanwhile, fraction of one core."""
    rates: np.ndarray
    """(N,) Hz from each robot's stamps."""
    missed: np.ndarray
    """(N,) ticks missed by each robot."""
    expected: float
    """Ticks of one robot in the window."""
    jitter_p99_ms: float
    gap_p99_ms: float
    gap_max_ms: float
    holes: list[tuple[int, float, float]]
    """Stamp gaps of a missed tick or more: (robot index, start s into the window, length s)."""


def busy_seconds() -> float:
    """CPU seconds the whole machine has been busy (all CPUs)."""
    t = psutil.cpu_times()
    return sum(t) - t.idle - getattr(t, 'iowait', 0.0)


def cpu_seconds(procs: Sequence[psutil.Process]) -> float:
    total = 0.0
    for p in procs:
        t = p.cpu_times()
        total += t.user + t.system
    return total


def measure(listener: Listener, procs: Sequence[subprocess.Popen], robots: int,
            window: float) -> Step:
    """Figures over ``window`` s of every robot's odom, with the CPU of ``procs``."""
    ps = [psutil.Process(p.pid) for p in procs]
    me = psutil.Process()
    listener.spin_for(SETTLE)
    listener.clear()
    wall0, busy0 = time.monotonic(), busy_seconds()
    cpu0, mine0 = cpu_seconds(ps), cpu_seconds([me])
    listener.spin_for(window)
    wall, busy = time.monotonic() - wall0, busy_seconds() - busy0
    cpu, mine = cpu_seconds(ps) - cpu0, cpu_seconds([me]) - mine0
    rates, missed, jitter, gaps = [], [], [], []
    holes: list[tuple[int, float, float]] = []
    start_ns = min((g[0][0] for g in listener.got if g), default=0)
    for k, got in enumerate(listener.got):
        if len(got) < 2:
            rates.append(0.0)
            missed.append(round(window * RATE))
            continue
        a = np.array(got, dtype=np.int64)
        stamps, received = a[:, 0], a[:, 1]
        intervals = np.diff(stamps)
        rates.append((len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1e9))
        missed.append(int(np.sum(np.maximum(np.rint(intervals / PERIOD_NS) - 1, 0))))
        jitter.append(np.abs(intervals - PERIOD_NS))
        for i in np.flatnonzero(intervals > 1.5 * PERIOD_NS):
            holes.append((k, (stamps[i] - start_ns) / 1e9, intervals[i] / 1e9))
        gaps.append(np.diff(received))
    jit = np.concatenate(jitter) / 1e6 if jitter else np.array([np.nan])
    gap = np.concatenate(gaps) / 1e6 if gaps else np.array([np.nan])
    return Step(robots, len(procs), cpu / wall, mine / wall, max(busy - cpu - mine, 0.0) / wall,
                np.array(rates), np.array(missed), window * RATE,
                float(np.percentile(jit, 99)), float(np.percentile(gap, 99)), float(gap.max()),
                holes)


def stop_all(procs: Sequence[subprocess.Popen]) -> None:
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    for proc in procs:
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def start_robots(robots: int, mode: str, env: dict[str, str],
                 executor: str) -> list[subprocess.Popen]:
    """The robots as processes: one each (mode A) or all in one (mode B)."""
    if mode == 'B':
        return [subprocess.Popen([sys.executable, __file__, '--one-process', str(robots),
                                  '--executor', executor], env=env)]
    return [subprocess.Popen([*prefix(executor, EXECUTOR), executable('diffdrive_sim'),
                              '--ros-args', '-r', f'__ns:={namespace(k + 1)}', '--log-level',
                              'warn'], env=env)
            for k in range(robots)]


def run_step(robots: int, mode: str, executor: str, window: float) -> Step:
    with claim_domain_id() as domain_id:
        listener = Listener(domain_id, robots)  # first: every robot's participant finds it
        procs: list[subprocess.Popen] = []
        try:
            procs = start_robots(robots, mode, domain_env(domain_id), executor)
            listener.wait_all(STARTUP + robots, procs)
            return measure(listener, procs, robots, window)
        finally:
            stop_all(procs)
            listener.close()


def header() -> str:
    return ('      N  procs  robots CPU  per robot  listener  others |  odom Hz min / median'
            '  | jitter p99  gap p99 / max | missed (worst robot)')


def row(s: Step) -> str:
    worst = int(np.argmax(s.missed))
    return (f'   {s.robots:4d}  {s.processes:5d}  {s.robots_cpu * 100:8.1f} %  '
            f'{s.robots_cpu * 100 / s.robots:7.2f} %  {s.listener_cpu * 100:6.1f} %  '
            f'{s.others_cpu * 100:5.0f} % |  {s.rates.min():6.2f} / {np.median(s.rates):6.2f}'
            f'        | {s.jitter_p99_ms:7.2f} ms  {s.gap_p99_ms:6.1f} / {s.gap_max_ms:6.1f} ms'
            f' | {int(s.missed.sum()):5d} ({int(s.missed[worst])} of {s.expected:.0f}, '
            f'robot{worst + 1})')


def holes_line(s: Step) -> str:
    """Where the missed ticks were: one robot's stall, or many robots' at once."""
    k, at, length = max(s.holes, key=lambda h: h[2])
    together = {r for r, t, d in s.holes if t < at + length and at < t + d}
    return (f'          {len(s.holes)} holes in {len({h[0] for h in s.holes})} robots; the '
            f'longest, robot{k + 1} at {at:.2f} s for {length * 1e3:.0f} ms, overlaps holes '
            f'of {len(together)} robots')


def one_process(robots: int, kind: str) -> int:
    """Mode B's child: ``robots`` DiffDriveSim nodes in one executor of ``kind`` until SIGINT."""
    from rclpy.executors import SingleThreadedExecutor

    from planar_robot.nodes.diffdrive_sim import DiffDriveSim

    rclpy.init(args=['bench_fleet', '--ros-args', '--log-level', 'warn'])
    stop: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _: stop.append(signum))
    nodes = [DiffDriveSim(namespace=namespace(k + 1)) for k in range(robots)]
    if kind == 'events':
        executor = EventsExecutor()
    else:
        executor = SingleThreadedExecutor()
    for node in nodes:
        executor.add_node(node)
    try:
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN)
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--max', type=int, default=64, help='largest N tried (default 64)')
    p.add_argument('--window', type=float, default=5.0, help='seconds measured per N')
    p.add_argument('--miss', type=float, default=0.01,
                   help='a robot missing more than this fraction of its ticks ends the curve')
    p.add_argument('--retries', type=int, default=1,
                   help='runs of an N past the first that missed ticks (default 1)')
    p.add_argument('--modes', nargs='+', choices=['A', 'B'], default=['A', 'B'])
    p.add_argument('--executor', choices=['events', 'single'], default='single')
    p.add_argument('--one-process', type=int, metavar='N', help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.one_process:
        return one_process(args.one_process, args.executor)
    print(f'machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} '
          '(shared: figures are preliminary)')
    print(f'robots at {RATE:g} Hz, executor {args.executor}, window {args.window:g} s; CPU in '
          '% of one core; "others" = the rest of the machine meanwhile')
    titles = {'A': 'A. one process per robot', 'B': 'B. all robots in one process'}
    for mode in args.modes:
        print(titles[mode])
        print(header())
        n, failures = 1, 0
        while n <= args.max:
            try:
                step = run_step(n, mode, args.executor, args.window)
            except RuntimeError as exc:
                print(f'   {n:4d}  failed: {exc}')
                break
            print(row(step), flush=True)
            if step.holes:
                print(holes_line(step), flush=True)
            if step.missed.max() > args.miss * step.expected:
                failures += 1
                if failures > args.retries:
                    print(f'   -> at N = {n} a robot missed more than {args.miss:.0%} of its '
                          'ticks' + (f' (in {failures} runs)' if failures > 1 else ''))
                    break
                continue  # once more: a stall of the shared machine is not the curve's end
            n, failures = 2 * n, 0
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
