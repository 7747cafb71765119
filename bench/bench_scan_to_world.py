"""Benchmark: scan_to_world's projection, vectorized vs per-beam Python loops, one run.

The project's lab scan (``data/laserscan.dat``, 361 beams) projected into ``odom`` as cloud
records (x, y, z float32, index uint32). Three comparisons, each at equal scope:

A. projection only (scan ranges + laser2odom -> records): ``project_scan`` + ``cloud_array``
   vs three loops: laser_geometry's Python port's way of building points (a vectorized
   cos/sin map, then per beam: check the range, take the map's column, append a point;
   here also transformed, ``T @ p``, since that port stops in the laser frame), a plain
   ``T @ [r cos a, r sin a, 1]`` per beam (numpy), and the same with scalar ``math`` only;
B. the node's whole path for one scan (LaserScan -> frame lookup at the stamp ->
   PointCloud2) vs the same path with the laser_geometry-style loop in the middle;
C. per-beam stamps (``time_increment`` > 0): one vectorized lookup of the 361 stamps vs a
   loop that looks up and applies each beam's transform.

The loops read the message's float32 ranges or the file's float64 ones: the checks'
~1e-6 m differences are that rounding.

Prints figures and ratios (goal: >= 20x the loop, < 0.2 ms per 361-beam scan); asserts
nothing. Run: ``source setup.bash && python bench/bench_scan_to_world.py``.
"""

from __future__ import annotations

from collections.abc import Callable
import math
from pathlib import Path
import timeit

import numpy as np

from planar_robot import adapters
from planar_robot.frames import FrameGraph
from planar_robot.projection import beam_stamps, cloud_array, cloud_dtype, project_scan
from planar_robot.scan import angle_increment_for, load_scan
from planar_robot.se2 import pose_to_matrix

ROOT = Path(__file__).resolve().parents[1]
RANGE_MIN, RANGE_MAX = 0.02, 30.0
ANGLE_MIN = -math.pi / 2
T0 = 1_700_000_000 * 10**9
TIME_INCREMENT = 1e-4


def loop_numpy(ranges: np.ndarray, inc: float, laser2odom: np.ndarray) -> np.ndarray:
    """One beam at a time: polar -> homogeneous point -> ``T @ p`` -> a tuple in a list."""
    rows = []
    for i, r in enumerate(ranges):
        if not (math.isfinite(r) and RANGE_MIN <= r <= RANGE_MAX):
            continue
        a = ANGLE_MIN + i * inc
        p = laser2odom @ np.array([r * math.cos(a), r * math.sin(a), 1.0])
        rows.append((p[0], p[1], 0.0, i))
    return np.array(rows, dtype=cloud_dtype(False))


def loop_math(ranges: np.ndarray, inc: float, laser2odom: np.ndarray) -> np.ndarray:
    """One beam at a time with scalar ``math`` only (the cheapest a Python loop gets)."""
    (c, ms, tx), (s, _, ty) = laser2odom[0].tolist(), laser2odom[1].tolist()
    rows = []
    for i, r in enumerate(ranges.tolist()):
        if not (math.isfinite(r) and RANGE_MIN <= r <= RANGE_MAX):
            continue
        a = ANGLE_MIN + i * inc
        x, y = r * math.cos(a), r * math.sin(a)
        rows.append((c * x + ms * y + tx, s * x + c * y + ty, 0.0, i))
    return np.array(rows, dtype=cloud_dtype(False))


def loop_laser_geometry(msg: object, laser2odom: np.ndarray) -> np.ndarray:
    """laser_geometry's Python way: vectorized cos/sin map, then a list built beam by beam."""
    n = len(msg.ranges)
    angles = msg.angle_min + np.arange(n) * msg.angle_increment
    output = np.asarray(msg.ranges) * np.array([np.cos(angles), np.sin(angles)])
    points = []
    for i in range(n):
        ri = msg.ranges[i]
        if msg.range_min <= ri <= msg.range_max:
            x, y = output[:, i].tolist()
            p = laser2odom @ np.array([x, y, 1.0])
            points.append((p[0], p[1], 0.0, i))
    return np.array(points, dtype=cloud_dtype(False))


def loop_per_beam_lookup(graph: FrameGraph, stamp: int, ranges: np.ndarray,
                         inc: float) -> np.ndarray:
    """A loop that looks up each beam's transform at its own time, then applies it."""
    rows = []
    for i, r in enumerate(ranges.tolist()):
        if not (math.isfinite(r) and RANGE_MIN <= r <= RANGE_MAX):
            continue
        T = graph.lookup('odom', 'laser', stamp + round(i * TIME_INCREMENT * 1e9))
        a = ANGLE_MIN + i * inc
        p = T @ np.array([r * math.cos(a), r * math.sin(a), 1.0])
        rows.append((p[0], p[1], 0.0, i))
    return np.array(rows, dtype=cloud_dtype(False))


def per_scan_seconds(fn: Callable[[], object], number: int) -> float:
    """Best of 5 repeats of ``number`` calls, per call (s)."""
    return min(timeit.repeat(fn, number=number, repeat=5)) / number


