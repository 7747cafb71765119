"""Benchmark: the localizer's scan matching, vectorized vs a per-point Python loop of it.

The lab room (``data/room.yaml``) is the map (a point-to-line field at 0.02 m). Scans of 361
beams over -pi/2..pi/2 are ray-cast from poses on a loop through the room (laser on its mount
(0.2, 0, pi)), with 0.01 m Gaussian range noise (seeded); the odometry is off by a known
``odom2map`` and each match starts from the previous scan's correction moved by a small
error (what the node sees between two scans: the odometry's drift over 0.1 s).

A. Scans per second on one core (process CPU time, ``OPENBLAS_NUM_THREADS=1``; best of the
   rounds, the ratio the median over rounds): ``localization.match`` (vectorized) and
   ``localization.match_reference`` (the same iterations, gates, weights and stop rule, one
   point at a time in Python); their estimates agree to 1e-9. Also the node's whole path
   (``Localizer.localize`` on a real node in this process: LaserScan -> odom <- laser lookup
   -> points -> match -> /tf and pose messages; no message goes through DDS), the
   correlative search made after a start, and the field's build.

B. Accuracy per scan against the truth: the base's error in ``map`` (RMS and worst, m and
   deg), tracking and from a start off by 0.5 m and 20 deg (search, then match).

Prints figures and ratios (goal: >= 200 scans/s at 361 beams); asserts nothing. Run:
``source setup.bash && python bench/bench_localizer.py``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import math
import os
from pathlib import Path
import time
from typing import Any

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from planar_robot import adapters  # noqa: E402
from planar_robot.localization import MatchConfig, match, match_reference, search  # noqa: E402
from planar_robot.match_field import MatchField  # noqa: E402
from planar_robot.projection import project_scan  # noqa: E402
from planar_robot.room import load_room  # noqa: E402
from planar_robot.scan import angle_increment_for, beam_angles  # noqa: E402
from planar_robot.se2 import invert, matrix_to_pose, pose_to_matrix, wrap_angle  # noqa: E402
from planar_robot.testing.fixtures import claim_domain_id  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ROOM = load_room(ROOT / 'data' / 'room.yaml')
ROOM2MAP = pose_to_matrix(5.0, -7.0, -math.pi / 4)
BEAMS = 361
ANGLE_MIN = -math.pi / 2
INC = angle_increment_for(BEAMS, ANGLE_MIN, math.pi / 2)
LASER2BASE = pose_to_matrix(0.2, 0.0, math.pi)
ODOM2MAP = np.array([0.37, -0.21, 0.09])
NOISE = 0.01
SCANS = 40
ROUNDS = 5
TRACKING = MatchConfig(gate_max=0.3)


def loop_poses(count: int) -> list[np.ndarray]:
    """Base poses in map on an ellipse through the room's middle, heading along it."""
    t = np.linspace(0.0, 2.0 * math.pi, count, endpoint=False)
    x, y = -3.8 + 4.0 * np.cos(t), -3.2 + 2.5 * np.sin(t)
    heading = np.arctan2(2.5 * np.cos(t), -4.0 * np.sin(t))
    return [matrix_to_pose(ROOM2MAP @ pose_to_matrix(a, b, c)) for a, b, c in zip(x, y, heading)]


