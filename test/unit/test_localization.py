"""Scan matching against the room: fields, convergence, the per-point reference, covariance."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest

from planar_robot.localization import (
    MatchConfig,
    match,
    match_reference,
    pose_covariance,
    search,
)
from planar_robot.map_io import GridMap, save_map
from planar_robot.match_field import MatchField, field_from_file
from planar_robot.projection import project_scan
from planar_robot.room import load_room
from planar_robot.scan import angle_increment_for
from planar_robot.se2 import compose, invert, matrix_to_pose, pose_to_matrix, wrap_angle

ROOT = Path(__file__).resolve().parents[2]
ROOM = load_room(ROOT / 'data' / 'room.yaml')
ROOM2MAP = pose_to_matrix(5.0, -7.0, -math.pi / 4)
N = 361
AMIN = -math.pi / 2
INC = angle_increment_for(N, -math.pi / 2, math.pi / 2)
LASER2BASE = pose_to_matrix(0.2, 0.0, math.pi)


@pytest.fixture(scope='module')
def field() -> MatchField:
    return MatchField.from_segments(ROOM.segments, 0.02)


def free_poses(rng: np.random.Generator, count: int) -> list[np.ndarray]:
    """Robot poses in map inside the room, outside the boxes, 0.4 m clear of everything."""
    out = []
    seg = ROOM.segments
    while len(out) < count:
        room_pose = np.array([rng.uniform(-8.5, 1.0), rng.uniform(-6.5, 0.2),
                              rng.uniform(-math.pi, math.pi)])
        pose = matrix_to_pose(ROOM2MAP @ pose_to_matrix(*room_pose))
        x, y = pose[:2]
        a, b = seg[:, 0], seg[:, 1]
        crosses = (a[:, 1] > y) != (b[:, 1] > y)
        with np.errstate(divide='ignore', invalid='ignore'):
            x_at = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
        inside = np.count_nonzero(crosses & (x_at > x)) % 2 == 1   # odd: in the room, no box
        if inside and ROOM.distance(pose[None, :2])[0] > 0.4:
            out.append(pose)
    return out


def scan_points(base2map: np.ndarray, odom2map: np.ndarray, noise: float = 0.0,
                rng: np.random.Generator | None = None) -> np.ndarray:
    """The scan's points in odom: cast in the room from the true pose, seen through odom."""
    laser2map = base2map @ LASER2BASE
    ranges = ROOM.cast(laser2map, AMIN + INC * np.arange(N))
    if noise:
        ranges = ranges + rng.normal(0.0, noise, N)
    laser2odom = invert(pose_to_matrix(*odom2map)) @ laser2map
    return project_scan(ranges, AMIN, INC, 0.02, 30.0, laser2odom)[0]


def base_error(odom2map: np.ndarray, true_odom2map: np.ndarray,
               base2map: np.ndarray) -> tuple[float, float]:
    """(m, rad) error of the base in map estimated through ``odom2map``."""
    got = compose(pose_to_matrix(*odom2map), invert(pose_to_matrix(*true_odom2map)), base2map)
    e = matrix_to_pose(got) - matrix_to_pose(base2map)
    return float(np.hypot(e[0], e[1])), abs(float(wrap_angle(e[2])))


def guess_off_by(base2map: np.ndarray, truth: np.ndarray, dx: float, dy: float,
                 dtheta: float) -> np.ndarray:
    """The ``odom2map`` that puts the base at its true pose moved by (dx, dy, dtheta) in map."""
    base = matrix_to_pose(base2map)
    wrong = pose_to_matrix(base[0] + dx, base[1] + dy, base[2] + dtheta)
    return matrix_to_pose(wrong @ invert(base2map) @ pose_to_matrix(*truth))


