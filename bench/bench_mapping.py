"""Benchmark: occupancy mapping of laser scans, vectorized chains vs per-beam Bresenham loops.

The lab room (``data/room.yaml``) ray-cast from the lab pose (5, -7, -pi/4) in ``odom`` with
the laser on its mount (0.2, 0, pi): ``laser2odom = base2odom @ laser2base``, 361 beams over
-pi/2..pi/2, at 0.05 m cells, and from five other poses inside the room.

A. Scans per second integrated into the map:

   - ``OccupancyMap.integrate`` (one scan's beams at once: cell-exact 4-connected chains,
     hit/miss counts by ``np.bincount``, the rules of ``planar_robot.occupancy``), alone and
     with ``scan_rays`` (scan ranges + laser2odom -> beams) in front of it;
   - a per-beam Bresenham loop in pure Python making the same updates (per scan: one miss
     per beam per cell, hits counted, no miss on a cell hit in the scan, summed, clamped,
     observed flags) into preallocated flat lists of the map's final size (no growth, no
     bounds checks: the loop's best case);
   - the same loop writing a numpy grid cell by cell (``grid[j, i] += miss``), the way
     Python mapping code is commonly written.

   Bresenham's 8-connected line visits ``max(|di|, |dj|) + 1`` cells per beam, fewer than
   the exact chain's ``|di| + |dj| + 1``: the loops do less work than the vectorized map.
   Times are process CPU time, in rounds that run all three back to back (the machine is
   shared: the ratio is the median over rounds, the rates the best round; preliminary).

B. The maps' precision and recall against the room (``score_map``) for scans from several
   poses, with range noise off and with 0.01 m (Gaussian, seeded), for the vectorized map
   and for the Bresenham loop's map; then the survey's scores for lighter miss increments.
   Two recalls: ``recall`` (of the room's segment-chain cells observed, the share occupied)
   and ``recall_hits`` (of the cells holding a true hit point, ``Room.hit_points`` from the
   laser's true pose, the share occupied: the issue's "boundary cells the laser saw").

C. The node's whole per-scan path on a real ``ScanToMap`` node (a private domain id, DDS on
   loopback; no message goes through DDS): the ``LaserScan`` message -> its arrays and the
   ``odom <- laser`` lookup (``ScanLookup.lookup``, the part shared with scan_to_world) ->
   ``scan_rays`` + ``OccupancyMap.integrate`` (``ScanToMap.integrate``), for a scan at one
   stamp and with per-beam stamps (``time_increment`` 1e-4 s, the robot driving), against
   the integration alone and the Bresenham loop.

D. The map message: ``ScanToMap.grid()`` (``occupancy()`` + ``adapters.occupancy_grid``) for
   the lab map and a 10^6-cell map, and how the generated ``OccupancyGrid.data`` setter takes
   each kind of value (int8 numpy array, ``array.array('b')``, ``bytes``, a list) with the
   field checks off and on (``ROS_PYTHON_CHECK_FIELDS``, per message ``check_fields``).

Prints figures and ratios (goal: >= 200 scans/s and >= 20x the loop); asserts nothing. Run:
``source setup.bash && python bench/bench_mapping.py``.
"""

from __future__ import annotations

import array
from collections.abc import Callable, Sequence
import math
import os
from pathlib import Path
import time
import timeit

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

from nav_msgs.msg import OccupancyGrid  # noqa: E402
import numpy as np  # noqa: E402
import rclpy  # noqa: E402

from planar_robot import adapters  # noqa: E402
from planar_robot.frames import FrameGraph  # noqa: E402
from planar_robot.lab.map_score import score_map  # noqa: E402
from planar_robot.nodes.scan_to_map import ScanToMap  # noqa: E402
from planar_robot.occupancy import (  # noqa: E402
    MapConfig,
    OccupancyMap,
    logodds_to_occupancy,
    scan_rays,
)
from planar_robot.room import Room, load_room  # noqa: E402
from planar_robot.scan import angle_increment_for, beam_angles  # noqa: E402
from planar_robot.se2 import pose_to_matrix  # noqa: E402
from planar_robot.testing.fixtures import claim_domain_id  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
BEAMS = 361
ANGLE_MIN = -math.pi / 2
INC = angle_increment_for(BEAMS, ANGLE_MIN, math.pi / 2)
RANGE_MIN, RANGE_MAX = 0.02, 30.0
LAB_POSE = (5.0, -7.0, -math.pi / 4)
LASER2BASE = pose_to_matrix(0.2, 0.0, math.pi)
ROOM2ODOM = pose_to_matrix(*LAB_POSE)   # data/room.yaml: the room frame is the lab pose
# robot poses in the room's frame (x: the lab robot's heading, y: its left), m and rad
ROOM_POSES = [(0.0, 0.0, 0.0), (-2.0, -1.5, 2.0), (-6.5, -2.0, -0.8), (-5.5, -6.2, 1.2),
              (-1.0, -6.0, 2.6), (-8.0, 0.0, -1.2)]


