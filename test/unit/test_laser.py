"""The simulated laser's pure parts against references written here.

Beam times, the ranges of a moving laser, REP-117 values, seeded noise, dropout, the scan
grid, the caster's culling.
"""

from __future__ import annotations

from fractions import Fraction
import math
from pathlib import Path

import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest

from planar_robot.frames import FrameGraph
from planar_robot.laser import (
    LaserSpec,
    LaserSpecError,
    ScanGrid,
    cast_scan,
    measure,
    scan_intensities,
    scan_rng,
)
from planar_robot.room import RayCaster, box_segments, load_room
from planar_robot.scan import beam_phasors, valid_mask

ROOT = Path(__file__).resolve().parents[2]
ROOM = load_room(ROOT / 'data' / 'room.yaml')
MOUNT = (0.2, 0.0, math.pi)
SEP = 0.5
"""m: wheel separation of the arcs driven here."""


def lab_spec(**fields: float | None) -> LaserSpec:
    return LaserSpec.spanning(361, -math.pi / 2, math.pi / 2, **fields)


# -- references, written here with Python floats ---------------------------------------------


def ray_range(ox: float, oy: float, heading: float, segments: np.ndarray) -> float:
    """First hit of the ray from (ox, oy) along ``heading`` (rad): Cramer's rule per segment.

    Solve o + t (cos h, sin h) = a + s (b - a) for (t, s); a hit needs t > 0, 0 <= s <= 1.
    """
    dx, dy = math.cos(heading), math.sin(heading)
    best = math.inf
    for (ax, ay), (bx, by) in segments.tolist():
        ex, ey = bx - ax, by - ay
        det = -dx * ey + dy * ex          # det [[dx, -ex], [dy, -ey]]
        if abs(det) < 1e-14:
            continue
        rx, ry = ax - ox, ay - oy
        t = (-rx * ey + ry * ex) / det
        s = (dx * ry - dy * rx) / det
        if t > 0.0 and 0.0 <= s <= 1.0:
            best = min(best, t)
    return best


def arc_pose(pose0: tuple[float, float, float], v: float, w: float,
             t: float) -> tuple[float, float, float]:
    """The lab's arc in its R = v / w form (w != 0), at t s."""
    x, y, th = pose0
    r = v / w
    return (x - r * math.sin(th) + r * math.sin(th + w * t),
            y + r * math.cos(th) - r * math.cos(th + w * t), th + w * t)


def laser_of(base: tuple[float, float, float]) -> tuple[float, float, float]:
    """The laser's pose in the world from the base's, the mount composed by hand."""
    x, y, th = base
    mx, my, mth = MOUNT
    return (x + math.cos(th) * mx - math.sin(th) * my,
            y + math.sin(th) * mx + math.cos(th) * my, th + mth)


# -- beam times -------------------------------------------------------------------------------


@pytest.mark.parametrize('time_increment', [1.0 / 3610.0, -2.5e-4, 1e-3 / 3.0, 0.0])
def test_beam_times_are_the_stamp_plus_i_increments_rounded_to_ns(time_increment: float) -> None:
    spec = lab_spec(time_increment=time_increment)
    stamp = 1_700_000_000_123_456_789
    got = spec.beam_stamps(stamp)
    step = Fraction(time_increment) * 10**9  # the exact product, rounded half to even
    expected = [stamp + round(i * step) for i in range(361)]
    assert got.dtype == np.int64
    assert got.tolist() == expected
    lo, hi = spec.sweep_ns()
    assert (lo, hi) == (min(0, expected[-1] - stamp), max(0, expected[-1] - stamp))


def test_the_default_sweep_fills_the_period_but_one_beam() -> None:
    rate, beams = 10.0, 361
    spec = LaserSpec.spanning(beams, -1.0, 1.0, time_increment=1.0 / (rate * beams))
    assert spec.sweep_ns() == (0, round(Fraction(360, 3610) * 10**9))
    assert spec.sweep_ns()[1] < 10**9 / rate