def test_segment_field_holds_each_cells_distance_and_nearest_line(field: MatchField) -> None:
    rng = np.random.default_rng(3)
    h, w = field.shape
    j, i = rng.integers(0, h, 2000), rng.integers(0, w, 2000)
    centres = field.centres()[j, i]
    assert_allclose(field.distance[j, i], ROOM.distance(centres), rtol=0, atol=1e-12)
    n, c = field.normals[j, i, 0], field.offsets[j, i, 0]
    assert_allclose(np.linalg.norm(n, axis=1), 1.0, rtol=0, atol=1e-12)
    assert_allclose(np.linalg.norm(field.normals[j, i, 1], axis=1), 1.0, rtol=0, atol=1e-12)
    seg = ROOM.segments[field.candidates[j, i]]            # nearest, second nearest
    first = ROOM.distance(centres) == np.min(np.stack(
        [np.linalg.norm(centres - (seg[:, k, 0] + np.clip(np.sum(
            (centres - seg[:, k, 0]) * (seg[:, k, 1] - seg[:, k, 0]), axis=1)
            / np.sum((seg[:, k, 1] - seg[:, k, 0]) ** 2, axis=1), 0, 1)[:, None]
            * (seg[:, k, 1] - seg[:, k, 0])), axis=1) for k in range(2)]), axis=0)
    assert first.all()
    # the line's distance is at most the segment's (equal where the foot is inside it)
    assert np.all(np.abs(np.sum(n * centres, axis=1) - c) <= field.distance[j, i] + 1e-12)


def test_exact_scans_give_the_correction_exactly(field: MatchField) -> None:
    rng = np.random.default_rng(7)
    for base in free_poses(rng, 20):
        base2map = pose_to_matrix(*base)
        truth = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 0.3)])
        pts = scan_points(base2map, truth)
        start = guess_off_by(base2map, truth, 0.05, -0.04, 0.02)
        result = match(field, pts, start, MatchConfig(gate_max=0.3))
        assert result.ok
        dist, angle = base_error(result.odom2map, truth, base2map)
        assert dist < 1e-9 and angle < 1e-9, (base, result)
        assert result.rms < 1e-9


def test_from_half_a_metre_and_20_deg_with_the_search(field: MatchField) -> None:
    rng = np.random.default_rng(11)
    for base in free_poses(rng, 30):
        base2map = pose_to_matrix(*base)
        truth = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-0.3, 0.3)])
        pts = scan_points(base2map, truth, 0.01, rng)
        off = rng.normal(size=2)
        off *= 0.5 / np.linalg.norm(off)
        guess = guess_off_by(base2map, truth, off[0], off[1],
                             math.radians(20.0) * rng.choice([-1.0, 1.0]))
        pivot = (pose_to_matrix(*guess) @ invert(pose_to_matrix(*truth)) @ base2map)[:2, 2]
        start = search(field, pts, guess, pivot, 0.6, math.radians(25.0))
        result = match(field, pts, start)
        dist, angle = base_error(result.odom2map, truth, base2map)
        # 0.01 m range noise, one scan: the goal's bounds (0.02 m, 0.5 deg)
        assert dist < 0.02 and angle < math.radians(0.5), (base, truth, result)


def test_the_per_point_reference_agrees(field: MatchField) -> None:
    rng = np.random.default_rng(2)
    for base in free_poses(rng, 3):
        truth = np.array([0.2, -0.1, 0.05])
        pts = scan_points(pose_to_matrix(*base), truth, 0.01, rng)
        start = truth + [0.1, 0.05, -0.03]
        fast, slow = match(field, pts, start), match_reference(field, pts, start)
        assert fast.iterations == slow.iterations and fast.inliers == slow.inliers
        assert_allclose(fast.odom2map, slow.odom2map, rtol=0, atol=1e-12)
        assert_allclose(fast.covariance, slow.covariance, rtol=1e-9, atol=0)


