"""Benchmark: laser_sim's scans per second, 361 and 1081 beams, the lab room and 1000 segments.

Rooms: the lab room (``data/room.yaml``, 20 segments) and a 1000-segment one made here (a
40 m x 40 m hall, 4 walls and 249 boxes of 0.5 m on a jittered grid; the laser in an aisle).
The robot drives an arc (1 m/s, 1.6 rad/s; poses at 50 Hz in a ``FrameGraph``); the laser
sweeps with ``time_increment = 1 / (10 Hz * beams)``. Per scan, best of several repeats:

A. ``cast_scan`` from one pose (an instantaneous scan, ``time_increment = 0``);
B. ``cast_scan`` from each beam's pose (the ``(N, 3, 3)`` lookup done beforehand);
C. the core path of one scan: the lookup at the N beam stamps, ``cast_scan``, ``measure``;
D. the node's ``LaserSim.scan()`` on a real node (C plus the ``LaserScan`` message);
E. the baseline: ``room.cast_rays`` called per beam, with that beam's origin and angle
   (what a per-beam loop over the core's caster does).

Prints the figures, scans per second and the ratios to E, and checks that A..D cast the same
ranges as E (to 1e-9 m, float32 for D); asserts nothing. Goal: >= 1000 scans/s for 361 beams
in the lab room (D). The machine is shared: figures are preliminary. Run:
``source setup.bash && python bench/bench_laser_sim.py``; the node runs on a private
domain id, DDS on loopback.
"""

from __future__ import annotations

from collections.abc import Callable
import math
import os
from pathlib import Path
import sys
import tempfile
import timeit

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

import numpy as np  # noqa: E402
import rclpy  # noqa: E402

from planar_robot.frames import FrameGraph  # noqa: E402
from planar_robot.laser import LaserSpec, cast_scan, measure  # noqa: E402
from planar_robot.nodes.laser_sim import LaserSim, _Pending  # noqa: E402
from planar_robot.room import Room, cast_rays, load_room  # noqa: E402
from planar_robot.se2 import matrix_to_pose  # noqa: E402
from planar_robot.testing.fixtures import claim_domain_id  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MOUNT = (0.2, 0.0, math.pi)
T0 = 1_700_000_000_000_000_000
RATE = 10.0
GOAL = 1000.0
"""scans/s for 361 beams in the lab room (the node's scan())."""


def per_call(fn: Callable[[], object], number: int, repeat: int = 5) -> float:
    """Best of ``repeat`` repeats of ``number`` calls, per call (s)."""
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number


def hall(path: Path) -> Path:
    """Write the 1000-segment room (4 walls, 249 boxes) as a room YAML; its path."""
    rng = np.random.default_rng(1000)
    lines = ['name: hall_1000', 'frame: odom', 'walls:',
             '  - [[-20.0, -20.0], [20.0, -20.0]]', '  - [[20.0, -20.0], [20.0, 20.0]]',
             '  - [[20.0, 20.0], [-20.0, 20.0]]', '  - [[-20.0, 20.0], [-20.0, -20.0]]',
             'boxes:']
    cells = [(i, j) for i in range(18) for j in range(18) if i not in (8, 9)][:249]
    for i, j in cells:  # a 2.2 m grid; the aisle i = 8, 9 (x near 0) is free
        x, y = -18.7 + 2.2 * i, -18.7 + 2.2 * j
        dx, dy = rng.uniform(-0.6, 0.6, 2)
        lines.append(f'  - {{center: [{x + dx:.4f}, {y + dy:.4f}], size: [0.5, 0.5], '
                     f'yaw: {rng.uniform(0, 1.5):.4f}}}')
    path.write_text('\n'.join(lines) + '\n')
    return path


def feed(graph: FrameGraph, start: tuple[float, float, float]) -> None:
    """2 s of an arc at 1 m/s, 1.6 rad/s, sampled at 50 Hz, and the laser's mount."""
    graph.set_transform('base_link', 'laser', 0, MOUNT, static=True)
    x, y, th = start
    v, w = 1.0, 1.6
    for k in range(101):
        t = 0.02 * k
        r = v / w
        graph.set_transform('odom', 'base_link', T0 + k * 20_000_000,
                            [x - r * math.sin(th) + r * math.sin(th + w * t),
                             y + r * math.cos(th) - r * math.cos(th + w * t), th + w * t])