def test_as_sent_rounds_the_wire_fields_and_casts_the_beams_a_receiver_rebuilds() -> None:
    spec = lab_spec(time_increment=1.0 / 3610.0, scan_time=0.1, range_min=0.02)
    sent = spec.as_sent()
    for name in ('angle_min', 'angle_increment', 'range_min', 'range_max', 'time_increment',
                 'scan_time'):
        value = getattr(sent, name)
        assert value == float(np.float32(getattr(spec, name))), name
        assert value == float(np.float32(value))
    # A receiver rebuilds beam i at float(msg.angle_min) + i * float(msg.angle_increment).
    rebuilt = np.float32(sent.angle_min) + np.arange(361) * float(np.float32(
        sent.angle_increment))
    assert_array_equal(sent.angles(), rebuilt)
    assert np.max(np.abs(sent.angles() - spec.angles())) > 0.0  # the rounding is real


# -- ranges ----------------------------------------------------------------------------------


@pytest.mark.parametrize('rule, bound', [('arc', 1e-9), ('linear', None)])
def test_a_moving_laser_sees_each_beam_from_its_own_pose(rule: str, bound: float | None) -> None:
    """The robot drives an arc at 1 m/s, 1.6 rad/s; poses sampled at 50 Hz into the graph."""
    pose0 = (5.0, -7.0, -math.pi / 4)  # the lab pose, in the room's free space
    v, w = 1.0, 1.6
    graph = FrameGraph(interpolation=rule)
    graph.set_transform('base_link', 'laser', 0, MOUNT, static=True)
    t0 = 10**9
    for k in range(11):
        graph.set_transform('odom', 'base_link', t0 + k * 20_000_000,
                            arc_pose(pose0, v, w, 0.02 * k))
    spec = lab_spec(time_increment=1.0 / 3610.0)
    stamp = t0 + 3_000_000  # mid-interval: the sweep spans five sample intervals
    stamps = spec.beam_stamps(stamp)
    ranges = cast_scan(ROOM.caster, graph.lookup('odom', 'laser', stamps), spec)
    expected = []
    for i, ts in enumerate(stamps.tolist()):
        x, y, th = laser_of(arc_pose(pose0, v, w, (ts - t0) / 1e9))
        expected.append(ray_range(x, y, th + spec.angle_min + i * spec.angle_increment,
                                  ROOM.segments))
    assert np.all(np.isfinite(expected))
    error = np.abs(ranges - np.array(expected))
    if bound is not None:
        assert np.max(error) < bound
    else:  # the chord: off the arc by up to v w dt^2 / 8 = 8e-5 m
        assert 1e-5 < np.max(error) < 1e-3
    # One pose for the whole sweep (the stamp's) would be centimetres off.
    still = cast_scan(ROOM.caster, graph.lookup('odom', 'laser', stamp), spec)
    assert np.max(np.abs(still - np.array(expected))) > 0.05


def test_an_instantaneous_scan_is_cast_from_one_pose() -> None:
    spec = lab_spec()
    pose = laser_of((5.0, -7.0, -math.pi / 4))
    laser2world = np.array([[math.cos(pose[2]), -math.sin(pose[2]), pose[0]],
                            [math.sin(pose[2]), math.cos(pose[2]), pose[1]], [0, 0, 1]])
    ranges = cast_scan(ROOM.caster, laser2world, spec)
    expected = [ray_range(pose[0], pose[1], pose[2] + a, ROOM.segments)
                for a in spec.angles().tolist()]
    assert_allclose(ranges, expected, rtol=0, atol=1e-9)
    # The project's scan file was cast from this pose (two decimals).
    data = np.loadtxt(ROOT / 'data' / 'laserscan.dat')
    assert_allclose(ranges, data, rtol=0, atol=0.005 + 1e-9)