def scans(rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """``(base2map, ranges, laser2odom)`` per scan."""
    out = []
    for pose in loop_poses(SCANS):
        base2map = pose_to_matrix(*pose)
        laser2map = base2map @ LASER2BASE
        ranges = ROOM.cast(laser2map, beam_angles(BEAMS, ANGLE_MIN, INC))
        ranges = ranges + rng.normal(0.0, NOISE, BEAMS)
        out.append((base2map, ranges, invert(pose_to_matrix(*ODOM2MAP)) @ laser2map))
    return out


def base_error(odom2map: np.ndarray, base2map: np.ndarray) -> tuple[float, float]:
    got = pose_to_matrix(*odom2map) @ invert(pose_to_matrix(*ODOM2MAP)) @ base2map
    e = matrix_to_pose(got) - matrix_to_pose(base2map)
    return float(np.hypot(e[0], e[1])), abs(float(wrap_angle(e[2])))


def cpu(fn: Callable[[], object], repeat: int) -> float:
    """Process CPU seconds per call of ``fn``."""
    t = time.process_time()
    for _ in range(repeat):
        fn()
    return (time.process_time() - t) / repeat


def rounds(fns: Sequence[Callable[[], object]], repeats: Sequence[int]) -> np.ndarray:
    """``(len(fns), ROUNDS)`` CPU s per call, the functions back to back in each round."""
    return np.array([[cpu(f, n) for f, n in zip(fns, repeats)] for _ in range(ROUNDS)]).T


def main() -> None:
    rng = np.random.default_rng(26)
    t = time.process_time()
    field = MatchField.from_segments(ROOM.segments, 0.02)
    build = time.process_time() - t
    data = scans(rng)
    points = [project_scan(r, ANGLE_MIN, INC, 0.02, 30.0, T)[0] for _, r, T in data]
    starts = [ODOM2MAP + rng.normal(0.0, [0.01, 0.01, 0.003]) for _ in data]
    print(f'map: {ROOM.name}, {ROOM.segments.shape[0]} segments, field {field.shape[1]} x '
          f'{field.shape[0]} cells of 0.02 m, built in {build:.2f} s CPU')
    fast = [match(field, p, s, TRACKING) for p, s in zip(points, starts)]
    slow = [match_reference(field, p, s, TRACKING) for p, s in zip(points, starts)]
    agree = max(float(np.max(np.abs(a.odom2map - b.odom2map))) for a, b in zip(fast, slow))
    iters = np.mean([r.iterations for r in fast])
    print(f'\nA. scans/s on one core at {BEAMS} beams (process CPU time; best of {ROUNDS} '
          f'rounds, ratio: median)\n   vectorized and per-point estimates agree to '
          f'{agree:.1e}; {iters:.1f} Gauss-Newton iterations per scan on average')
    k = [0]

    def one_fast() -> None:
        i = k[0] = (k[0] + 1) % SCANS
        match(field, points[i], starts[i], TRACKING)

    def one_slow() -> None:
        i = k[0] = (k[0] + 1) % SCANS
        match_reference(field, points[i], starts[i], TRACKING)

    with claim_domain_id() as did:
        node_scan, node = node_path(did, data)
        try:
            table = rounds([one_fast, one_slow, node_scan], [SCANS, 2, SCANS])
        finally:
            node.destroy_node()
            node.context.try_shutdown()
    best = table.min(axis=1)
    ratio = float(np.median(table[1] / table[0]))
    print(f'{"match (vectorized)":<46} {1 / best[0]:8.0f} scans/s  {best[0] * 1e3:6.2f} ms')
    print(f'{"match_reference (per-point Python loop)":<46} {1 / best[1]:8.0f} scans/s  '
          f'{best[1] * 1e3:6.2f} ms')
    print(f'{"the node: LaserScan -> lookup -> match -> msgs":<46} {1 / best[2]:8.0f} scans/s  '
          f'{best[2] * 1e3:6.2f} ms')
    print(f'{"ratio (per-point / vectorized)":<46} {ratio:8.1f} x')
    wrong = [wrong_start(b) for b, _, _ in data]
    t = time.process_time()
    searched = [search(field, p, g, pivot, 0.6, math.radians(25.0))
                for p, (g, pivot) in zip(points, wrong)]
    per_search = (time.process_time() - t) / SCANS
    print(f'{"search after a start (0.6 m, 25 deg)":<46} {per_search * 1e3:8.1f} ms CPU once')

    print('\nB. base_link error in map against the truth, per scan (0.01 m range noise)')
    for name, results in (('tracking', fast),
                          ('from 0.5 m and 20 deg off (search + match)',
                           [match(field, p, s) for p, s in zip(points, searched)])):
        errs = np.array([base_error(r.odom2map, b) for r, (b, _, _) in zip(results, data)])
        print(f'{name:<46} RMS {np.sqrt(np.mean(errs[:, 0] ** 2)):.4f} m '
              f'{math.degrees(np.sqrt(np.mean(errs[:, 1] ** 2))):.3f} deg, worst '
              f'{errs[:, 0].max():.4f} m {math.degrees(errs[:, 1].max()):.3f} deg')


def wrong_start(base2map: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``odom2map`` putting the base 0.5 m and 20 deg off its pose, and that wrong position."""
    base = matrix_to_pose(base2map)
    wrong = pose_to_matrix(base[0] + 0.3, base[1] - 0.4, base[2] + math.radians(20.0))
    return matrix_to_pose(wrong @ invert(base2map) @ pose_to_matrix(*ODOM2MAP)), wrong[:2, 2]


def node_path(domain_id: int, data: list) -> tuple[Callable[[], None], Any]:
    """A ``Localizer`` in this process fed the scans' frames; one scan per call."""
    from planar_robot.nodes.localizer import Localizer

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = Localizer(context=ctx, parameter_overrides=[
        Parameter('map_file', value=str(ROOT / 'data' / 'room.yaml')),
        Parameter('search_radius', value=0.0), Parameter('search_angle', value=0.0)])
    node.odom2map = ODOM2MAP.copy()
    node._start = None
    node._lost = False
    graph = node.graph
    graph.set_transform('base_link', 'laser', 0, matrix_to_pose(LASER2BASE), static=True)
    msgs = []
    for i, (_, ranges, laser2odom) in enumerate(data):
        stamp = (i + 1) * 100_000_000
        base2odom = laser2odom @ invert(LASER2BASE)
        for dt in (-10_000_000, 10_000_000):
            graph.set_transform('odom', 'base_link', stamp + dt, matrix_to_pose(base2odom))
        msgs.append(adapters.laser_scan(ranges, 'laser', stamp, ANGLE_MIN, INC, 0.02, 30.0))
    k = [0]

    def one() -> None:
        i = k[0] = (k[0] + 1) % SCANS
        node.localize(msgs[i], node.lookup.lookup(msgs[i]))

    return one, node


if __name__ == '__main__':
    main()