def base2odom_of(room_pose: Sequence[float]) -> np.ndarray:
    """The robot's ``base2odom`` (3, 3) for a pose given in the room's frame."""
    return ROOM2ODOM @ pose_to_matrix(*room_pose)


def survey_poses(count: int) -> list[tuple[float, float, float]]:
    """``count`` poses (room frame) on an ellipse around the room's middle, heading along it."""
    t = np.linspace(0.0, 2.0 * math.pi, count, endpoint=False)
    x, y = -3.8 + 4.0 * np.cos(t), -3.2 + 2.5 * np.sin(t)
    heading = np.arctan2(2.5 * np.cos(t), -4.0 * np.sin(t))
    return [(float(a), float(b), float(c)) for a, b, c in zip(x, y, heading)]


def scan_from(room: Room, room_pose: Sequence[float], noise: float,
              rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Ranges (m) seen from ``room_pose`` and the scan's ``laser2odom`` (3, 3)."""
    laser2odom = base2odom_of(room_pose) @ LASER2BASE
    ranges = room.cast(laser2odom, beam_angles(BEAMS, ANGLE_MIN, INC))
    if not (np.all(np.isfinite(ranges)) and np.max(ranges) > 1.0 and np.min(ranges) > 0.1):
        raise ValueError(f'pose {room_pose} is not in the free space of the room')
    return ranges + rng.normal(0.0, noise, BEAMS) if noise else ranges, laser2odom


class BresenhamLoop:
    """The same updates as ``OccupancyMap.integrate``, beam by beam, cell by cell, in Python."""

    def __init__(self, config: MapConfig, origin: np.ndarray, width: int, height: int) -> None:
        self.config = config
        self.origin = origin
        self.width, self.height = width, height
        self.logodds = [0.0] * (width * height)
        self.observed = [False] * (width * height)

    def integrate(self, origins: np.ndarray, endpoints: np.ndarray, hit: np.ndarray) -> None:
        """One scan: a Bresenham line per beam, misses then hits counted in dicts."""
        res, (ox, oy), w = self.config.resolution, self.origin.tolist(), self.width
        starts = np.broadcast_to(origins, endpoints.shape).tolist()
        hits: dict[int, int] = {}
        misses: dict[int, int] = {}
        for (sx0, sy0), (ex, ey), returned in zip(starts, endpoints.tolist(), hit.tolist()):
            x, y = math.floor((sx0 - ox) / res), math.floor((sy0 - oy) / res)
            x1, y1 = math.floor((ex - ox) / res), math.floor((ey - oy) / res)
            dx, dy = abs(x1 - x), -abs(y1 - y)
            sx, sy = (1 if x1 > x else -1), (1 if y1 > y else -1)
            err = dx + dy
            while x != x1 or y != y1:
                cell = y * w + x
                misses[cell] = misses.get(cell, 0) + 1
                e2 = 2 * err
                if e2 >= dy:
                    err += dy
                    x += sx
                if e2 <= dx:
                    err += dx
                    y += sy
            cell = y1 * w + x1
            if returned:
                hits[cell] = hits.get(cell, 0) + 1
            else:
                misses[cell] = misses.get(cell, 0) + 1
        lo, hi = self.config.min_logodds, self.config.max_logodds
        for cell, n in hits.items():
            self.logodds[cell] = min(max(self.logodds[cell] + n * self.config.hit, lo), hi)
            self.observed[cell] = True
        for cell, n in misses.items():
            if cell not in hits:
                self.logodds[cell] = min(max(self.logodds[cell] + n * self.config.miss, lo), hi)
                self.observed[cell] = True

    def occupancy(self) -> np.ndarray:
        """``(height, width)`` int8 values."""
        shape = (self.height, self.width)
        return logodds_to_occupancy(np.reshape(self.logodds, shape),
                                    np.reshape(self.observed, shape))


class NumpyIndexedLoop(BresenhamLoop):
    """The same loop writing a numpy grid cell by cell (``grid[j, i] += miss``), as is common."""

    def __init__(self, config: MapConfig, origin: np.ndarray, width: int, height: int) -> None:
        super().__init__(config, origin, width, height)
        self.grid = np.zeros((height, width))
        self.seen = np.zeros((height, width), dtype=bool)

    def integrate(self, origins: np.ndarray, endpoints: np.ndarray, hit: np.ndarray) -> None:
        """One scan: Bresenham per beam, hit cells first, then misses written per cell."""
        res, (ox, oy) = self.config.resolution, self.origin.tolist()
        lo, hi = self.config.min_logodds, self.config.max_logodds
        grid, seen = self.grid, self.seen
        starts = np.broadcast_to(origins, endpoints.shape)
        ends = np.floor((endpoints - self.origin) / res).astype(int)
        hit_cells = {(j, i) for (i, j), h in zip(ends.tolist(), hit.tolist()) if h}
        for (sx0, sy0), (x1, y1), returned in zip(starts.tolist(), ends.tolist(), hit.tolist()):
            x, y = int(math.floor((sx0 - ox) / res)), int(math.floor((sy0 - oy) / res))
            dx, dy = abs(x1 - x), -abs(y1 - y)
            sx, sy = (1 if x1 > x else -1), (1 if y1 > y else -1)
            err = dx + dy
            while True:
                if (x, y) == (x1, y1) and returned:
                    grid[y, x] = min(grid[y, x] + self.config.hit, hi)
                    seen[y, x] = True
                    break
                if (y, x) not in hit_cells:
                    grid[y, x] = max(grid[y, x] + self.config.miss, lo)
                    seen[y, x] = True
                if (x, y) == (x1, y1):
                    break
                e2 = 2 * err
                if e2 >= dy:
                    err += dy
                    x += sx
                if e2 <= dx:
                    err += dx
                    y += sy

    def occupancy(self) -> np.ndarray:
        """``(height, width)`` int8 values."""
        return logodds_to_occupancy(self.grid, self.seen)


def rounds(fns: Sequence[Callable[[], object]], numbers: Sequence[int], scans: int,
           count: int = 7) -> list[np.ndarray]:
    """Per-scan CPU seconds of each of ``fns`` (``scans`` scans a call) in ``count`` rounds.

    Each round runs every function ``numbers[i]`` times back to back, so that a ratio of two
    of them in one round sees the same load on the shared machine.
    """
    out = np.zeros((len(fns), count))
    for k in range(count):
        for i, (fn, number) in enumerate(zip(fns, numbers)):
            out[i, k] = timeit.timeit(fn, number=number, timer=time.process_time) / (
                number * scans)
    return list(out)


def _rate(seconds: np.ndarray) -> str:
    best = float(seconds.min())
    return f'{best * 1e3:7.3f} ms {1 / best:6.0f} scans/s'


def _ratio(loop: np.ndarray, vec: np.ndarray) -> str:
    return f'{float(np.median(loop / vec)):5.1f}x'


def true_hits(room: Room, poses: Sequence[Sequence[float]]) -> np.ndarray:
    """``(M, 2)`` true hit points (m, odom) of one scan from each pose (NaN: no wall seen)."""
    angles = beam_angles(BEAMS, ANGLE_MIN, INC)
    return np.concatenate([room.hit_points(base2odom_of(pose) @ LASER2BASE, angles, RANGE_MIN,
                                           RANGE_MAX) for pose in poses])


def build(config: MapConfig, room: Room, poses: Sequence[Sequence[float]], noise: float,
          seed: int) -> tuple[OccupancyMap, list[tuple[np.ndarray, np.ndarray, np.ndarray]]]:
    """A map of one scan from each pose, and the scans' beams."""
    rng = np.random.default_rng(seed)
    m = OccupancyMap(config)
    scans = []
    for pose in poses:
        ranges, laser2odom = scan_from(room, pose, noise, rng)
        scans.append(scan_rays(ranges, ANGLE_MIN, INC, RANGE_MIN, RANGE_MAX, laser2odom))
        m.integrate(*scans[-1])
    return m, scans


def main() -> None:
    """Time both ways, then score the maps; print tables."""
    room = load_room(ROOT / 'data' / 'room.yaml')
    config = MapConfig(resolution=0.05)
    rng = np.random.default_rng(0)
    ranges, laser2odom = scan_from(room, ROOM_POSES[0], 0.0, rng)
    beams = scan_rays(ranges, ANGLE_MIN, INC, RANGE_MIN, RANGE_MAX, laser2odom)
    lab_map, _ = build(config, room, ROOM_POSES, 0.0, 0)      # grown over every pose
    cells = np.abs(np.floor(lab_map.lattice_coordinates(beams[1]))
                   - np.floor(lab_map.lattice_coordinates(beams[0][None]))).sum(axis=1) + 1

    def vec_scan() -> None:
        lab_map.integrate(*scan_rays(ranges, ANGLE_MIN, INC, RANGE_MIN, RANGE_MAX, laser2odom))

    loops = {'lists': BresenhamLoop(config, lab_map.origin, lab_map.width, lab_map.height),
             'numpy': NumpyIndexedLoop(config, lab_map.origin, lab_map.width, lab_map.height)}
    print(f'lab scan: {BEAMS} beams, ranges {ranges.min():.2f}..{ranges.max():.2f} m, '
          f'{int(cells.sum())} chain cells at {config.resolution} m '
          f'(map {lab_map.width} x {lab_map.height} cells)')
    print('\nA. scans integrated per second (process CPU time; best of 7 rounds, each round the '
          'vectorized\n   map and the loops back to back; ratio: median over rounds; machine '
          'shared: preliminary)')
    print(f'{"scans":<13} {"vectorized":<25} {"loop, Python lists":<26} {"ratio":>6}   '
          f'{"loop, numpy cell indexing":<26} {"ratio":>6}')
    for name, poses in (('lab pose', ROOM_POSES[:1]), ('all 6 poses', ROOM_POSES)):
        scans = [build(config, room, [p], 0.0, 0)[1][0] for p in poses]
        vec, lists, numpy_loop = rounds([
            lambda scans=scans: [lab_map.integrate(*s) for s in scans],
            lambda scans=scans: [loops['lists'].integrate(*s) for s in scans],
            lambda scans=scans: [loops['numpy'].integrate(*s) for s in scans]],
            [60, 2, 1], len(scans))
        print(f'{name:<13} {_rate(vec)}   {_rate(lists)}  {_ratio(lists, vec)}   '
              f'{_rate(numpy_loop)}  {_ratio(numpy_loop, vec)}')
    (full,) = rounds([vec_scan], [60], 1)
    print(f'{"lab pose":<13} {_rate(full)}   (scan_rays + integrate: ranges + laser2odom -> map)')
    print('goal: >= 200 scans/s and >= 20x the loop')
    fresh, _ = build(config, room, ROOM_POSES, 0.0, 0)
    checks = [BresenhamLoop(config, fresh.origin, fresh.width, fresh.height),
              NumpyIndexedLoop(config, fresh.origin, fresh.width, fresh.height)]
    for pose in ROOM_POSES:
        for loop in checks:
            loop.integrate(*build(config, room, [pose], 0.0, 0)[1][0])
    exact, bresenham = fresh.occupancy(), checks[0].occupancy()
    seen = (exact != -1) | (bresenham != -1)
    kind = [np.sign(np.where(v == -1, 0, v - 50))[seen] + 2 * (v[seen] == -1) for v in
            (exact, bresenham)]                     # occupied 1, free -1, even 0, unknown 2
    print(f'check, one scan from each pose: both loops made the same map: '
          f'{np.array_equal(bresenham, checks[1].occupancy())}; it and the exact map differ '
          f'in {np.mean(kind[0] != kind[1]):.1%} of the cells either saw (occupied / free / '
          f'unknown; the exact chains also clear the cells Bresenham cuts corners past)')

    print('\nB. maps vs the room (score_map: precision = occupied cells within one cell of a '
          'wall;\n   recall = seen wall-chain cells occupied; recall_1 = ... with an occupied '
          'cell within one cell)')
    print(f'{"poses":<26} {"noise":>6}  {"map":<10} {"precision":>9} {"recall":>7} '
          f'{"recall_1":>8} {"recall_hits":>11} {"occupied":>8} {"seen":>5} {"hit cells":>9}')
    cases = [('lab pose, 1 scan', ROOM_POSES[:1]), ('6 poses, 1 scan each', ROOM_POSES),
             ('survey, 60 poses', survey_poses(60))]
    for name, poses in cases:
        truth = true_hits(room, poses)
        for noise in (0.0, 0.01):
            m, scans = build(config, room, poses, noise, seed=1)
            ref = BresenhamLoop(config, m.origin, m.width, m.height)
            for scan in scans:
                ref.integrate(*scan)
            for label, values in (('exact', m.occupancy()), ('bresenham', ref.occupancy())):
                s = score_map(values, m.resolution, m.origin, room, seen_points=truth)
                print(f'{name:<26} {noise:>6.2f}  {label:<10} {s.precision:>9.3f} '
                      f'{s.recall:>7.3f} {s.recall_one_cell:>8.3f} {s.recall_hits:>11.3f} '
                      f'{s.occupied:>8} {s.boundary_seen:>5} {s.hit_cells:>9}')
    print('goal (issue 12, for the survey): precision >= 0.98 and recall >= 0.95, noise off')
    print('\nsurvey, 60 poses, exact map, lighter misses:')
    truth = true_hits(room, survey_poses(60))
    for noise in (0.0, 0.01):
        for miss in (-0.4, -0.2, -0.1):
            m, _ = build(MapConfig(resolution=0.05, miss=miss), room, survey_poses(60), noise, 1)
            s = score_map(m.occupancy(), m.resolution, m.origin, room, seen_points=truth)
            print(f'  noise {noise:.2f} hit {m.config.hit:+.2f} miss {miss:+.2f}: precision '
                  f'{s.precision:.3f} recall {s.recall:.3f} recall_1 {s.recall_one_cell:.3f} '
                  f'recall_hits {s.recall_hits:.3f}')
    node_path(room, ranges, loops['lists'], loops['numpy'])


T0 = 1_700_000_000 * 10**9
TIME_INCREMENT = 1e-4


def feed(graph: FrameGraph) -> None:
    """Two robots' chains, 2 s of odometry at 50 Hz: one still at the lab pose, one driving.

    ``odom -> base_link -> laser`` (still) and ``odom -> mover -> mover_laser`` (1 m/s
    along its heading, turning at 0.25 rad/s), each laser on the lab's mount.
    """
    for base, laser in (('base_link', 'laser'), ('mover', 'mover_laser')):
        graph.set_transform(base, laser, 0, [0.2, 0.0, math.pi], static=True)
    for k in range(101):
        stamp = T0 + k * 20_000_000
        graph.set_transform('odom', 'base_link', stamp, list(LAB_POSE))
        graph.set_transform('odom', 'mover', stamp, [LAB_POSE[0] + 0.02 * k, LAB_POSE[1],
                                                     LAB_POSE[2] + 0.005 * k])


def node_path(room: Room, ranges: np.ndarray, loop: BresenhamLoop,
              numpy_loop: NumpyIndexedLoop) -> None:
    """C and D: the real node's scan path and map message."""
    stamp = T0 + 1_234_567_890
    still = adapters.laser_scan(ranges, 'laser', stamp, ANGLE_MIN, INC, RANGE_MIN, RANGE_MAX)
    timed = adapters.laser_scan(ranges, 'mover_laser', stamp, ANGLE_MIN, INC, RANGE_MIN,
                                RANGE_MAX, time_increment=TIME_INCREMENT)
    laser2odom = base2odom_of(ROOM_POSES[0]) @ LASER2BASE
    with claim_domain_id() as did:
        rclpy.init(domain_id=did)
        try:
            node = ScanToMap()
            feed(node.graph)
            _node_tables(node, still, timed, laser2odom, loop, numpy_loop)
            _message_tables(node, room)
            node.destroy_node()
        finally:
            rclpy.try_shutdown()


def _node_tables(node: ScanToMap, still: object, timed: object, laser2odom: np.ndarray,
                 loop: BresenhamLoop, numpy_loop: NumpyIndexedLoop) -> None:
    frames = node.lookup.lookup(still)
    print(f"\nC. the node's scan path (ScanToMap on a real node; process CPU time, best of 7 "
          f'rounds;\n   ratio: median over rounds; preliminary). Check: the lookup gives the '
          f'lab transform to {np.max(np.abs(frames.laser2global - laser2odom)):.1e}')
    beams = scan_rays(frames.ranges, ANGLE_MIN, INC, RANGE_MIN, RANGE_MAX, laser2odom)

    def whole(msg: object = still) -> None:
        node.integrate(msg, node.lookup.lookup(msg))

    def lookup_only(msg: object = still) -> None:
        node.lookup.lookup(msg)

    whole()
    whole(timed)   # the map has grown: the rounds integrate into a map of its final size
    rows = rounds([whole, lambda: whole(timed), lookup_only, lambda: lookup_only(timed),
                   lambda: node.map.integrate(*beams), lambda: loop.integrate(*beams),
                   lambda: numpy_loop.integrate(*beams)], [60, 60, 200, 200, 60, 2, 1], 1)
    path, path_timed, look, look_timed, alone, bresenham, numpy_cells = rows
    print(f'{"LaserScan -> lookup -> integrate, one stamp":<52} {_rate(path)}')
    print(f'{"  of which the lookup (msg -> arrays + odom <- laser)":<52} '
          f'{float(look.min()) * 1e6:7.1f} us')
    print(f'{"LaserScan -> lookup -> integrate, per-beam stamps":<52} {_rate(path_timed)}')
    print(f'{"  of which the lookup (361 stamps)":<52} {float(look_timed.min()) * 1e6:7.1f} us')
    print(f'{"integrate alone (the beams made once)":<52} {_rate(alone)}')
    print(f'{"Bresenham loop, Python lists":<52} {_rate(bresenham)}')
    print(f'{"Bresenham loop, numpy cell indexing":<52} {_rate(numpy_cells)}')
    print(f'node path / integrate alone: {float(np.median(path / alone)):.2f} (one stamp), '
          f'{float(np.median(path_timed / alone)):.2f} (per beam)')
    print(f'loop / node path: lists {_ratio(bresenham, path)} (one stamp), '
          f'{_ratio(bresenham, path_timed)} (per beam); numpy cell indexing '
          f'{_ratio(numpy_cells, path)} (one stamp), {_ratio(numpy_cells, path_timed)} '
          f'(per beam)')
    print('goal: >= 200 scans/s and >= 20x the loop')


def _setter_time(kind: str, values: np.ndarray, check: bool) -> str:
    flat = values.ravel()
    make = {
        'int8 numpy array': lambda: flat,
        "array('b') from the buffer": lambda: _from_buffer(flat),
        'bytes': flat.tobytes,
        'list of int': flat.tolist,
    }[kind]
    msg = OccupancyGrid(check_fields=check)
    try:
        msg.data = make()
    except AssertionError:
        return 'refused'
    if not np.array_equal(np.frombuffer(msg.data, dtype=np.int8), flat):
        return 'WRONG'

    def setter() -> None:
        msg.data = make()

    slow = kind == 'list of int' or (kind == 'int8 numpy array') or (check and kind == 'bytes')
    number = 2 if slow else 200
    best = min(timeit.repeat(setter, number=number, repeat=5)) / number
    return f'{best * 1e6:9.1f} us'


def _from_buffer(flat: np.ndarray) -> array.array:
    data = array.array('b')
    data.frombytes(flat)
    return data


def _message_tables(node: ScanToMap, room: Room) -> None:
    m = node.map
    big = np.where(np.random.default_rng(2).random((1000, 1000)) < 0.5, -1, 0).astype(np.int8)
    grid_s = min(timeit.repeat(node.grid, number=20, repeat=5)) / 20
    build_big = min(timeit.repeat(lambda: adapters.occupancy_grid(
        big, 0.05, np.zeros(2), 'odom', T0), number=20, repeat=5)) / 20
    occ_s = min(timeit.repeat(m.occupancy, number=20, repeat=5)) / 20
    print(f'\nD. the map message ({m.width} x {m.height} = {m.width * m.height} cells):')
    print(f'   ScanToMap.grid() {grid_s * 1e3:.3f} ms, of which occupancy() {occ_s * 1e3:.3f} ms; '
          f'adapters.occupancy_grid of 10^6 cells (values given) {build_big * 1e3:.3f} ms')
    print('   OccupancyGrid.data setter, 10^6 cells:')
    print(f'   {"value":<28} {"checks off":>12} {"checks on":>12}')
    for kind in ('int8 numpy array', "array('b') from the buffer", 'bytes', 'list of int'):
        print(f'   {kind:<28} {_setter_time(kind, big, False):>12} '
              f'{_setter_time(kind, big, True):>12}')


if __name__ == '__main__':
    main()
