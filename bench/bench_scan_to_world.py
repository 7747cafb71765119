"""Benchmark: scan_to_world's scan path against laser_geometry-style Python, one run.

The project's lab scan (``data/laserscan.dat``, 361 beams; ``--scan`` for another file)
projected into ``odom`` as cloud records (x, y, z float32, index uint32). In one process:

A. projection only (scan ranges + laser2odom -> records): ``scan_cloud`` (with its input
   checks, ``check_transform`` included) vs three loops:
   laser_geometry's Python port's way of building points (a vectorized cos/sin map, then
   per beam: check the range, take the map's column, append a point; here also
   transformed, ``T @ p``, since that port stops in the laser frame), a plain
   ``T @ [r cos a, r sin a, 1]`` per beam (numpy), and the same with scalar ``math`` only;
B. the node's whole path, ``ScanToWorld.project()`` (LaserScan -> frame lookup at the stamp
   -> PointCloud2 in odom) on a real node, and its parts, vs a projectLaser-style
   projection: what laser_geometry 2.7.0's Python ``LaserProjection.projectLaser`` does
   (ranges times a cached cos/sin map with numpy, a Python loop appending each valid beam
   as a list, then sensor_msgs_py's ``create_cloud``: tuples into a structured array,
   copied into an ``array.array('B')``), written here since neither package is a
   dependency; its cloud stays in the laser frame, as theirs does;
C. per-beam stamps (``time_increment`` > 0): one vectorized lookup of the 361 stamps vs a
   loop that looks up and applies each beam's transform;
D. ``FrameGraph.lookup`` of a two-link chain (odom -> base_link dynamic, base_link -> laser
   static) at one stamp between two samples, both interpolation rules.

The loops read the message's float32 ranges or the file's float64 ones: the checks'
~1e-6 m differences are that rounding; the node's records are compared bit for bit with
the per-beam formula's (same float32 ranges).

Prints figures and ratios (goals: the node's ``project()`` >= 10x the projectLaser-style
projection; lookup < 5 us; >= 20x the per-beam loops); asserts nothing. The machine is shared:
figures are the best of several repeats. Run: ``source setup.bash && python
bench/bench_scan_to_world.py [--scan FILE]``. The node runs on a private domain id, DDS on
loopback.
"""

from __future__ import annotations

import argparse
import array
from collections.abc import Callable
import math
import os
from pathlib import Path
import sys
import timeit

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from sensor_msgs.msg import PointCloud2, PointField  # noqa: E402

from planar_robot import adapters  # noqa: E402
from planar_robot.frames import FrameGraph  # noqa: E402
from planar_robot.nodes.scan_to_world import ScanToWorld  # noqa: E402
from planar_robot.projection import beam_stamps, cloud_dtype, scan_cloud  # noqa: E402
from planar_robot.scan import angle_increment_for, load_scan  # noqa: E402
from planar_robot.se2 import check_transform, pose_to_matrix  # noqa: E402
from planar_robot.testing.fixtures import claim_domain_id  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RANGE_MIN, RANGE_MAX = 0.02, 30.0
ANGLE_MIN = -math.pi / 2
T0 = 1_700_000_000 * 10**9
TIME_INCREMENT = 1e-4
MOUNT = (0.2, 0.0, math.pi)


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