def test_inside_a_box_every_beam_hits_its_walls() -> None:
    box = box_segments([1.0, 2.0], [2.0, 1.0])       # x in [0, 2], y in [1.5, 2.5]
    walls = np.array([[[-10.0, -10.0], [10.0, -10.0]]])
    caster = RayCaster(np.concatenate([walls, box]))
    spec = LaserSpec.spanning(8, -math.pi, math.pi * 3 / 4)  # every 45 degrees
    ranges = cast_scan(caster, np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 2.0], [0, 0, 1]]), spec)
    # From (1, 2): 1 m to the sides x = 0 and 2, 0.5 m to y = 1.5 and 2.5; at 45 degrees the
    # long sides come first, at 0.5 / sin 45.
    diagonal = 0.5 / math.sin(math.pi / 4)
    assert_allclose(ranges, [1.0, diagonal, 0.5, diagonal, 1.0, diagonal, 0.5, diagonal],
                    rtol=0, atol=1e-12)


def test_outside_every_wall_beams_that_miss_report_inf_and_the_rest_hit() -> None:
    box = box_segments([0.0, 0.0], [1.0, 1.0])
    spec = LaserSpec.spanning(5, -math.pi / 2, math.pi / 2, range_max=30.0)
    # At (5, 0) looking along +x (away from the box): nothing at all.
    away = np.array([[1.0, 0.0, 5.0], [0.0, 1.0, 0.0], [0, 0, 1]])
    r = measure(cast_scan(RayCaster(box), away, spec), spec)
    assert r.tolist() == [math.inf] * 5
    # Turned to face the box: the middle beam hits its near side at 4.5 m.
    facing = np.array([[-1.0, 0.0, 5.0], [0.0, -1.0, 0.0], [0, 0, 1]])
    r = measure(cast_scan(RayCaster(box), facing, spec), spec)
    assert r[2] == pytest.approx(4.5, abs=1e-6)
    assert np.isinf(r[[0, 1, 3, 4]]).all() and (r[[0, 1, 3, 4]] > 0).all()


def test_rep117_values_too_close_out_of_range_and_bounds_inclusive() -> None:
    spec = LaserSpec(beams=6, angle_min=0.0, angle_increment=0.1, range_min=0.5,
                     range_max=4.0, hit_intensity=7.0)
    exact = np.array([0.2, 0.5, 2.0, 4.0, 4.5, math.inf])
    r = measure(exact, spec)
    assert r[0] == -math.inf                       # a hit closer than range_min
    assert r[1:4].tolist() == [0.5, 2.0, 4.0]      # both bounds are valid returns
    assert r[4] == math.inf and r[5] == math.inf   # beyond range_max, and nothing hit
    assert valid_mask(r, spec.range_min, spec.range_max).tolist() == [False, True, True, True,
                                                                      False, False]
    assert scan_intensities(r, spec).tolist() == [0.0, 7.0, 7.0, 7.0, 0.0, 0.0]
    assert scan_intensities(r, LaserSpec(beams=6, angle_min=0.0, angle_increment=0.1)) is None
    # Reported values are float32 values: what the wire carries, classified as sent.
    just_over = np.array([4.0 + 1e-7, 0.5 - 1e-8, 1.0, 1.0, 1.0, 1.0])
    sent = measure(just_over, spec)
    assert sent[0] == 4.0 and sent[1] == 0.5       # float32 rounds them onto the bounds
    assert_array_equal(sent, sent.astype(np.float32))