def test_too_few_points_near_the_map_keep_the_estimate(field: MatchField) -> None:
    pts = np.array([[100.0, 100.0]] * 50 + [[np.nan, 0.0]])
    start = np.array([0.1, 0.2, 0.3])
    result = match(field, pts, start)
    assert not result.ok and result.inliers == 0
    assert_array_equal(result.odom2map, start)


def test_pose_covariance_is_the_jacobian_of_the_composition() -> None:
    rng = np.random.default_rng(4)
    t = np.array([0.3, -0.2, 0.4])
    base2odom = pose_to_matrix(1.5, 2.0, -0.7)
    cov = np.cov(rng.normal(size=(3, 50)))
    base = matrix_to_pose(pose_to_matrix(*t) @ base2odom)
    eps = 1e-6
    A = np.empty((3, 3))
    for k in range(3):
        d = np.zeros(3)
        d[k] = eps
        plus = matrix_to_pose(pose_to_matrix(*(t + d)) @ base2odom)
        minus = matrix_to_pose(pose_to_matrix(*(t - d)) @ base2odom)
        A[:, k] = (plus - minus) / (2 * eps)
    assert_allclose(pose_covariance(t, cov, base), A @ cov @ A.T, rtol=1e-8, atol=1e-12)


def test_jump_flood_finds_the_nearest_occupied_cell() -> None:
    rng = np.random.default_rng(9)
    values = np.where(rng.random((60, 80)) < 0.01, 100, 0).astype(np.int8)
    field = MatchField.from_grid(values, 0.05, [1.0, -2.0, 0.0])
    occ = np.argwhere(values > 50)[:, ::-1]            # (i, j)
    centres = field.centres().reshape(-1, 2)
    occ_centres = np.array([1.0, -2.0]) + (occ + 0.5) * 0.05
    brute = np.min(np.linalg.norm(centres[:, None] - occ_centres[None], axis=-1), axis=1)
    assert_allclose(field.distance.reshape(-1), brute, rtol=0, atol=1e-12)


def test_a_saved_map_localizes_to_within_a_cell(tmp_path: Path) -> None:
    # rasterize the room at 0.05 m (cells within half a cell of a wall are occupied)
    res = 0.05
    lo = ROOM.segments.reshape(-1, 2).min(axis=0) - 0.5
    shape = tuple(np.ceil((ROOM.segments.reshape(-1, 2).max(axis=0) + 0.5 - lo) / res)
                  .astype(int))[::-1]
    jj, ii = np.mgrid[0:shape[0], 0:shape[1]]
    centres = lo + (np.stack([ii, jj], axis=-1) + 0.5) * res
    d = ROOM.distance(centres.reshape(-1, 2)).reshape(shape)
    values = np.where(d <= res / 2, 100, 0).astype(np.int8)
    yaml_path, _ = save_map(tmp_path / 'room', GridMap(values, res, np.array([*lo, 0.0])))
    field, what = field_from_file(yaml_path)
    assert 'point to point' in what and field.resolution == res
    room_field, what = field_from_file(ROOT / 'data' / 'room.yaml')
    assert 'point to line' in what and room_field.resolution == 0.02
    rng = np.random.default_rng(5)
    for base in free_poses(rng, 5):
        base2map = pose_to_matrix(*base)
        truth = np.array([0.2, -0.3, 0.1])
        pts = scan_points(base2map, truth)
        start = guess_off_by(base2map, truth, 0.1, -0.1, math.radians(3.0))
        result = match(field, pts, start)
        dist, angle = base_error(result.odom2map, truth, base2map)
        assert dist < res / 2 and angle < math.radians(0.5)


@pytest.mark.parametrize('kwargs, match_text', [
    ({'gate_max': 0.0}, 'gate_max must be a positive'),
    ({'gate_min': 2.0}, 'must not exceed gate_max'),
    ({'iterations': 0}, 'iterations must be'),
])
def test_bad_config_is_refused(kwargs: dict[str, float], match_text: str) -> None:
    with pytest.raises(ValueError, match=match_text):
        MatchConfig(**kwargs)