class ProjectLaserStyle:
    """What laser_geometry 2.7.0's ``LaserProjection.projectLaser`` does, step for step.

    A cos/sin map cached per scan geometry; per scan: ranges times the map (numpy), fields
    x, y, z float32 (+ intensity float32 when the scan has them) + index int32, a Python
    loop over the beams (``range_min <= r < range_max``, as theirs) appending
    ``[x, y, 0, (intensity,) i]`` lists, then sensor_msgs_py's ``create_cloud``: the lists
    as tuples into a structured array of the fields' dtype, its bytes into an
    ``array.array('B')``, a ``PointCloud2`` in the scan's frame.
    """

    def __init__(self) -> None:
        self._key: tuple[int, float, float] | None = None
        self._cos_sin = np.empty((2, 0))

    def project(self, scan: object) -> PointCloud2:
        """The scan's cloud in its own frame (no transform)."""
        n = len(scan.ranges)
        ranges = np.array(scan.ranges)
        key = (n, scan.angle_min, scan.angle_max)
        if key != self._key:
            angles = scan.angle_min + np.arange(n) * scan.angle_increment
            self._cos_sin = np.array([np.cos(angles), np.sin(angles)])
            self._key = key
        output = ranges * self._cos_sin
        fields = [PointField(name=name, offset=4 * k, datatype=PointField.FLOAT32, count=1)
                  for k, name in enumerate('xyz')]
        intensity = len(scan.intensities) > 0
        if intensity:
            fields.append(PointField(name='intensity', offset=12, datatype=PointField.FLOAT32,
                                     count=1))
        fields.append(PointField(name='index', offset=4 * len(fields),
                                 datatype=PointField.INT32, count=1))
        points = []
        for i in range(n):
            ri = scan.ranges[i]
            if scan.range_min <= ri < scan.range_max:
                point = output[:, i].tolist()
                point.append(0)
                if intensity:
                    point.append(scan.intensities[i])
                point.append(i)
                points.append(point)
        return _create_cloud(scan.header, fields, points)


def _create_cloud(header: object, fields: list[PointField], points: list) -> PointCloud2:
    """sensor_msgs_py ``point_cloud2.create_cloud`` for a list of per-point lists."""
    kinds = {PointField.FLOAT32: '<f4', PointField.INT32: '<i4'}
    dtype = np.dtype({'names': [f.name for f in fields],
                      'formats': [kinds[f.datatype] for f in fields],
                      'offsets': [f.offset for f in fields]})
    records = np.array(list(map(tuple, points)), dtype=dtype)
    data = array.array('B')
    data.frombytes(memoryview(records).cast('B'))
    cloud = PointCloud2(header=header, height=1, width=records.shape[0], is_dense=False,
                        is_bigendian=sys.byteorder != 'little', fields=fields,
                        point_step=dtype.itemsize, row_step=dtype.itemsize * records.shape[0])
    cloud.data = data
    return cloud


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


def per_call(fn: Callable[[], object], number: int, repeat: int = 7) -> float:
    """Best of ``repeat`` repeats of ``number`` calls, per call (s)."""
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number


def feed(graph: FrameGraph) -> None:
    """2 s of odometry at 50 Hz (the robot driving an arc) and the laser's mount."""
    graph.set_transform('base_link', 'laser', 0, MOUNT, static=True)
    for k in range(101):
        graph.set_transform('odom', 'base_link', T0 + k * 20_000_000,
                            [5.0 + 0.02 * k, -7.0 + 0.01 * k, -math.pi / 4 + 0.005 * k])