def test_noise_is_reproducible_from_the_seed_and_has_its_stddev() -> None:
    spec = lab_spec(range_noise_stddev=0.01)
    exact = np.full(361, 5.0)
    first = measure(exact, spec, scan_rng(7, 3))
    assert_array_equal(measure(exact, spec, scan_rng(7, 3)), first)
    assert not np.array_equal(measure(exact, spec, scan_rng(7, 4)), first)
    assert not np.array_equal(measure(exact, spec, scan_rng(8, 3)), first)
    # The noise of scan k is numpy's normal stream of SeedSequence([seed, k]).
    stream = np.random.default_rng(np.random.SeedSequence([7, 3])).normal(0.0, 0.01, 361)
    assert_array_equal(first, (5.0 + stream).astype(np.float32))
    samples = np.concatenate([measure(exact, spec, scan_rng(1, k)) for k in range(200)]) - 5.0
    n = samples.size  # 72200: the sample std is within 1 % of sigma at ~4 standard errors
    assert abs(samples.mean()) < 5 * 0.01 / math.sqrt(n)
    assert samples.std() == pytest.approx(0.01, rel=0.01)
    with pytest.raises(ValueError, match='needs a random generator'):
        measure(exact, spec)


def test_no_noise_gives_the_exact_ranges_as_float32() -> None:
    exact = np.linspace(0.3, 12.0, 361)
    assert_array_equal(measure(exact, lab_spec()), exact.astype(np.float32))


@pytest.mark.parametrize('p', [0.05, 0.3, 1.0])
def test_dropout_fraction_is_the_probability_and_dropped_beams_are_nan(p: float) -> None:
    spec = lab_spec(dropout_probability=p)
    exact = np.full(361, 3.0)
    scans = np.stack([measure(exact, spec, scan_rng(2, k)) for k in range(100)])
    dropped = np.isnan(scans)
    assert_array_equal(scans[~dropped], 3.0)
    n = dropped.size
    sigma = math.sqrt(p * (1 - p) / n)
    assert abs(dropped.mean() - p) <= 5 * sigma + 1e-12


def test_noise_and_dropout_classify_after_the_noise() -> None:
    spec = LaserSpec(beams=2000, angle_min=0.0, angle_increment=1e-3, range_min=1.0,
                     range_max=2.0, range_noise_stddev=0.1)
    r = measure(np.full(2000, 1.0), spec, scan_rng(0, 0))  # half fall below range_min
    low = r == -math.inf
    assert 0.4 < low.mean() < 0.6
    assert np.all(r[~low] >= 1.0)


# -- the scan grid ---------------------------------------------------------------------------


def test_scan_stamps_stay_on_the_grid_whatever_the_timer_jitter() -> None:
    grid = ScanGrid(10.0)
    assert grid.due(10**9, 5) == ([], 0)          # not started: nothing
    grid.start(1_000_000_000)
    assert grid.due(999_999_999, 5) == ([], 0)
    got = []
    for now in (1_000_000_000, 1_103_000_000, 1_199_999_999, 1_200_000_000, 1_450_000_000):
        due, skipped = grid.due(now, 5)
        assert skipped == 0
        got += due
    assert got == [(k, 1_000_000_000 + k * 100_000_000) for k in range(5)]
    assert grid.last_ns == 1_400_000_000
    assert grid.due(1_450_000_000, 5) == ([], 0)  # each scan is issued once


def test_a_rate_that_is_not_whole_nanoseconds_does_not_drift() -> None:
    grid = ScanGrid(7.0)
    grid.start(0)
    due, _ = grid.due(10 * 10**9, 1000)
    assert [s for _, s in due] == [round(Fraction(k * 10**9, 7)) for k in range(71)]


def test_a_leap_ahead_issues_the_newest_scans_and_counts_the_skipped() -> None:
    grid = ScanGrid(10.0)
    grid.start(0)
    grid.due(0, 3)
    due, skipped = grid.due(2_050_000_000, 3)
    assert due == [(18, 1_800_000_000), (19, 1_900_000_000), (20, 2_000_000_000)]
    assert skipped == 17
    grid.reset()
    assert not grid.started and grid.last_ns is None and grid.due(3 * 10**9, 3) == ([], 0)


# -- specs and the caster ----------------------------------------------------------------------


