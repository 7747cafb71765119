"""The occupancy grid core: maps of known scans cell by cell vs a slow per-beam reference."""

from __future__ import annotations

from collections import Counter
import math

import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
from numpy.typing import ArrayLike
import pytest

from planar_robot.cell_chains import chain_cells
from planar_robot.lab.map_score import score_map
from planar_robot.occupancy import (
    MapConfig,
    MapConfigError,
    OccupancyMap,
    logodds_to_occupancy,
    scan_rays,
)
from planar_robot.room import Room, box_segments
from planar_robot.scan import angle_increment_for, beam_angles
from planar_robot.se2 import pose_to_matrix

RES = 0.05
# a room whose walls lie on no lattice line of the maps below (origins on 0.05 m multiples)
WALLS = np.array([
    [[-1.013, -0.981], [2.007, -0.981]], [[2.007, -0.981], [2.007, 1.509]],
    [[2.007, 1.509], [-1.013, 1.509]], [[-1.013, 1.509], [-1.013, -0.981]],
])
ROOM = Room(segments=np.concatenate([WALLS, box_segments([1.21, 0.63], [0.37, 0.52], 0.4)]))
BEAMS = 181
ANGLE_MIN = -math.pi
INC = angle_increment_for(BEAMS, -math.pi, math.pi - 2 * math.pi / BEAMS)
RANGE_MIN, RANGE_MAX = 0.02, 8.0
POSES = [(0.3137, 0.1021, 0.4), (-0.6123, 1.0417, -2.1), (1.6071, -0.5513, 2.9)]


# ---------------------------------------------------------------- the slow reference


def cell_of(m: OccupancyMap, points: ArrayLike) -> np.ndarray:
    """``(M, 2)`` grid cells ``(i, j)`` of ``(M, 2)`` world points (may be outside the map)."""
    return np.floor(m.lattice_coordinates(points)).astype(np.intp) - np.array(m.lattice_offset)

def reference_chain(q0: tuple[float, float], q1: tuple[float, float]) -> list[tuple[int, int]]:
    """Amanatides-Woo, one cell at a time (next boundary crossing in x or in y, by t)."""
    (x0, y0), (x1, y1) = q0, q1
    i, j = math.floor(x0), math.floor(y0)
    i_end, j_end = math.floor(x1), math.floor(y1)
    dx, dy = x1 - x0, y1 - y0
    si = 1 if i_end >= i else -1
    sj = 1 if j_end >= j else -1
    t_x = ((i + (si > 0)) - x0) / dx if dx else math.inf
    t_y = ((j + (sj > 0)) - y0) / dy if dy else math.inf
    dt_x = 1.0 / abs(dx) if dx else math.inf
    dt_y = 1.0 / abs(dy) if dy else math.inf
    cells = [(i, j)]
    for _ in range(abs(i_end - i) + abs(j_end - j)):
        if i != i_end and j != j_end:
            assert abs(t_x - t_y) > 1e-9, 'a beam through a lattice corner: pick another pose'
        if j == j_end or (i != i_end and t_x < t_y):
            i += si
            t_x += dt_x
        else:
            j += sj
            t_y += dt_y
        cells.append((i, j))
    assert cells[-1] == (i_end, j_end)
    return cells


def reference_map(scans: list[tuple[np.ndarray, np.ndarray, np.ndarray]], config: MapConfig,
                  offset: tuple[int, int], shape: tuple[int, int]) -> np.ndarray:
    """The int8 map of the module docstring's rules, beam by beam and cell by cell."""
    ax, ay = config.origin
    height, width = shape
    logodds = [[0.0] * width for _ in range(height)]
    observed = [[False] * width for _ in range(height)]
    for origins, endpoints, hit in scans:
        origins = np.broadcast_to(origins, endpoints.shape)
        hits: Counter[tuple[int, int]] = Counter()
        misses: Counter[tuple[int, int]] = Counter()
        for o, e, h in zip(origins.tolist(), endpoints.tolist(), hit.tolist()):
            chain = reference_chain(((o[0] - ax) / config.resolution,
                                     (o[1] - ay) / config.resolution),
                                    ((e[0] - ax) / config.resolution,
                                     (e[1] - ay) / config.resolution))
            assert len(set(chain)) == len(chain)
            if h:
                hits[chain[-1]] += 1
                chain = chain[:-1]
            misses.update(chain)
        updates: Counter[tuple[int, int]] = Counter()
        for cell, count in hits.items():
            updates[cell] += count * config.hit
        for cell, count in misses.items():
            if cell not in hits:
                updates[cell] += count * config.miss
        for (i, j), delta in updates.items():
            gi, gj = i - offset[0], j - offset[1]
            if 0 <= gi < width and 0 <= gj < height:
                value = logodds[gj][gi] + delta
                logodds[gj][gi] = min(max(value, config.min_logodds), config.max_logodds)
                observed[gj][gi] = True
    out = np.full(shape, -1, dtype=np.int8)
    for gj in range(height):
        for gi in range(width):
            if observed[gj][gi]:
                p = 1.0 / (1.0 + math.exp(-logodds[gj][gi]))
                out[gj, gi] = math.floor(100.0 * p + 0.5)
    return out


