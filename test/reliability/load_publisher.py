"""A load generator for the reliability tests, run as its own process (``sys.executable``).

Two modes, each printing JSON lines on stdout (``{"event": "start", ...}`` when the measured
part begins, ``{"event": "done", ...}`` with its figures at the end):

- ``commands``: wheel commands at ``--rate`` Hz for ``--duration`` s into diffdrive_sim:
  a ``wheel_cmd`` (``sensor_msgs/JointState``, stamped now) and/or a ``wheel_left/velocity``
  + ``wheel_right/velocity`` pair (``std_msgs/Float64``) per period. The speeds step every
  ``--segment`` s (segment k: ``left + step * (k % cycle)``, ``right - step * (k % cycle)``,
  ``--cycle`` 4 by default; segments of the schedule, so a late loop skips none) so a
  listener can tell from odom that every segment's commands arrived, and when
  (``step_lags``; the ``done`` event lists each segment's first stamp, ``step_ns``).
- ``counter``: ``--topic NAME:TYPE:RATE`` streams (TYPE ``Float64`` or ``Odometry``) carrying
  their sequence number (``data`` / ``pose.pose.position.x``), reliable keep-last ``--depth``.
  Until every stream has a subscriber and ``--settle`` s more, warm-up messages with
  negative numbers are sent (a reader that recorded one had matched before message 0);
  then ``0 .. n-1`` at the rates for ``--duration`` s. It waits for every subscriber's
  acknowledgement before reporting.

Publishing runs in bursts on an absolute schedule (a late loop catches up), so the average
rate is the requested one; the largest lateness is reported.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from typing import Any

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

S = 1_000_000_000
MATCH_TIMEOUT = 30.0
"""Seconds to wait for subscribers before giving up (exit status 1)."""


def emit(event: str, **fields: Any) -> None:
    """Print one JSON line."""
    print(json.dumps({'event': event, **fields}), flush=True)


def wait_matched(pubs: list[Any], count: int, timeout: float,
                 idle: Any = None) -> bool:
    """Wait until every publisher has ``count`` subscribers; ``idle()`` between polls."""
    deadline = time.monotonic() + timeout
    while not all(p.get_subscription_count() >= count for p in pubs):
        if time.monotonic() > deadline:
            return False
        if idle is not None:
            idle()
        time.sleep(0.01)
    return True


def speeds(k: int, left: float, right: float, step: float,
           cycle: int = 4) -> tuple[float, float]:
    """Rim speeds (m/s) of segment ``k``."""
    return left + step * (k % cycle), right - step * (k % cycle)


def step_lags(stamps: Any, v: Any, w: Any, step_ns: list[int], twist: Any, cycle: int,
              tolerance: float = 1e-9) -> tuple[Any, Any]:
    """When diffdrive_sim applied each speed step of a ``commands`` run, from its odom.

    ``stamps`` (ns), ``v``, ``w``: the odom samples in stamp order; ``step_ns[k]`` the stamp
    of the first command of segment ``k`` (the ``done`` event's ``step_ns``), ``twist(k)``
    that segment's body ``(v, w)``, repeating every ``cycle`` segments. The sim publishes a
    sample at each stamp where the wheel speeds change (a late command applies on arrival),
    so the first sample from step ``k``'s stamp on that shows segment ``k``'s twist is
    stamped when the step's first command was applied: that less the command's stamp is the
    step's lag (the DDS delivery and the sim's executor). Walked in order, so a lag longer
    than a segment is measured too; a step whose twist never shows (its commands lost, or
    overwritten in a full reader history) is NaN and the walk goes on with the next steps
    (within a cycle). Returns ``(lags, ticks)``: the lag (s) of steps 1, 2, ..., and a mask
    of the samples that are not speed changes (the timer's ticks: the twist of the sample
    before).
    """
    import numpy as np

    stamps = np.asarray(stamps, dtype=np.int64)
    v, w = np.asarray(v, dtype=np.float64), np.asarray(w, dtype=np.float64)
    changed = np.ones(len(stamps), dtype=bool)
    changed[1:] = (np.abs(np.diff(v)) > tolerance) | (np.abs(np.diff(w)) > tolerance)
    want = np.array([twist(k) for k in range(len(step_ns))], dtype=np.float64).reshape(-1, 2)
    due = np.asarray(step_ns, dtype=np.int64)
    lags = np.full(len(step_ns) - 1, np.nan)
    k = 1
    for i in np.flatnonzero(changed):
        if k >= len(step_ns):
            break
        ahead = slice(k, min(k + cycle - 1, len(step_ns)))
        match = np.flatnonzero((stamps[i] >= due[ahead])
                               & (np.abs(want[ahead, 0] - v[i]) <= tolerance)
                               & (np.abs(want[ahead, 1] - w[i]) <= tolerance))
        if len(match):
            j = k + int(match[0])
            lags[j - 1] = (stamps[i] - due[j]) / S
            k = j + 1
    return lags, ~changed


def run_commands(args: argparse.Namespace, node: Any) -> int:
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from planar_robot import adapters
    from planar_robot.qos import COMMAND

    kinds = set(args.kinds.split(','))
    pubs: dict[str, Any] = {}
    if 'wheel_cmd' in kinds:
        pubs['wheel_cmd'] = node.create_publisher(JointState, 'wheel_cmd', COMMAND)
    if 'float64' in kinds:
        pubs['left'] = node.create_publisher(Float64, 'wheel_left/velocity', COMMAND)
        pubs['right'] = node.create_publisher(Float64, 'wheel_right/velocity', COMMAND)
    if not pubs:
        print('error: --kinds must name wheel_cmd and/or float64', file=sys.stderr)
        return 2
    if not wait_matched(list(pubs.values()), 1, MATCH_TIMEOUT):
        print('error: no subscriber for the commands', file=sys.stderr)
        return 1
    time.sleep(args.settle)  # let the subscriber match back (a fixed settle, not a test)
    period_ns = round(S / args.rate)
    n = round(args.duration * args.rate)
    segment_ns = round(args.segment * S)
    joints = ['left_wheel_joint', 'right_wheel_joint']
    msg = JointState()
    msg.name = joints
    left_msg, right_msg = Float64(), Float64()
    t0 = time.time_ns()
    emit('start', t0_ns=t0, rate=args.rate, n=n, kinds=sorted(kinds))
    max_late = 0
    step_ns: list[int] = []  # the stamp of each segment's first command
    for i in range(n):
        target = t0 + i * period_ns
        now = time.time_ns()
        if now < target:
            time.sleep((target - now) / S)
            now = time.time_ns()
        max_late = max(max_late, now - target)
        k = i * period_ns // segment_ns  # the schedule's segment: a late loop skips none
        if k == len(step_ns):
            step_ns.append(now)
        vl, vr = speeds(k, args.left, args.right, args.step, args.cycle)
        if 'wheel_cmd' in pubs:
            msg.header.stamp = adapters.ns_to_stamp(now)
            msg.velocity = [vl / args.wheel_radius, vr / args.wheel_radius]
            pubs['wheel_cmd'].publish(msg)
        if 'left' in pubs:
            left_msg.data, right_msg.data = vl, vr
            pubs['left'].publish(left_msg)
            pubs['right'].publish(right_msg)
    elapsed = (time.time_ns() - t0) / S
    acked = all(p.wait_for_all_acked(_duration(5.0)) for p in pubs.values())
    emit('done', published=n, elapsed_s=elapsed, rate=(n - 1) / elapsed if n > 1 else 0.0,
         max_late_s=max_late / S, acked=acked, end_ns=time.time_ns(), step_ns=step_ns)
    return 0


def _duration(seconds: float) -> Any:
    from rclpy.duration import Duration

    return Duration(nanoseconds=round(seconds * S))


class _Stream:
    """One counter topic: its publisher, message, rate and count."""

    def __init__(self, node: Any, spec: str, depth: int) -> None:
        from nav_msgs.msg import Odometry
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64

        name, kind, rate = spec.split(':')
        types = {'Float64': Float64, 'Odometry': Odometry}
        if kind not in types:
            raise ValueError(f'--topic {spec}: type must be one of {sorted(types)}')
        self.name, self.kind, self.rate = name, kind, float(rate)
        self.msg = types[kind]()
        qos = QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE)
        self.pub = node.create_publisher(types[kind], name, qos)
        self.sent = 0
        self.warmup = 0

    def send(self, value: float) -> None:
        if self.kind == 'Float64':
            self.msg.data = value
        else:
            self.msg.pose.pose.position.x = value
        self.pub.publish(self.msg)


def run_counter(args: argparse.Namespace, node: Any) -> int:
    try:
        streams = [_Stream(node, spec, args.depth) for spec in args.topic]
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2

    def warm() -> None:
        for s in streams:
            s.warmup += 1
            s.send(-float(s.warmup))

    if not wait_matched([s.pub for s in streams], 1, MATCH_TIMEOUT, idle=warm):
        print('error: no subscriber for the streams', file=sys.stderr)
        return 1
    settle = time.monotonic() + args.settle
    while time.monotonic() < settle:
        warm()
        time.sleep(0.01)
    t0 = time.time_ns()
    emit('start', t0_ns=t0, streams={s.name: s.rate for s in streams})
    end_ns = t0 + round(args.duration * S)
    max_late = 0
    while True:
        now = time.time_ns()
        if now >= end_ns:
            break
        # every stream catches up to floor(elapsed * rate) messages
        for s in streams:
            due = math.floor((now - t0) * s.rate / S) + 1
            while s.sent < due:
                s.send(float(s.sent))
                s.sent += 1
        late = time.time_ns() - now
        max_late = max(max_late, late)
        time.sleep(args.burst)
    elapsed = (time.time_ns() - t0) / S
    acked = {s.name: s.pub.wait_for_all_acked(_duration(20.0)) for s in streams}
    emit('done', published={s.name: s.sent for s in streams},
         warmup={s.name: s.warmup for s in streams}, elapsed_s=elapsed,
         rate=sum(s.sent for s in streams) / elapsed, max_burst_s=max_late / S, acked=acked)
    return 0


def parser() -> argparse.ArgumentParser:
    """The command line."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest='mode', required=True)
    c = sub.add_parser('commands', help='wheel commands into diffdrive_sim')
    c.add_argument('--rate', type=float, default=1000.0)
    c.add_argument('--duration', type=float, default=60.0)
    c.add_argument('--kinds', default='wheel_cmd,float64')
    c.add_argument('--left', type=float, default=0.2)
    c.add_argument('--right', type=float, default=0.1)
    c.add_argument('--step', type=float, default=0.02)
    c.add_argument('--segment', type=float, default=1.0)
    c.add_argument('--cycle', type=int, default=4, help='segments before the speeds repeat')
    c.add_argument('--wheel-radius', type=float, default=0.05)
    c.add_argument('--settle', type=float, default=0.5)
    k = sub.add_parser('counter', help='numbered streams for a recorder')
    k.add_argument('--topic', action='append', required=True, metavar='NAME:TYPE:RATE')
    k.add_argument('--duration', type=float, default=30.0)
    k.add_argument('--depth', type=int, default=10_000)
    k.add_argument('--burst', type=float, default=0.0005,
                   help='sleep between bursts (s)')
    k.add_argument('--settle', type=float, default=1.0)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point."""
    args = parser().parse_args(argv)
    import rclpy

    rclpy.init()
    node = rclpy.create_node(f'load_publisher_{os.getpid()}')
    try:
        if args.mode == 'commands':
            return run_commands(args, node)
        return run_counter(args, node)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