def main(argv: list[str] | None = None) -> int:
    """Time every variant and print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--scan', type=Path, default=ROOT / 'data' / 'laserscan.dat',
                        help='scan file (first row used); default: the package data')
    args = parser.parse_args(argv)
    ranges = load_scan(args.scan)[0]
    n = ranges.size
    inc = angle_increment_for(n, ANGLE_MIN, math.pi / 2)
    laser2odom = pose_to_matrix(5.0, -7.0, -math.pi / 4) @ pose_to_matrix(*MOUNT)
    graphs = {rule: FrameGraph(interpolation=rule) for rule in ('arc', 'linear')}
    for graph in graphs.values():
        feed(graph)
    graph = graphs['arc']
    stamp = T0 + 1_234_567_890
    still = adapters.laser_scan(ranges, 'laser', stamp, ANGLE_MIN, inc, RANGE_MIN, RANGE_MAX)
    f32 = np.asarray(still.ranges, dtype=np.float64)  # the message's ranges, as read
    print(f'scan: {args.scan} ({n} beams)')

    def vec_one() -> np.ndarray:
        r, intensities = adapters.scan_arrays(still)
        return scan_cloud(r, still.angle_min, still.angle_increment, still.range_min,
                          still.range_max, laser2odom, intensities)

    def vec_per_beam() -> np.ndarray:
        laser2odom_i = graph.lookup('odom', 'laser', beam_stamps(stamp, n, TIME_INCREMENT))
        return scan_cloud(ranges, ANGLE_MIN, inc, RANGE_MIN, RANGE_MAX, laser2odom_i,
                          check=False)

    reference = ProjectLaserStyle()
    with claim_domain_id() as did:
        rclpy.init(domain_id=did)
        try:
            node = ScanToWorld()
            feed(node.graph)
            node_cloud = adapters.point_cloud_array(node.project(still))
            laser_cloud = adapters.point_cloud_array(reference.project(still))
            # The cloud points, in the laser frame, the node's way (identity transform).
            ours_in_laser = scan_cloud(f32, still.angle_min, still.angle_increment,
                                       still.range_min, still.range_max, np.eye(3))
            checks(node_cloud, laser_cloud, ours_in_laser, still, f32, inc, vec_one(),
                   vec_per_beam(), graph, stamp, ranges, laser2odom)
            rows = timings(node, still, reference, graphs, stamp, vec_one, vec_per_beam,
                           ranges, f32, inc, laser2odom)
            node.destroy_node()
        finally:
            rclpy.try_shutdown()
    report(rows, n)
    return 0


def checks(node_cloud: np.ndarray, laser_cloud: np.ndarray, ours_in_laser: np.ndarray,
           still: object, f32: np.ndarray, inc: float, vec_one: np.ndarray,
           vec_per_beam: np.ndarray, graph: FrameGraph, stamp: int, ranges: np.ndarray,
           laser2odom: np.ndarray) -> None:
    """Print how each fast variant's records compare with its reference's."""
    laser2odom_t = graph.lookup('odom', 'laser', stamp)
    pairs = [
        ('A scan_cloud', vec_one, loop_laser_geometry(still, laser2odom)),
        ('A numpy loop', loop_numpy(ranges, inc, laser2odom),
         loop_laser_geometry(still, laser2odom)),
        ('A scalar loop', loop_math(ranges, inc, laser2odom),
         loop_laser_geometry(still, laser2odom)),
        ('B project()', node_cloud, loop_numpy(f32, inc, laser2odom_t)),
        ('B laser frame', ours_in_laser, laser_cloud),
        ('C per-beam', vec_per_beam, loop_per_beam_lookup(graph, stamp, ranges, inc)),
    ]
    for name, out, ref in pairs:
        same = min(out.size, ref.size)
        diff = max(float(np.max(np.abs(out[f][:same].astype(np.float64) - ref[f][:same])))
                   for f in 'xy') if same else 0.0
        unequal = sum(int(np.sum(out[f][:same] != ref[f][:same])) for f in 'xy')
        print(f'check {name:<14} vs its reference: {out.size} / {ref.size} points, '
              f'max |dx|, |dy| = {diff:.1e} m, float32 coordinates differing: {unequal}, '
              f'same beams: {bool(np.array_equal(out["index"], ref["index"]))}')


Row = tuple[str, float, list[tuple[str, float]]]


def timings(node: ScanToWorld, still: object, reference: ProjectLaserStyle,
            graphs: dict[str, FrameGraph], stamp: int, vec_one: Callable[[], object],
            vec_per_beam: Callable[[], object], ranges: np.ndarray, f32: np.ndarray,
            inc: float, laser2odom: np.ndarray) -> list[Row]:
    """Per-call times (s) of the fast variants and their references."""
    graph = graphs['arc']
    r, intensities = adapters.scan_arrays(still)
    T = graph.lookup('odom', 'laser', stamp)
    records = scan_cloud(r, still.angle_min, still.angle_increment, still.range_min,
                         still.range_max, T, intensities, check=False)
    stamps = beam_stamps(stamp, ranges.size, TIME_INCREMENT)
    project_s = per_call(lambda: node.project(still), 2000)
    lg_s = per_call(lambda: reference.project(still), 100)
    for _ in range(2):  # interleaved again: the shared machine's noise, best of each
        project_s = min(project_s, per_call(lambda: node.project(still), 2000))
        lg_s = min(lg_s, per_call(lambda: reference.project(still), 100))
    return [
        ('A projection only', per_call(vec_one, 5000), [
            ('loop, laser_geometry style', per_call(
                lambda: loop_laser_geometry(still, laser2odom), 50)),
            ('loop, numpy T @ p per beam', per_call(
                lambda: loop_numpy(ranges, inc, laser2odom), 50)),
            ('loop, scalar math per beam', per_call(
                lambda: loop_math(ranges, inc, laser2odom), 200))]),
        ('  of which check_transform', per_call(lambda: check_transform(laser2odom), 20000),
         []),
        ('B ScanToWorld.project()', project_s, [
            ('projectLaser style (laser)', lg_s),
            ('loop to odom, lg style', per_call(
                lambda: adapters.point_cloud(loop_laser_geometry(
                    still, graph.lookup('odom', 'laser', stamp)), 'odom', stamp), 50))]),
        ('  part: scan_arrays', per_call(lambda: adapters.scan_arrays(still), 20000), []),
        ('  part: lookup (arc)', per_call(lambda: graph.lookup('odom', 'laser', stamp),
                                          20000), []),
        ('  part: scan_cloud', per_call(
            lambda: scan_cloud(r, still.angle_min, still.angle_increment, still.range_min,
                               still.range_max, T, intensities, check=False), 5000), []),
        ('  part: point_cloud', per_call(
            lambda: adapters.point_cloud(records, 'odom', stamp), 5000), []),
        ('C per-beam stamps', per_call(vec_per_beam, 1000), [
            ('loop, lookup per beam', per_call(
                lambda: loop_per_beam_lookup(graph, stamp, ranges, inc), 3))]),
        ('D lookup, 1 stamp, arc', per_call(lambda: graph.lookup('odom', 'laser', stamp),
                                            20000), []),
        ('D lookup, 1 stamp, linear', per_call(
            lambda: graphs['linear'].lookup('odom', 'laser', stamp), 20000), []),
        ('D lookup, 361 stamps, arc', per_call(
            lambda: graph.lookup('odom', 'laser', stamps), 2000), []),
        ('D lookup, 361 stamps, lin.', per_call(
            lambda: graphs['linear'].lookup('odom', 'laser', stamps), 2000), []),
    ]


def report(rows: list[Row], n: int) -> None:
    """Print the table: time per call, throughput for whole scans, ratios to references."""
    print(f'\n{n}-beam scan, best of 7 repeats; us per call (Mp/s for whole scans)')
    print(f'{"":<28} {"ours":<24} {"reference":<30} {"":>20} ratio')
    for name, ours, refs in rows:
        scan_level = name[0] in 'ABC' and not name.startswith('  ')
        left = f'{ours * 1e6:8.2f} us' + (f' {n / ours / 1e6:6.2f} Mp/s' if scan_level else '')
        if not refs:
            print(f'{name:<28} {left}')
        for k, (ref_name, ref) in enumerate(refs):
            print(f'{name if k == 0 else "":<28} {left if k == 0 else "":<24} {ref_name:<30} '
                  f'{ref * 1e6:9.2f} us {n / ref / 1e6:5.2f} Mp/s {ref / ours:6.1f}x')
    by_name = {name: (ours, refs) for name, ours, refs in rows}
    project_s, (_, lg_s) = by_name['B ScanToWorld.project()'][0], by_name[
        'B ScanToWorld.project()'][1][0]
    lookup_s = by_name['D lookup, 1 stamp, arc'][0]
    print(f'goals: project() >= 10x the projectLaser-style projection: {lg_s / project_s:.1f}x '
          f'({project_s * 1e3:.4f} ms vs {lg_s * 1e3:.4f} ms); lookup of the two-link chain '
          f'at one stamp < 5 us: {lookup_s * 1e6:.2f} us; >= 20x the per-beam loops: A '
          f'{by_name["A projection only"][1][0][1] / by_name["A projection only"][0]:.0f}x '
          f'(laser_geometry style), C '
          f'{by_name["C per-beam stamps"][1][0][1] / by_name["C per-beam stamps"][0]:.0f}x '
          '(its loop looks up each beam at ~3 us now, not 35)')


if __name__ == '__main__':
    sys.exit(main())