def per_beam_baseline(room: Room, laser2world: np.ndarray, spec: LaserSpec) -> np.ndarray:
    """``cast_rays`` once per beam, from that beam's laser pose."""
    out = np.empty(spec.beams)
    angles = spec.angles()
    for i in range(spec.beams):
        x, y, th = matrix_to_pose(laser2world[i], check=False)
        out[i] = cast_rays(room.segments, [x, y], [th + angles[i]])[0]
    return out


def bench(name: str, room_file: Path, start: tuple[float, float, float],
          beams: int) -> list[tuple[str, float]]:
    """Time A..E for one room and beam count; print the checks; the rows.

    D calls the node's ``scan()`` on a scan item directly (no grid, no timer).
    """
    room = load_room(room_file)
    graph = FrameGraph()
    feed(graph, start)
    spec = LaserSpec.spanning(beams, -math.pi / 2, math.pi / 2,
                              time_increment=1.0 / (RATE * beams)).as_sent()
    stamp = T0 + 500_000_000
    stamps = spec.beam_stamps(stamp)
    one = graph.lookup('odom', 'laser', stamp)
    each = graph.lookup('odom', 'laser', stamps)
    caster = room.caster
    base = per_beam_baseline(room, each, spec)
    args = ['--ros-args', '-p', f'room_file:={room_file}', '-p', f'beams:={beams}']
    with claim_domain_id() as did:
        rclpy.init(args=args, domain_id=did)
        try:
            node = LaserSim()
            feed(node.graph, start)
            pending = _Pending(0, stamp)
            sent = np.asarray(node.scan(pending).ranges, dtype=np.float64)
            checks = {
                'A one pose vs E (at the stamp)': np.max(np.abs(
                    cast_scan(caster, one, spec)
                    - per_beam_baseline(room, np.repeat(one[None], beams, 0), spec))),
                'B per beam vs E': np.max(np.abs(cast_scan(caster, each, spec) - base)),
                'C core path vs E': np.max(np.abs(measure(cast_scan(
                    caster, graph.lookup('odom', 'laser', stamps), spec), spec) - base)),
                'D node scan() vs E (float32)': np.max(np.abs(sent - base)),
            }
            n = max(int(2000 * 20 / room.segments.shape[0] * 361 / beams), 5)
            rows = [
                ('A cast_scan, one pose', per_call(lambda: cast_scan(caster, one, spec), n)),
                ('B cast_scan, per-beam poses', per_call(
                    lambda: cast_scan(caster, each, spec), n)),
                ('C lookup + cast + measure', per_call(lambda: measure(cast_scan(
                    caster, graph.lookup('odom', 'laser', stamps), spec), spec), n)),
                ('D LaserSim.scan() (with the message)', per_call(
                    lambda: node.scan(pending), n)),
                ('E cast_rays per beam (baseline)', per_call(
                    lambda: per_beam_baseline(room, each, spec), max(n // 100, 2), 3)),
            ]
            node.destroy_node()
        finally:
            rclpy.try_shutdown()
    finite = int(np.isfinite(base).sum())
    print(f'\n{name}: {room.segments.shape[0]} segments, {beams} beams '
          f'({finite} hit within range_max)')
    for what, err in checks.items():
        print(f'  check {what}: max |dr| = {err:.2e} m')
    baseline = rows[-1][1]
    print(f'  {"":42s} {"us/scan":>10s} {"scans/s":>10s} {"vs E":>8s}')
    for what, t in rows:
        print(f'  {what:42s} {t * 1e6:10.1f} {1.0 / t:10.0f} {baseline / t:7.1f}x')
    return rows


def main() -> int:
    """Run every case; print the figures and the goal line."""
    print(__doc__.split('\n\n')[0])
    lab_start = (5.0, -7.0, -math.pi / 4)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        hall_file = hall(Path(tmp) / 'hall.yaml')
        for beams in (361, 1081):
            results[('lab', beams)] = bench('lab room', ROOT / 'data' / 'room.yaml', lab_start,
                                            beams)
            results[('hall', beams)] = bench('1000-segment hall', hall_file,
                                             (0.0, -1.0, math.pi / 2), beams)
    node_rate = 1.0 / results[('lab', 361)][3][1]
    print(f'\ngoal: >= {GOAL:g} scans/s at 361 beams in the lab room (node scan()): '
          f'{node_rate:.0f} scans/s ({node_rate / GOAL:.1f}x the goal; preliminary, '
          'shared machine)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