@pytest.mark.parametrize(('fields', 'message'), [
    ({'beams': 1}, 'beams: must be an integer in 2..100000, got 1'),
    ({'beams': 2.5}, 'beams: must be an integer in 2..100000, got 2.5'),
    ({'angle_increment': 0.0}, 'angle_increment: must be > 0, got 0.0'),
    ({'angle_increment': math.nan}, 'angle_increment: must be finite, got nan'),
    ({'angle_increment': 0.1, 'beams': 100},
     'angle_max: the beams span 9.9 rad, more than a full turn (2 pi)'),
    ({'range_min': -0.1}, 'range_min: must be >= 0, got -0.1'),
    ({'range_max': 0.01}, 'range_max: must exceed range_min (0.02), got 0.01'),
    ({'range_max': math.inf}, 'range_max: must be finite, got inf'),
    ({'time_increment': math.inf}, 'time_increment: must be finite, got inf'),
    ({'scan_time': -1.0}, 'scan_time: must be >= 0, got -1.0'),
    ({'range_noise_stddev': -0.01}, 'range_noise_stddev: must be >= 0, got -0.01'),
    ({'dropout_probability': 1.5}, 'dropout_probability: must be in [0, 1], got 1.5'),
    ({'hit_intensity': math.nan}, 'hit_intensity: must be finite, got nan'),
])
def test_a_bad_spec_names_its_field_and_what_is_wrong(fields: dict[str, float],
                                                      message: str) -> None:
    base = {'beams': 10, 'angle_min': 0.0, 'angle_increment': 0.01}
    with pytest.raises(LaserSpecError) as err:
        LaserSpec(**{**base, **fields})  # type: ignore[arg-type]
    assert err.value.field == message.partition(':')[0]
    assert str(err.value) == message


def test_spanning_names_angle_max_when_it_is_not_above_angle_min() -> None:
    with pytest.raises(LaserSpecError, match='^angle_max: '):
        LaserSpec.spanning(10, 1.0, 1.0)
    full = LaserSpec.spanning(361, -math.pi, math.pi)
    assert full.angle_max == pytest.approx(math.pi, abs=1e-15)


def test_casting_against_many_segments_matches_the_reference_and_culling_is_exact() -> None:
    rng = np.random.default_rng(11)
    centres = rng.uniform(-40.0, 40.0, size=(250, 2))
    segments = np.concatenate([box_segments(c, [0.4, 0.6], float(yaw))
                               for c, yaw in zip(centres, rng.uniform(0, 3, 250))])
    caster = RayCaster(segments)
    origins = np.array([[0.3, 0.1]]) + rng.uniform(-0.05, 0.05, size=(400, 2))
    angles = rng.uniform(-math.pi, math.pi, 400)
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    full = caster.cast(origins, directions)
    culled = caster.cast(origins, directions, max_range=10.0)
    expected = np.array([ray_range(ox, oy, a, segments)
                         for (ox, oy), a in zip(origins.tolist(), angles.tolist())])
    assert_allclose(full, expected, rtol=1e-12, atol=0)
    near = expected <= 10.0
    assert 50 < near.sum() < 400  # both kinds are there
    assert_allclose(culled[near], expected[near], rtol=1e-12, atol=0)
    assert np.all((culled[~near] == expected[~near]) | np.isinf(culled[~near]))


def test_the_caster_refuses_bad_shapes() -> None:
    caster = RayCaster(box_segments([0.0, 0.0], [1.0, 1.0]))
    with pytest.raises(ValueError, match=r'directions must have shape \(N, 2\)'):
        caster.cast([0.0, 0.0], [1.0, 0.0])
    with pytest.raises(ValueError, match='origins must be'):
        caster.cast(np.zeros((3, 2)), np.ones((2, 2)))
    with pytest.raises(ValueError, match='non-empty finite'):
        RayCaster(np.zeros((0, 2, 2)))
    spec = lab_spec()
    with pytest.raises(ValueError, match=r'laser2world must be \(3, 3\) or \(361, 3, 3\)'):
        cast_scan(caster, np.eye(3)[None], spec)
    assert beam_phasors(361, spec.angle_min, spec.angle_increment).shape == (361,)
