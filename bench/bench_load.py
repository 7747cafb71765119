"""Load benchmark: diffdrive_sim beyond 1 kHz commands, bag_record's stall margin at 10k msg/s.

A. diffdrive_sim fed 1 kHz ``wheel_cmd``, 1 kHz ``wheel_left/right`` Float64 pairs, and
   both at once (3000 msg/s, beyond the goal of test_load.py), for each executor of the
   sim's spin loop (the SingleThreadedExecutor, its choice; rclpy's EventsExecutor through
   ``bench/executor_launch.py``): odom rate, ticks missed, largest stamp gap, sim CPU
   share, the publisher's largest lateness. ``--busy 1`` adds a busy-loop process taking
   one CPU (contention, as another test run or a build would).
B. bag_record fed 10k msg/s (Float64 5000 + 3000/s, Odometry 2000/s) for 10 s by publishers
   with a history of 100, 1000 and 10000 (reliable keep-last): a recorder stall longer than
   ``depth / rate`` (plus what the socket buffers hold) loses messages, so no loss at a
   shallow depth bounds the recorder's stalls.
C. The calibration of B: bag_record stopped (SIGSTOP) for 300 ms in the middle of a 5000
   msg/s stream, publisher depths 100, 1000, 10000: the losses a stall of known length
   causes (keep-last drops the oldest unacknowledged samples; the publisher does not
   block).

D. The 1 kHz stall (issue 15): diffdrive_sim fed 1 kHz ``wheel_cmd`` for ``--seconds`` (40)
   with no other load and with ``--d-busy`` (2) busy-loop processes (one per core here),
   each executor in turn (``--repeats`` (2) runs of each, alternating): the largest odom
   stamp gap between the timer's ticks, and the longest delivery lag (the speeds step every
   0.1 s; the odom sample the sim publishes at each speed change gives when the step's first
   command was applied, less its stamp: ``load_publisher.step_lags``), with the steps never
   applied, the sim's CPU share and the load average. Not in the default sections (about
   11 minutes): ``--sections D``.

The load comes from ``test/reliability/load_publisher.py`` in its own process. Prints
figures, asserts nothing. About 3 minutes (A to C). Run: ``source setup.bash && python
bench/bench_load.py [--busy 1] [--sections A]``. DDS stays on loopback, on private domain ids.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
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
from planar_robot.domains import claim_domain_id  # noqa: E402
from planar_robot.nodes.diffdrive_sim import EXECUTOR  # noqa: E402
from planar_robot.processes import domain_env, executable  # noqa: E402
from planar_robot.qos import STATE  # noqa: E402

PUBLISHER = Path(__file__).resolve().parents[1] / 'test' / 'reliability' / 'load_publisher.py'
sys.path.insert(0, str(PUBLISHER.parent))
from executor_launch import prefix  # noqa: E402
from load_publisher import speeds, step_lags  # noqa: E402

S = 1_000_000_000
ODOM_RATE = 50.0
SIM_SECONDS = 15.0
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


def sim_run(executor: str, kinds: str) -> None:
    """A: the sim under 1 kHz commands of ``kinds`` with ``executor``; print its figures."""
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
        sim = subprocess.Popen([*prefix(executor, EXECUTOR), executable('diffdrive_sim'),
                                '--ros-args', '--log-level', 'warn'], env=env)
        try:
            cpu, ev = _drive_sim(spinner, sim, lambda: len(stamps), env,
                                 ['--duration', str(SIM_SECONDS), '--kinds', kinds])
        finally:
            stop(sim)
            spinner.shutdown()
            node.destroy_node()
            ctx.try_shutdown()
    t0, t1 = ev['start']['t0_ns'], ev['done']['end_ns']
    st = np.array([s for s in stamps if t0 <= s <= t1])
    span = (st[-1] - st[0]) / S
    missed = round(span * ODOM_RATE) + 1 - len(st)
    print(f'   {kinds:17s} {executor:7s} odom {(len(st) - 1) / span:6.2f} Hz, {missed:3d} '
          f'ticks missed, largest gap {np.diff(st).max() / 1e6:7.1f} ms; sim CPU '
          f'{cpu * 100:3.0f} %; '
          f'publisher max lateness {ev["done"]["max_late_s"] * 1e3:6.1f} ms')


def _drive_sim(spinner: Any, sim: subprocess.Popen, received: Callable[[], int],
               env: dict[str, str], command_args: list[str]) -> tuple[float, dict[str, Any]]:
    """Run the command publisher with ``command_args`` once odom flows; (sim CPU, events).

    Odom flows once ``received()`` >= 5; the test node spins all along.
    """
    deadline = time.monotonic() + 20
    while received() < 5 and time.monotonic() < deadline:
        spinner.spin_once(timeout_sec=0.05)
    pub = subprocess.Popen([sys.executable, str(PUBLISHER), 'commands', *command_args],
                           env=env, stdout=subprocess.PIPE, text=True)
    ps = psutil.Process(sim.pid)
    cpu0, wall0 = sum(ps.cpu_times()[:2]), time.monotonic()
    while pub.poll() is None:
        spinner.spin_once(timeout_sec=0.02)
    cpu = (sum(ps.cpu_times()[:2]) - cpu0) / (time.monotonic() - wall0)
    return cpu, events(pub.stdout.read() if pub.stdout else '')


def stall_run(executor: str, seconds: float) -> dict[str, float]:
    """D: 1 kHz ``wheel_cmd`` for ``seconds`` with ``executor``; the figures (and printed)."""
    left, right, step, segment, cycle, separation = 0.2, 0.1, 0.002, 0.1, 50, 0.5
    with claim_domain_id() as did:
        env = domain_env(did)
        ctx = Context()
        rclpy.init(context=ctx, domain_id=did)
        node = rclpy.create_node('bench_load', context=ctx)
        spinner = SingleThreadedExecutor(context=ctx)
        spinner.add_node(node)
        odoms: list[tuple[int, float, float]] = []
        node.create_subscription(
            Odometry, 'odom', lambda m: odoms.append((adapters.stamp_to_ns(m.header.stamp),
                                                      m.twist.twist.linear.x,
                                                      m.twist.twist.angular.z)), STATE)
        sim = subprocess.Popen([*prefix(executor, EXECUTOR), executable('diffdrive_sim'),
                                '--ros-args', '-p', f'wheel_separation:={separation}',
                                '--log-level', 'error'], env=env)
        try:
            cpu, ev = _drive_sim(spinner, sim, lambda: len(odoms), env,
                                 ['--duration', str(seconds), '--kinds', 'wheel_cmd',
                                  '--left', str(left), '--right', str(right), '--step',
                                  str(step), '--segment', str(segment), '--cycle', str(cycle)])
        finally:
            stop(sim)
            spinner.shutdown()
            node.destroy_node()
            ctx.try_shutdown()
    t0 = ev['start']['t0_ns']
    t1 = t0 + round(ev['done']['elapsed_s'] * S)
    got = np.array([o for o in odoms if t0 <= o[0] <= t1])

    def twist(k: int) -> tuple[float, float]:
        vl, vr = speeds(k, left, right, step, cycle)
        return (vl + vr) / 2.0, (vr - vl) / separation

    lags, tick = step_lags(got[:, 0].astype(np.int64), got[:, 1], got[:, 2],
                           ev['done']['step_ns'], twist, cycle)
    ticks = got[tick, 0].astype(np.int64)
    fig = {'gap': float(np.diff(ticks).max()) / S, 'lag': float(np.nanmax(lags)),
           'never': int(np.isnan(lags).sum()), 'steps': len(lags), 'cpu': cpu,
           'load': os.getloadavg()[0], 'late': ev['done']['max_late_s']}
    print(f'   {executor:7s} largest odom stamp gap {fig["gap"] * 1e3:6.1f} ms, longest '
          f'delivery lag {fig["lag"] * 1e3:6.1f} ms ({fig["never"]} of {fig["steps"]} steps '
          f'never applied), sim CPU {cpu * 100:3.0f} %, publisher max lateness '
          f'{fig["late"] * 1e3:5.1f} ms, load average {fig["load"]:.2f}', flush=True)
    return fig


def record_run(depth: int, tmp: Path, streams: dict[str, tuple[str, int]],
               seconds: float, stall: float = 0.0) -> None:
    """B, C: ``streams`` into bag_record from publishers of history ``depth``; the losses.

    With ``stall``, the recorder is stopped (SIGSTOP) that long in the middle of the run.
    """
    bag = tmp / f'depth{depth}_stall{stall:g}'
    with claim_domain_id() as did:
        env = domain_env(did)
        rec = subprocess.Popen([executable('bag_record'), '-o', str(bag), '--topics',
                                *streams], env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
        args = [sys.executable, str(PUBLISHER), 'counter', '--duration', str(seconds),
                '--depth', str(depth)]
        for name, (kind, rate) in streams.items():
            args += ['--topic', f'{name}:{kind}:{rate}']
        pub = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, text=True)
        try:
            assert pub.stdout is not None
            out = pub.stdout.readline()
            while out and '"start"' not in out:
                out = pub.stdout.readline()
            if stall:
                time.sleep(seconds / 2)  # the middle of the stream, then a stall
                os.kill(rec.pid, signal.SIGSTOP)
                time.sleep(stall)
                os.kill(rec.pid, signal.SIGCONT)
            out += pub.stdout.read()
            pub.wait(timeout=90)
        finally:
            stop(rec)
    done = events(out)['done']
    got = {name: 0 for name in streams}
    with BagReader(bag) as reader:
        for msg in reader.messages(list(streams)):
            if streams[msg.topic][0] == 'Float64':
                value = struct.unpack_from('<d', msg.data, 4)[0]
            else:
                value = deserialize_message(msg.data, Odometry).pose.pose.position.x
            got[msg.topic] += value >= 0
    lost = {name: done['published'][name] - got[name] for name in streams}
    margin = min(depth / rate for _, rate in streams.values())
    what = f'stopped {stall * 1e3:.0f} ms, ' if stall else ''
    print(f'   depth {depth:5d} (margin {margin * 1e3:5.0f} ms): {what}published '
          f'{sum(done["published"].values())} at {done["rate"]:.0f} msg/s (longest publish '
          f'burst {done["max_burst_s"] * 1e3:.0f} ms), lost '
          + ', '.join(f'{name} {n}' for name, n in lost.items()))


def stall_section(seconds: float, repeats: int, loads: list[int]) -> None:
    """D: each executor in turn, ``repeats`` times, under each load; the worst of each."""
    print(f'D. diffdrive_sim, 1 kHz wheel_cmd for {seconds:g} s (speed steps every 0.1 s), '
          f'odom 50 Hz; executors alternating')
    for n in loads:
        extra = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
                 for _ in range(n)]
        try:
            print(f'  {n} busy-loop processes (load average {os.getloadavg()[0]:.2f} before)')
            figs: dict[str, list[dict[str, float]]] = {'single': [], 'events': []}
            for _ in range(repeats):
                for executor in figs:
                    figs[executor].append(stall_run(executor, seconds))
            for executor, runs in figs.items():
                print(f'   {executor:7s} over {len(runs)} runs: largest odom stamp gap '
                      f'{max(f["gap"] for f in runs) * 1e3:.1f} ms, longest delivery lag '
                      f'{max(f["lag"] for f in runs) * 1e3:.1f} ms, never applied '
                      f'{sum(f["never"] for f in runs)}, sim CPU '
                      f'{np.mean([f["cpu"] for f in runs]) * 100:.0f} %')
        finally:
            for proc in extra:
                proc.kill()
                proc.wait()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--busy', type=int, default=0, metavar='N',
                   help='run N busy-loop processes meanwhile (CPU contention)')
    p.add_argument('--sections', default='ABC', help='which sections to run (default ABC; D)')
    p.add_argument('--seconds', type=float, default=40.0, help='D: seconds per run')
    p.add_argument('--repeats', type=int, default=2, help='D: runs of each executor per load')
    p.add_argument('--d-busy', type=int, nargs='+', default=[0, 2], metavar='N',
                   help='D: busy-loop processes of each load (default 0 2)')
    args = p.parse_args(argv)
    busy = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
            for _ in range(args.busy)]
    try:
        print(f'machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}, '
              f'{args.busy} busy-loop processes')
        if 'A' in args.sections:
            print(f'A. diffdrive_sim, 1 kHz commands for {SIM_SECONDS:g} s, odom at '
                  f'{ODOM_RATE:g} Hz (wheel_cmd,float64: both at once, 3000 msg/s)')
            for kinds in ('wheel_cmd', 'float64', 'wheel_cmd,float64'):
                for executor in ('single', 'events'):
                    sim_run(executor, kinds)
        if 'D' in args.sections:
            stall_section(args.seconds, args.repeats, args.d_busy)
        with tempfile.TemporaryDirectory() as tmp:
            if 'B' in args.sections:
                print(f'B. bag_record, 10000 msg/s over 3 topics for {RECORD_SECONDS:g} s, '
                      'reliable publishers of history depth N')
                for depth in (100, 1000, 10_000):
                    record_run(depth, Path(tmp), STREAMS, RECORD_SECONDS)
            if 'C' in args.sections:
                print('C. bag_record stopped for 300 ms in the middle of a 5000 msg/s stream '
                      '(Float64)')
                for depth in (100, 1000, 10_000):
                    record_run(depth, Path(tmp), {'/load/s': ('Float64', 5000)}, 6.0,
                               stall=0.3)
    finally:
        for proc in busy:
            proc.kill()
            proc.wait()
    return 0


if __name__ == '__main__':
    sys.exit(main())