def room_scan(pose: tuple[float, float, float], noise: float = 0.0,
              seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(origins, endpoints, hit)`` of a scan of ``ROOM`` from a laser at ``pose``."""
    laser2world = pose_to_matrix(*pose)
    ranges = ROOM.cast(laser2world, beam_angles(BEAMS, ANGLE_MIN, INC))
    ranges = ranges + np.random.default_rng(seed).normal(0.0, noise, BEAMS)
    return scan_rays(ranges, ANGLE_MIN, INC, RANGE_MIN, RANGE_MAX, laser2world)


def lattice_bounds(scans: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
                   config: MapConfig) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest lattice cell of every origin and endpoint of ``scans``."""
    pts = np.concatenate([np.concatenate([np.broadcast_to(o, e.shape), e]) for o, e, _ in scans])
    cells = np.floor((pts - config.origin) / config.resolution)
    return cells.min(axis=0), cells.max(axis=0)


# ---------------------------------------------------------------- chains

def test_chains_match_the_reference_on_random_segments() -> None:
    rng = np.random.default_rng(7)
    starts = rng.uniform(-30.0, 30.0, (600, 2))
    ends = starts + rng.normal(0.0, 12.0, (600, 2))
    ends[:100] = starts[:100] + rng.uniform(-0.9, 0.9, (100, 2))    # within a cell or two
    ends[100:120, 0] = starts[100:120, 0]                             # parallel to y
    ends[120:140, 1] = starts[120:140, 1]                             # parallel to x
    ends[140:150] = starts[140:150]                                   # zero length
    beam, i, j = chain_cells(starts, ends)
    for k in range(starts.shape[0]):
        got = list(zip(i[beam == k].tolist(), j[beam == k].tolist()))
        assert got == reference_chain(tuple(starts[k]), tuple(ends[k])), f'segment {k}'


@pytest.mark.parametrize(('start', 'end', 'cells'), [
    # 45 degrees from a cell centre: through a corner at every column; side cell = the row
    # of the corner (minor axis y)
    ((0.5, 0.5), (3.5, 3.5), [(0, 0), (0, 1), (1, 1), (1, 2), (2, 2), (2, 3), (3, 3)]),
    ((0.5, 2.5), (3.5, -0.5), [(0, 2), (1, 2), (1, 1), (2, 1), (2, 0), (3, 0), (3, -1)]),
    # steep (minor axis x), through the corner (1, 2): side cell (1, 1), not (0, 2)
    ((0.5, 0.0), (1.5, 4.0), [(0, 0), (0, 1), (1, 1), (1, 2), (1, 3), (1, 4)]),
    ((0.5, 0.0), (-0.5, 4.0), [(0, 0), (0, 1), (0, 2), (-1, 2), (-1, 3), (-1, 4)]),
])
def test_a_chain_through_a_lattice_corner_takes_the_documented_side_cell(
        start: tuple[float, float], end: tuple[float, float],
        cells: list[tuple[int, int]]) -> None:
    beam, i, j = chain_cells([start], [end])
    assert list(zip(i.tolist(), j.tolist())) == cells
    assert_array_equal(beam, np.zeros(len(cells)))


def _check_chains(starts: np.ndarray, ends: np.ndarray) -> None:
    """Every chain starts and ends in the right cells, is 4-connected, has each cell once."""
    beam, i, j = chain_cells(starts, ends)
    first = np.searchsorted(beam, np.arange(starts.shape[0]))
    last = np.append(first[1:], beam.size) - 1
    assert_array_equal(np.stack([i[first], j[first]], axis=1), np.floor(starts))
    assert_array_equal(np.stack([i[last], j[last]], axis=1), np.floor(ends))
    span = np.abs(np.floor(ends) - np.floor(starts)).sum(axis=1) + 1
    assert_array_equal(last - first + 1, span)
    same_beam = beam[1:] == beam[:-1]
    steps = np.abs(np.diff(i)) + np.abs(np.diff(j))
    assert np.all(steps[same_beam] == 1)          # 4-connected, so no cell twice in a row
    cells = beam.astype(np.int64) * 10**8 + (i + 1000) * 10**4 + (j + 1000)
    assert np.unique(cells).size == cells.size    # no cell twice in a chain


@pytest.mark.parametrize('direction', [(1, 1), (1, -1), (-1, 1), (-1, -1)])
def test_chains_through_near_corners_stay_4_connected_and_complete(
        direction: tuple[int, int]) -> None:
    # 45-degree segments on (rounded) corner diagonals: rounding decides each corner
    rng = np.random.default_rng(3)
    a0 = rng.uniform(-50.0, 50.0, 2000).round(3)
    starts = np.stack([a0, a0 + rng.integers(-5, 5, a0.size)], axis=1)
    ends = starts + rng.integers(5, 40, a0.size)[:, None] * np.array(direction)
    _check_chains(starts, ends)


@pytest.mark.parametrize('scale', [1, 2, 4, 10])
def test_chains_between_points_on_lattice_lines_stay_4_connected_and_complete(
        scale: int) -> None:
    # ends on lattice lines and corners (multiples of 1 / scale): the last minor crossing
    # can round past the last column there
    rng = np.random.default_rng(scale)
    starts = np.round(rng.uniform(-20.0, 20.0, (20000, 2)) * scale) / scale
    ends = np.round(rng.uniform(-20.0, 20.0, (20000, 2)) * scale) / scale
    _check_chains(starts, ends)


@pytest.mark.parametrize('size', [None, (20.0, 20.0)])
def test_a_map_of_near_corner_beams_counts_one_miss_per_chain_cell(
        size: tuple[float, float] | None) -> None:
    # 45-degree beams on (rounded) corner diagonals, crossing the left and bottom edges of
    # the fixed map [0, 20) x [0, 20) (lattice = world here)
    rng = np.random.default_rng(6)
    a0 = rng.uniform(-6.0, 2.0, 20000).round(3)
    starts = np.stack([a0, -a0 + rng.integers(0, 6, a0.size)], axis=1)
    ends = starts + rng.integers(5, 12, a0.size)[:, None] * np.array([1, -1])
    m = OccupancyMap(MapConfig(resolution=1.0, miss=-0.01, min_logodds=-1000.0, block=4,
                               size=size))
    m.integrate(starts, ends, np.zeros(a0.size, dtype=bool))
    _, i, j = chain_cells(starts, ends)
    i0, j0 = m.lattice_offset
    gi, gj = i - i0, j - j0
    on_map = (gi >= 0) & (gi < m.width) & (gj >= 0) & (gj < m.height)
    if size is not None:
        assert np.count_nonzero(i < 0) > 1000 and np.count_nonzero(j < 0) > 1000
    expected = np.zeros((m.height, m.width))
    np.add.at(expected, (gj[on_map], gi[on_map]), -0.01)
    assert_allclose(m.logodds, expected, atol=1e-9)


def test_chain_cells_rejects_bad_segments() -> None:
    with pytest.raises(ValueError, match=r'\(N, 2\)'):
        chain_cells([[0.0, 0.0]], [[1.0, 1.0], [2.0, 2.0]])
    with pytest.raises(ValueError, match='finite'):
        chain_cells([[0.0, np.nan]], [[1.0, 1.0]])


# ---------------------------------------------------------------- maps of known scans

def test_one_scan_in_a_fixed_map_matches_the_reference_cell_by_cell() -> None:
    config = MapConfig(resolution=RES, size=(3.4, 2.8), origin=(-1.2, -1.1))
    scan = room_scan(POSES[0])
    m = OccupancyMap(config)
    m.integrate(*scan)
    assert (m.width, m.height) == (68, 56)
    assert_allclose(m.origin, [-1.2, -1.1], atol=0)
    expected = reference_map([scan], config, (0, 0), (56, 68))
    assert_array_equal(m.occupancy(), expected)
    assert np.count_nonzero(expected == -1) > 0 and np.count_nonzero(expected > 50) > 100


def test_a_fixed_map_smaller_than_the_scan_keeps_only_its_own_cells() -> None:
    config = MapConfig(resolution=RES, size=(1.2, 0.9), origin=(-0.3, -0.4))
    scans = [room_scan(p) for p in POSES]
    m = OccupancyMap(config)
    for scan in scans:
        m.integrate(*scan)
    expected = reference_map(scans, config, (0, 0), (18, 24))
    assert_array_equal(m.occupancy(), expected)
    assert np.count_nonzero(expected == -1) < expected.size


def test_a_fixed_map_the_scan_misses_is_unchanged() -> None:
    m = OccupancyMap(MapConfig(resolution=RES, size=(1.0, 1.0), origin=(10.0, 10.0)))
    m.integrate(*room_scan(POSES[0]))
    assert_array_equal(m.occupancy(), np.full((20, 20), -1, dtype=np.int8))


def test_a_growing_map_of_several_scans_matches_the_reference_in_block_aligned_bounds() -> None:
    config = MapConfig(resolution=RES, block=16, origin=(0.0125, -0.02))
    scans = [room_scan(p, noise=0.01, seed=k) for k, p in enumerate(POSES)]
    m = OccupancyMap(config)
    for scan in scans:
        m.integrate(*scan)
    lo, hi = lattice_bounds(scans, config)
    i0, j0 = (np.floor(lo / 16) * 16).astype(int)
    i1, j1 = (np.ceil((hi + 1) / 16) * 16).astype(int)
    assert m.lattice_offset == (i0, j0)
    assert (m.width, m.height) == (i1 - i0, j1 - j0)
    assert_allclose(m.origin, np.array([0.0125, -0.02]) + np.array([i0, j0]) * RES, atol=1e-12)
    assert_array_equal(m.occupancy(), reference_map(scans, config, (i0, j0), (m.height, m.width)))


def test_a_growing_map_grows_by_whole_blocks_just_enough() -> None:
    m = OccupancyMap(MapConfig(resolution=0.05, block=16))
    m.integrate([0.01, 0.01], [[0.79, 0.01]])               # lattice cells 0..15 of row 0
    assert (m.lattice_offset, m.width, m.height) == ((0, 0), 16, 16)
    m.integrate([0.01, 0.01], [[0.81, 0.01]])               # cell 16: one more block
    assert (m.lattice_offset, m.width, m.height) == ((0, 0), 32, 16)
    m.integrate([0.01, 0.01], [[0.01, -0.01]])              # cell (0, -1): one block down
    assert (m.lattice_offset, m.width, m.height) == ((0, -16), 32, 32)
    assert_allclose(m.origin, [0.0, -0.8], atol=1e-15)
    assert m.occupancy()[16, 16] > 50 and m.occupancy()[15, 0] > 50


def test_per_beam_origins_of_a_moving_laser_match_the_reference() -> None:
    angles = beam_angles(BEAMS, ANGLE_MIN, INC)
    s = np.linspace(0.0, 1.0, BEAMS)
    laser2world = pose_to_matrix(0.3137 + 0.61 * s, 0.1021 + 0.23 * s, 0.4 + 0.3 * s)
    ranges = np.array([ROOM.cast(T, [a])[0] for T, a in zip(laser2world, angles)])
    origins, endpoints, hit = scan_rays(ranges, ANGLE_MIN, INC, RANGE_MIN, RANGE_MAX,
                                        laser2world)
    assert_allclose(origins, laser2world[:, :2, 2], atol=0)
    assert_allclose(ROOM.distance(endpoints), np.zeros(BEAMS), atol=1e-9)
    config = MapConfig(resolution=RES, size=(3.4, 2.8), origin=(-1.2, -1.1))
    m = OccupancyMap(config)
    m.integrate(origins, endpoints, hit)
    assert_array_equal(m.occupancy(), reference_map([(origins, endpoints, hit)], config,
                                                    (0, 0), (56, 68)))


def test_the_map_does_not_depend_on_how_it_grew() -> None:
    scans = [room_scan(p) for p in POSES]
    growing = OccupancyMap(MapConfig(resolution=RES, block=8))
    growing.integrate(*scans[0])
    before = growing.occupancy()
    before_origin = growing.origin
    far = (np.array([-7.31, -5.02]), np.array([[-7.93, -5.71], [-8.42, -4.11]]), None)
    growing.integrate(*far)                                   # grows down and left
    assert growing.origin[0] < before_origin[0] and growing.origin[1] < before_origin[1]
    di, dj = np.rint((before_origin - growing.origin) / RES).astype(int)
    after = growing.occupancy()
    assert_array_equal(after[dj:dj + before.shape[0], di:di + before.shape[1]], before)
    for scan in scans[1:]:
        growing.integrate(*scan)
    fixed = OccupancyMap(MapConfig(resolution=RES, origin=tuple(growing.origin),
                                   size=(growing.width * RES, growing.height * RES)))
    for scan in [scans[0], far, *scans[1:]]:
        fixed.integrate(*scan)
    assert (fixed.width, fixed.height) == (growing.width, growing.height)
    assert_array_equal(fixed.occupancy(), growing.occupancy())


# ---------------------------------------------------------------- the update rules

def test_every_chain_cell_but_the_hit_gets_exactly_one_miss_per_beam() -> None:
    config = MapConfig(resolution=0.1, hit=0.9, miss=-0.3)
    m = OccupancyMap(config)
    start, end = np.array([0.05, 0.05]), np.array([2.37, 0.91])
    m.integrate(start, end[None])
    cells = cell_of(m, np.array([start, end]))
    i0, j0 = m.lattice_offset
    beam, i, j = chain_cells([start / 0.1], [end / 0.1])
    assert i.size == abs(23 - 0) + abs(9 - 0) + 1
    expected = np.zeros((m.height, m.width))
    expected[j - j0, i - i0] = -0.3
    expected[cells[1, 1], cells[1, 0]] = 0.9
    assert_allclose(m.logodds, expected, atol=1e-12)
    assert_array_equal(m.observed, expected != 0.0)
    assert m.hits.sum() == 1 and m.hits[cells[1, 1], cells[1, 0]] == 1


def test_a_cell_hit_in_a_scan_is_not_cleared_by_that_scan_but_is_by_the_next() -> None:
    config = MapConfig(resolution=0.1, hit=0.9, miss=-0.3)
    short = np.array([[0.55, 0.05]])         # ends in cell (5, 0)
    through = np.array([[1.55, 0.05]])       # passes through cell (5, 0)
    both = OccupancyMap(config)
    both.integrate([0.05, 0.05], np.concatenate([short, through]))
    cell = tuple(cell_of(both, short)[0][::-1])
    assert_allclose(both.logodds[cell], 0.9, atol=1e-12)
    apart = OccupancyMap(config)
    apart.integrate([0.05, 0.05], short)
    apart.integrate([0.05, 0.05], through)
    assert_allclose(apart.logodds[cell], 0.9 - 0.3, atol=1e-12)
    # beams ending in one cell add one hit each
    twice = OccupancyMap(config)
    twice.integrate([0.05, 0.05], np.concatenate([short, short + [0.02, 0.0]]))
    assert_allclose(twice.logodds[cell], 1.8, atol=1e-12)
    assert twice.hits[cell] == 2


def test_log_odds_are_clamped_after_each_scan() -> None:
    config = MapConfig(resolution=0.1, hit=0.9, miss=-0.3, min_logodds=-1.0, max_logodds=2.0)
    m = OccupancyMap(config)
    ends = np.array([[0.95, 0.05]])
    for scan, (hit_value, free_value) in enumerate([(0.9, -0.3), (1.8, -0.6), (2.0, -0.9),
                                                    (2.0, -1.0), (2.0, -1.0)]):
        m.integrate([0.05, 0.05], ends)
        hit_cell = tuple(cell_of(m, ends)[0][::-1])
        free_cell = tuple(cell_of(m, [[0.55, 0.05]])[0][::-1])
        assert_allclose(m.logodds[hit_cell], hit_value, atol=1e-12, err_msg=f'scan {scan}')
        assert_allclose(m.logodds[free_cell], free_value, atol=1e-12, err_msg=f'scan {scan}')
    # 11 beams ending in the free cell in one scan: -1.0 + 11 * 0.9, clamped to 2.0
    m.integrate([0.05, 0.05], np.repeat([[0.55, 0.05]], 11, axis=0))
    assert m.logodds[free_cell] == 2.0
    assert m.occupancy()[hit_cell] == math.floor(100 / (1 + math.exp(-2.0)) + 0.5) == 88


def test_no_return_beams_mark_nothing_occupied_and_free_space_only_on_request() -> None:
    laser2world = pose_to_matrix(0.3137, 0.1021, 0.4)
    ranges = np.full(BEAMS, np.inf)
    ranges[::2] = ROOM.cast(laser2world, beam_angles(BEAMS, ANGLE_MIN, INC))[::2]
    ranges[1] = np.nan
    ranges[3] = -np.inf
    ranges[5] = 0.01                          # below range_min
    ranges[7] = 9.0                           # beyond range_max, finite
    config = MapConfig(resolution=RES, size=(3.4, 2.8), origin=(-1.2, -1.1))
    plain = OccupancyMap(config)
    plain.integrate(*scan_rays(ranges, ANGLE_MIN, INC, RANGE_MIN, RANGE_MAX, laser2world))
    returns = OccupancyMap(config)
    even = np.zeros(BEAMS, dtype=bool)
    even[::2] = True
    pts = laser2world[:2, 2] + ranges[even, None] * np.stack(
        [np.cos(0.4 + beam_angles(BEAMS, ANGLE_MIN, INC)[even]),
         np.sin(0.4 + beam_angles(BEAMS, ANGLE_MIN, INC)[even])], axis=1)
    returns.integrate(laser2world[:2, 2], pts)
    assert_array_equal(plain.occupancy(), returns.occupancy())
    origins, endpoints, hit = scan_rays(ranges, ANGLE_MIN, INC, RANGE_MIN, 1.5, laser2world,
                                        free_no_return=True)
    odd_inf = np.isposinf(ranges)
    assert hit.sum() == np.count_nonzero(even & (ranges <= 1.5))
    assert (~hit).sum() == np.count_nonzero(odd_inf)
    assert_allclose(np.linalg.norm(endpoints[~hit] - origins, axis=1), 1.5, rtol=1e-12)
    free = OccupancyMap(config)
    free.integrate(origins, endpoints, hit)
    assert_array_equal(free.occupancy(), reference_map([(origins, endpoints, hit)], config,
                                                       (0, 0), (56, 68)))
    only_free = OccupancyMap(MapConfig(resolution=RES))        # grows to hold every beam
    only_free.integrate(origins, endpoints, np.zeros_like(hit))
    assert only_free.hits.sum() == 0 and np.all(only_free.logodds <= 0.0)
    end_cells = cell_of(only_free, endpoints[~hit])
    assert np.all(only_free.logodds[end_cells[:, 1], end_cells[:, 0]] < 0.0)


def test_free_space_needs_a_finite_range_max() -> None:
    T = pose_to_matrix(0.0, 0.0, 0.0)
    origins, endpoints, hit = scan_rays([np.inf, 1.0], 0.0, 0.1, 0.0, np.inf, T,
                                        free_no_return=True)
    assert_array_equal(hit, [True])
    assert_allclose(endpoints, [[math.cos(0.1), math.sin(0.1)]], atol=1e-15)


def test_an_empty_scan_changes_nothing() -> None:
    m = OccupancyMap(MapConfig(size=(1.0, 1.0)))
    m.integrate([0.0, 0.0], np.zeros((0, 2)))
    assert not m.observed.any()


# ---------------------------------------------------------------- nav_msgs semantics

def test_values_from_log_odds() -> None:
    p = np.array([0.5, 0.7, 0.25, 0.334, 0.336, 0.996, 0.004])
    logodds = np.log(p / (1.0 - p))
    values = logodds_to_occupancy(np.append(logodds, [60.0, -60.0, 0.0]),
                                  [True] * 9 + [False])
    assert_array_equal(values, [50, 70, 25, 33, 34, 100, 0, 100, 0, -1])
    assert values.dtype == np.int8
    with pytest.raises(ValueError, match='shape'):
        logodds_to_occupancy(np.zeros(3), np.zeros(4, dtype=bool))


def test_values_round_half_up() -> None:
    # log-odds whose 100 p is exactly 12.5, 37.5, 62.5 and 87.5 in float64
    logodds = np.array([-1.9459101490553135, -0.5108256237659906, 0.5108256237659903,
                        1.945910149055313])
    assert_array_equal(100.0 / (1.0 + np.exp(-logodds)), [12.5, 37.5, 62.5, 87.5])
    assert_array_equal(logodds_to_occupancy(logodds, np.ones(4, dtype=bool)), [13, 38, 63, 88])


def test_cell_zero_is_at_the_origin_and_x_runs_fastest() -> None:
    config = MapConfig(resolution=0.1, size=(0.5, 0.3), origin=(2.0, -1.0))
    m = OccupancyMap(config)
    point = np.array([2.0 + 3.5 * 0.1, -1.0 + 1.5 * 0.1])     # centre of cell i=3, j=1
    m.integrate(point, point[None])                           # a zero-length beam: its hit
    values = m.occupancy()
    assert values.shape == (3, 5)
    assert np.flatnonzero(values.ravel() != -1).tolist() == [1 * 5 + 3]
    assert_array_equal(cell_of(m, point[None]), [[3, 1]])
    assert_allclose(m.origin, [2.0, -1.0], atol=0)


# ---------------------------------------------------------------- bad input

@pytest.mark.parametrize(('kwargs', 'field'), [
    ({'resolution': 0.0}, 'resolution'), ({'resolution': -0.05}, 'resolution'),
    ({'resolution': math.nan}, 'resolution'), ({'resolution': math.inf}, 'resolution'),
    ({'resolution': '0.05'}, 'resolution'), ({'hit': 0.0}, 'hit'), ({'miss': 0.0}, 'miss'),
    ({'miss': 0.4}, 'miss'), ({'min_logodds': 0.0}, 'min_logodds'),
    ({'max_logodds': -1.0}, 'max_logodds'), ({'max_logodds': math.nan}, 'max_logodds'),
    ({'size': (1.0, 0.0)}, 'size'), ({'size': (1.0,)}, 'size'),
    ({'size': (1e4, 1e4)}, 'size'), ({'origin': (0.0, math.nan)}, 'origin'),
    ({'block': 0}, 'block'), ({'block': 2.5}, 'block'), ({'max_cells': True}, 'max_cells'),
    ({'max_beam_cells': 0}, 'max_beam_cells'),
])
def test_bad_configuration_names_the_field(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(MapConfigError, match=f'^{field}: ') as info:
        MapConfig(**kwargs)
    assert info.value.field == field


@pytest.mark.parametrize(('origins', 'endpoints', 'hit', 'message'), [
    ([0.0, 0.0], [[1.0, np.nan]], None, r'non-finite origin or endpoint \(first: beam 0'),
    ([0.0, 0.0], [[1.0, 1.0], [np.inf, 1.0]], None, 'first: beam 1'),
    ([np.nan, 0.0], [[1.0, 1.0]], None, 'non-finite'),
    ([0.0, 0.0], [[1.0, 1.0, 0.0]], None, r'endpoints must have shape \(N, 2\)'),
    ([0.0, 0.0], [1.0, 1.0], None, r'endpoints must have shape \(N, 2\)'),
    ([[0.0, 0.0]] * 3, [[1.0, 1.0]] * 2, None, r'origins must have shape \(2,\) or \(2, 2\)'),
    ([0.0, 0.0], [[1.0, 1.0]] * 2, [True], r'hit must be a \(2,\) bool array'),
    ([0.0, 0.0], [[1.0, 1.0]] * 2, [1, 0], r'hit must be a \(2,\) bool array'),
    ([0.0, 0.0], [[2000.0, 0.0]], None, 'beam 0 is 40001 cells long, more than max_beam_cells'),
    ([0.0, 0.0], [[900.0, 0.0], [0.0, 900.0]], None, 'grow the map to .* more than max_cells'),
])
def test_bad_beams_raise_and_leave_the_map_unchanged(origins: object, endpoints: object,
                                                     hit: object, message: str) -> None:
    m = OccupancyMap(MapConfig(resolution=RES, block=16))
    m.integrate(*room_scan(POSES[0]))
    before = (m.logodds.copy(), m.observed.copy(), m.hits.copy(), m.origin.copy())
    with pytest.raises(ValueError, match=message):
        m.integrate(origins, endpoints, None if hit is None else np.asarray(hit))
    for was, now in zip(before, (m.logodds, m.observed, m.hits, m.origin)):
        assert_array_equal(now, was)


# ---------------------------------------------------------------- scoring

def test_score_counts_against_a_hand_made_map() -> None:
    room = Room(segments=np.array([[[0.01, 0.26], [0.49, 0.26]]]))
    values = np.full((6, 6), -1, dtype=np.int8)
    values[2, 0:4] = [100, 80, 0, 50]        # wall cells (i, 2): 2 occupied, 4 seen, (4, 2) not
    values[3, 0] = 100                       # occupied, centre 0.09 m from the wall: near
    values[5, 0] = 100                       # occupied, 0.29 m from the wall
    values[3, 5] = 100                       # occupied, 0.108 m away, by the unseen (4, 2)
    score = score_map(values, 0.1, [0.0, 0.0], room)
    assert (score.occupied, score.occupied_on_walls) == (5, 3)
    assert (score.boundary, score.boundary_seen, score.boundary_seen_occupied) == (5, 4, 2)
    assert score.boundary_seen_near_occupied == 3     # (3, 2) has no occupied neighbour
    assert score.precision == 3 / 5
    assert score.recall == 2 / 4
    assert score.recall_one_cell == 3 / 4


def test_a_noise_free_map_is_precise() -> None:
    m = OccupancyMap(MapConfig(resolution=RES))
    for pose in POSES:
        m.integrate(*room_scan(pose))
    score = score_map(m.occupancy(), m.resolution, m.origin, ROOM)
    assert score.occupied > 200
    assert score.precision == 1.0    # every hit cell holds a wall point: centre <= 0.71 res


def test_score_of_an_empty_map_is_nan_and_bad_grids_raise() -> None:
    score = score_map(np.full((4, 4), -1, dtype=np.int8), 0.1, [0.0, 0.0], ROOM)
    assert math.isnan(score.precision) and math.isnan(score.recall)
    with pytest.raises(ValueError, match=r'\(height, width\)'):
        score_map(np.zeros(4, dtype=np.int8), 0.1, [0.0, 0.0], ROOM)
    with pytest.raises(ValueError, match='resolution'):
        score_map(np.zeros((2, 2), dtype=np.int8), 0.0, [0.0, 0.0], ROOM)
    with pytest.raises(ValueError, match='origin'):
        score_map(np.zeros((2, 2), dtype=np.int8), 0.1, [0.0], ROOM)


def test_recall_hits_counts_the_cells_holding_a_true_hit_point() -> None:
    room = Room(segments=np.array([[[0.01, 0.26], [0.49, 0.26]]]))
    values = np.full((6, 6), -1, dtype=np.int8)
    values[2, 0:4] = [100, 80, 0, 50]        # (0, 2), (1, 2) occupied; (2, 2), (3, 2) not
    seen = np.array([
        [0.05, 0.26], [0.07, 0.29],           # two points in cell (0, 2): one cell
        [0.15, 0.26],                         # (1, 2), occupied
        [0.25, 0.26], [0.35, 0.26],           # (2, 2) free, (3, 2) at 50: not occupied
        [np.nan, np.nan],                     # a beam that saw no wall: left out
        [0.75, 0.26],                         # outside the 6 x 6 grid: seen, not occupied
    ])
    score = score_map(values, 0.1, [0.0, 0.0], room, seen_points=seen)
    assert (score.hit_cells, score.hit_cells_occupied) == (5, 2)
    assert score.recall_hits == 2 / 5
    assert score.recall == 2 / 4               # the chain-cell figures are unchanged
    without = score_map(values, 0.1, [0.0, 0.0], room)
    assert math.isnan(without.recall_hits) and without.hit_cells == 0
    assert without.recall == score.recall and without.precision == score.precision
    with pytest.raises(ValueError, match=r'seen_points must have shape \(M, 2\)'):
        score_map(values, 0.1, [0.0, 0.0], room, seen_points=np.zeros(4))


def test_one_noise_free_scan_occupies_exactly_the_cells_of_its_true_hit_points() -> None:
    m = OccupancyMap(MapConfig(resolution=RES))
    m.integrate(*room_scan(POSES[0]))
    truth = ROOM.hit_points(pose_to_matrix(*POSES[0]), beam_angles(BEAMS, ANGLE_MIN, INC),
                            RANGE_MIN, RANGE_MAX)
    values = m.occupancy()
    score = score_map(values, m.resolution, m.origin, ROOM, seen_points=truth)
    # rule 3: a cell some beam ends in gets no miss from that scan, so each is occupied
    assert score.recall_hits == 1.0
    cells = {tuple(c) for c in cell_of(m, truth[np.isfinite(truth[:, 0])]).tolist()}
    j, i = np.nonzero(values > 50)
    assert cells == set(zip(i.tolist(), j.tolist()))
    assert score.hit_cells == score.occupied == len(cells)