def main() -> None:
    """Time every variant and print a table."""
    ranges = load_scan(ROOT / 'data' / 'laserscan.dat')[0]
    n = ranges.size
    inc = angle_increment_for(n, ANGLE_MIN, math.pi / 2)
    mount = (0.2, 0.0, math.pi)
    laser2odom = pose_to_matrix(5.0, -7.0, -math.pi / 4) @ pose_to_matrix(*mount)

    graph = FrameGraph()
    graph.set_transform('base_link', 'laser', 0, mount, static=True)
    for k in range(101):  # 2 s of odometry at 50 Hz, the robot driving an arc
        graph.set_transform('odom', 'base_link', T0 + k * 20_000_000,
                            [5.0 + 0.02 * k, -7.0 + 0.01 * k, -math.pi / 4 + 0.005 * k])
    stamp = T0 + 1_234_567_890
    still = adapters.laser_scan(ranges, 'laser', stamp, ANGLE_MIN, inc, RANGE_MIN, RANGE_MAX)

    def vec_one() -> np.ndarray:
        r, intensities = adapters.scan_arrays(still)
        points, index = project_scan(r, still.angle_min, still.angle_increment,
                                     still.range_min, still.range_max, laser2odom)
        return cloud_array(points, index, intensities)

    def node_path() -> object:
        r, intensities = adapters.scan_arrays(still)
        stamp_ns = adapters.stamp_to_ns(still.header.stamp)
        laser2odom_t = graph.lookup('odom', 'laser', stamp_ns)
        points, index = project_scan(r, still.angle_min, still.angle_increment,
                                     still.range_min, still.range_max, laser2odom_t)
        return adapters.point_cloud(cloud_array(points, index, intensities), 'odom', stamp_ns)

    def loop_path() -> object:
        stamp_ns = adapters.stamp_to_ns(still.header.stamp)
        laser2odom_t = graph.lookup('odom', 'laser', stamp_ns)
        return adapters.point_cloud(loop_laser_geometry(still, laser2odom_t), 'odom', stamp_ns)

    def vec_per_beam() -> np.ndarray:
        laser2odom_i = graph.lookup('odom', 'laser', beam_stamps(stamp, n, TIME_INCREMENT))
        points, index = project_scan(ranges, ANGLE_MIN, inc, RANGE_MIN, RANGE_MAX,
                                     laser2odom_i)
        return cloud_array(points, index)

    checks = [
        ('A vectorized', vec_one(), loop_laser_geometry(still, laser2odom)),
        ('A numpy loop', loop_numpy(ranges, inc, laser2odom),
         loop_laser_geometry(still, laser2odom)),
        ('A scalar loop', loop_math(ranges, inc, laser2odom),
         loop_laser_geometry(still, laser2odom)),
        ('B node path', adapters.point_cloud_array(node_path()),
         adapters.point_cloud_array(loop_path())),
        ('C vectorized', vec_per_beam(), loop_per_beam_lookup(graph, stamp, ranges, inc)),
    ]
    for name, out, ref in checks:
        diff = max(float(np.max(np.abs(out[f].astype(np.float64) - ref[f]))) for f in 'xy')
        print(f'check {name:<14} vs its loop: max |dx|, |dy| = {diff:.1e} m, '
              f'same beams: {bool(np.array_equal(out["index"], ref["index"]))}')

    pairs = [
        ('A projection only', per_scan_seconds(vec_one, 2000), [
            ('loop, laser_geometry style', per_scan_seconds(
                lambda: loop_laser_geometry(still, laser2odom), 50)),
            ('loop, numpy T @ p per beam', per_scan_seconds(
                lambda: loop_numpy(ranges, inc, laser2odom), 50)),
            ('loop, scalar math per beam', per_scan_seconds(
                lambda: loop_math(ranges, inc, laser2odom), 200))]),
        ('B scan msg -> PointCloud2', per_scan_seconds(node_path, 1000), [
            ('loop, laser_geometry style', per_scan_seconds(loop_path, 50))]),
        ('C per-beam stamps', per_scan_seconds(vec_per_beam, 500), [
            ('loop, lookup per beam', per_scan_seconds(
                lambda: loop_per_beam_lookup(graph, stamp, ranges, inc), 3))]),
    ]
    print(f'\n{n}-beam scan, best of 5 repeats; ms per scan and million points per second')
    print(f'{"":<27} {"vectorized":<24} {"per-beam loop":<45} ratio')
    for name, vec, loops in pairs:
        for k, (loop_name, loop) in enumerate(loops):
            left = f'{vec * 1e3:.4f} ms {n / vec / 1e6:5.2f} Mp/s' if k == 0 else ''
            print(f'{name if k == 0 else "":<27} {left:<24} {loop_name:<27} '
                  f'{loop * 1e3:6.3f} ms {n / loop / 1e6:4.2f} Mp/s {loop / vec:6.1f}x')
    print('goal: >= 20x faster than the per-beam loop and < 0.2 ms per 361-beam scan')


if __name__ == '__main__':
    main()
