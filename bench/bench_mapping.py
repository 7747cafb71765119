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

Prints figures and ratios (goal: >= 200 scans/s and >= 20x the loop); asserts nothing. Run:
``source setup.bash && python bench/bench_mapping.py``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import math
from pathlib import Path
import time
import timeit

import numpy as np

from planar_robot.occupancy import (
    MapConfig,
    OccupancyMap,
    logodds_to_occupancy,
    scan_rays,
    score_map,
)
from planar_robot.room import Room, load_room
from planar_robot.scan import angle_increment_for, beam_angles
from planar_robot.se2 import pose_to_matrix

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
          f'{"recall_1":>8} {"occupied":>8} {"seen":>5}')
    cases = [('lab pose, 1 scan', ROOM_POSES[:1]), ('6 poses, 1 scan each', ROOM_POSES),
             ('survey, 60 poses', survey_poses(60))]
    for name, poses in cases:
        for noise in (0.0, 0.01):
            m, scans = build(config, room, poses, noise, seed=1)
            ref = BresenhamLoop(config, m.origin, m.width, m.height)
            for scan in scans:
                ref.integrate(*scan)
            for label, values in (('exact', m.occupancy()), ('bresenham', ref.occupancy())):
                s = score_map(values, m.resolution, m.origin, room)
                print(f'{name:<26} {noise:>6.2f}  {label:<10} {s.precision:>9.3f} '
                      f'{s.recall:>7.3f} {s.recall_one_cell:>8.3f} {s.occupied:>8} '
                      f'{s.boundary_seen:>5}')
    print('goal (issue 12, for the survey): precision >= 0.98 and recall >= 0.95, noise off')
    print('\nsurvey, 60 poses, noise off, exact map, lighter misses:')
    for miss in (-0.4, -0.2, -0.1):
        m, _ = build(MapConfig(resolution=0.05, miss=miss), room, survey_poses(60), 0.0, 1)
        s = score_map(m.occupancy(), m.resolution, m.origin, room)
        print(f'  hit {m.config.hit:+.2f} miss {miss:+.2f}: precision {s.precision:.3f} '
              f'recall {s.recall:.3f} recall_1 {s.recall_one_cell:.3f}')


if __name__ == '__main__':
    main()
