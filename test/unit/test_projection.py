"""Scan projection to world points and cloud records vs the per-beam formula."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest

from planar_robot.frames import FrameGraph
from planar_robot.projection import (
    beam_stamps,
    cloud_array,
    cloud_dtype,
    project_scan,
    scan_cloud,
)
from planar_robot.room import load_room
from planar_robot.scan import angle_increment_for, load_scan
from planar_robot.se2 import pose_to_matrix

ROOT = Path(__file__).resolve().parents[2]
LAB_ROBOT = (5.0, -7.0, -math.pi / 4)
LAB_MOUNT = (0.2, 0.0, math.pi)
ROUNDING = 0.005
"""The scan file's ranges have two decimals: each is within 5 mm of the true range."""


def per_beam(ranges: np.ndarray, angle_min: float, inc: float, range_min: float,
             range_max: float, laser2global: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """The lab's formula, beam by beam: ``T @ [r cos a, r sin a, 1]`` for each valid beam."""
    out, index = [], []
    for i, r in enumerate(ranges):
        if not (math.isfinite(r) and range_min <= r <= range_max):
            continue
        a = angle_min + i * inc
        T = laser2global if laser2global.ndim == 2 else laser2global[i]
        out.append((T @ np.array([r * math.cos(a), r * math.sin(a), 1.0]))[:2])
        index.append(i)
    return np.array(out).reshape(-1, 2), index


@pytest.fixture
def scan() -> np.ndarray:
    rng = np.random.default_rng(7)
    ranges = rng.uniform(0.1, 12.0, size=181)
    ranges[[0, 5, 17, 90, 180]] = [np.nan, np.inf, -1.0, 0.01, 20.0]
    return ranges


def test_beam_stamps_are_exact_integer_offsets() -> None:
    stamps = beam_stamps(1_700_000_000_123_456_789, 4, 0.000125)
    assert stamps.dtype == np.int64
    assert_array_equal(stamps - 1_700_000_000_123_456_789, [0, 125_000, 250_000, 375_000])
    assert_array_equal(beam_stamps(10_000, 3, -1e-6), [10_000, 9_000, 8_000])


def test_beam_stamps_refuse_a_non_finite_increment() -> None:
    with pytest.raises(ValueError, match='time_increment'):
        beam_stamps(0, 3, math.nan)


@pytest.mark.parametrize('pose', [(0.0, 0.0, 0.0), (5.0, -7.0, -math.pi / 4), (-3, 2, 2.5)])
def test_one_transform_matches_the_per_beam_formula(scan: np.ndarray, pose: tuple) -> None:
    laser2global = pose_to_matrix(*pose) @ pose_to_matrix(*LAB_MOUNT)
    inc = angle_increment_for(scan.size, -math.pi / 2, math.pi / 2)
    points, index = project_scan(scan, -math.pi / 2, inc, 0.05, 15.0, laser2global)
    expected, expected_index = per_beam(scan, -math.pi / 2, inc, 0.05, 15.0, laser2global)
    assert_array_equal(index, expected_index)
    assert_allclose(points, expected, atol=1e-12)
    assert not {0, 5, 17, 90, 180} & set(index.tolist())
    assert index.size == scan.size - 5


def test_one_transform_per_beam_matches_the_per_beam_formula(scan: np.ndarray) -> None:
    rng = np.random.default_rng(8)
    poses = rng.uniform([-5, -5, -math.pi], [5, 5, math.pi], size=(scan.size, 3))
    laser2global = pose_to_matrix(poses[:, 0], poses[:, 1], poses[:, 2])
    points, index = project_scan(scan, -1.0, 0.01, 0.05, 15.0, laser2global)
    expected, expected_index = per_beam(scan, -1.0, 0.01, 0.05, 15.0, laser2global)
    assert_array_equal(index, expected_index)
    assert_allclose(points, expected, atol=1e-12)


def test_per_beam_transforms_must_match_the_beam_count(scan: np.ndarray) -> None:
    with pytest.raises(ValueError, match=r'\(181, 3, 3\)'):
        project_scan(scan, -1.0, 0.01, 0.05, 15.0, np.broadcast_to(np.eye(3), (180, 3, 3)))


@pytest.mark.parametrize(('angle_min', 'inc'), [(math.nan, 0.01), (-1.0, math.inf)])
def test_non_finite_angles_are_refused(scan: np.ndarray, angle_min: float, inc: float) -> None:
    with pytest.raises(ValueError, match='must be finite'):
        project_scan(scan, angle_min, inc, 0.05, 15.0, np.eye(3))


def test_moving_robot_each_beam_uses_the_pose_at_its_own_time() -> None:
    # base_link drives along +x at 2 m/s from t0; the laser turned by pi on it.
    t0 = 1_700_000_000 * 10**9
    graph = FrameGraph()
    graph.set_transform('odom', 'base_link', t0, [0.0, 0.0, 0.0])
    graph.set_transform('odom', 'base_link', t0 + 10**9, [2.0, 0.0, 0.0])
    graph.set_transform('base_link', 'laser', 0, LAB_MOUNT, static=True)
    ranges = np.full(11, 3.0)
    inc = angle_increment_for(11, -math.pi / 2, math.pi / 2)
    stamps = beam_stamps(t0, 11, 0.05)
    points, index = project_scan(ranges, -math.pi / 2, inc, 0.0, 10.0,
                                 graph.lookup('odom', 'laser', stamps))
    a = -math.pi / 2 + np.arange(11) * inc
    x_base = 2.0 * 0.05 * np.arange(11)
    expected = np.stack([x_base + 0.2 - 3.0 * np.cos(a), -3.0 * np.sin(a)], axis=-1)
    assert_allclose(points, expected, atol=1e-12)
    # A single lookup at the stamp would put every beam at x_base = 0: visibly different.
    frozen, _ = project_scan(ranges, -math.pi / 2, inc, 0.0, 10.0,
                             graph.lookup('odom', 'laser', t0))
    assert np.max(np.abs(frozen - expected)) > 0.9


def test_cloud_dtype_layout() -> None:
    plain, rich = cloud_dtype(False), cloud_dtype(True)
    assert plain.names == ('x', 'y', 'z', 'index') and plain.itemsize == 16
    assert rich.names == ('x', 'y', 'z', 'intensity', 'index') and rich.itemsize == 20
    assert [rich.fields[n][1] for n in rich.names] == [0, 4, 8, 12, 16]
    assert rich.fields['index'][0] == np.dtype('<u4')
    assert rich.fields['x'][0] == np.dtype('<f4')


def test_cloud_array_keeps_points_indices_and_picks_intensities() -> None:
    points = np.array([[1.0, 2.0], [-3.25, 4.5], [12.345678, -9.87654]])
    index = np.array([0, 2, 5])
    intensities = np.arange(6, dtype=np.float64) * 10.0
    cloud = cloud_array(points, index, intensities)
    assert_allclose(cloud['x'], points[:, 0], rtol=1e-7)
    assert_allclose(cloud['y'], points[:, 1], rtol=1e-7)
    assert_array_equal(cloud['z'], 0.0)
    assert_array_equal(cloud['intensity'], [0.0, 20.0, 50.0])
    assert_array_equal(cloud['index'], index)
    assert cloud_array(points, index).dtype == cloud_dtype(False)


def test_cloud_array_refuses_mismatched_inputs() -> None:
    with pytest.raises(ValueError, match='indices'):
        cloud_array(np.zeros((3, 2)), np.arange(2))


def lab_points(mount: tuple[float, float, float]) -> np.ndarray:
    ranges = load_scan(ROOT / 'data' / 'laserscan.dat')[0]
    laser2odom = pose_to_matrix(*LAB_ROBOT) @ pose_to_matrix(*mount)
    inc = angle_increment_for(ranges.size, -math.pi / 2, math.pi / 2)
    points, index = project_scan(ranges, -math.pi / 2, inc, 0.02, 30.0, laser2odom)
    assert index.size == ranges.size
    return points


def test_the_lab_scan_lands_on_the_room_walls_within_the_rounding() -> None:
    room = load_room(ROOT / 'data' / 'room.yaml')
    distance = room.distance(lab_points(LAB_MOUNT))
    assert np.max(distance) <= ROUNDING + 1e-9
    # The mount's yaw matters: without the pi turn the points miss the walls by metres.
    assert np.max(room.distance(lab_points((0.2, 0.0, 0.0)))) > 1.0


@pytest.mark.parametrize('per_beam_transforms', [False, True])
@pytest.mark.parametrize('with_intensities', [False, True])
@pytest.mark.parametrize('z', [0.0, 0.35])
def test_scan_cloud_is_cloud_array_of_project_scan(scan: np.ndarray, per_beam_transforms: bool,
                                                   with_intensities: bool, z: float) -> None:
    rng = np.random.default_rng(9)
    if per_beam_transforms:
        poses = rng.uniform([-5, -5, -math.pi], [5, 5, math.pi], size=(scan.size, 3))
        laser2global = pose_to_matrix(poses[:, 0], poses[:, 1], poses[:, 2])
    else:
        laser2global = pose_to_matrix(40.0, -30.0, 2.5) @ pose_to_matrix(*LAB_MOUNT)
    intensities = rng.uniform(0, 1000, scan.size) if with_intensities else None
    cloud = scan_cloud(scan, -1.0, 0.01, 0.05, 15.0, laser2global, intensities, z)
    points, index = project_scan(scan, -1.0, 0.01, 0.05, 15.0, laser2global)
    expected = cloud_array(points, index, intensities, z)
    assert cloud.dtype == expected.dtype
    assert cloud.tobytes() == expected.tobytes()  # the same records, to the bit


def test_scan_cloud_of_no_valid_beam_is_empty() -> None:
    cloud = scan_cloud(np.full(5, np.inf), -1.0, 0.5, 0.1, 10.0, np.eye(3))
    assert cloud.shape == (0,) and cloud.dtype == cloud_dtype(False)


def test_transforms_are_checked_unless_told_not_to(scan: np.ndarray) -> None:
    scaled = np.diag([2.0, 2.0, 1.0])
    for call in (project_scan, scan_cloud):
        with pytest.raises(ValueError, match='laser2global must have a rotation'):
            call(scan, -1.0, 0.01, 0.05, 15.0, scaled)
        with pytest.raises(ValueError, match='laser2global must have a rotation'):
            call(scan, -1.0, 0.01, 0.05, 15.0, np.broadcast_to(scaled, (scan.size, 3, 3)))
    # check=False: the caller vouches that the transform is rigid (a frame graph's lookup).
    rigid = pose_to_matrix(1.0, 2.0, 0.5)
    assert_array_equal(project_scan(scan, -1.0, 0.01, 0.05, 15.0, rigid, check=False)[0],
                       project_scan(scan, -1.0, 0.01, 0.05, 15.0, rigid)[0])
