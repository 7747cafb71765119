"""SE(2) core: closed forms, the lab's sensing geometry, properties."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
from numpy.testing import assert_allclose
import pytest

from planar_robot import se2

coord = st.floats(-100.0, 100.0, allow_nan=False)
angle = st.floats(-10.0, 10.0, allow_nan=False)
poses = st.tuples(coord, coord, angle)


def test_pose_to_matrix_is_the_lab_matrix() -> None:
    x, y, th = 5.0, -7.0, -np.pi / 4
    expected = np.array([[np.cos(th), -np.sin(th), x],
                         [np.sin(th), np.cos(th), y],
                         [0.0, 0.0, 1.0]])
    assert_allclose(se2.pose_to_matrix(x, y, th), expected, rtol=0, atol=1e-15)


def test_invert_closed_form_bottom_row_is_0_0_1() -> None:
    # The lab text prints the bottom row of T^-1 as [0 1 1]; it is [0 0 1].
    x1, y1, th1 = 5.0, -7.0, -np.pi / 4
    c, s = np.cos(th1), np.sin(th1)
    expected = np.array([[c, s, -x1 * c - y1 * s],
                         [-s, c, x1 * s - y1 * c],
                         [0.0, 0.0, 1.0]])
    assert_allclose(se2.invert(se2.pose_to_matrix(x1, y1, th1)), expected, rtol=0, atol=1e-14)


def test_lab_laser_pose_in_global_frame() -> None:
    # Robot at (5, -7, -pi/4), laser mounted at (0.2, 0, pi) in the robot frame.
    base2odom = se2.pose_to_matrix(5.0, -7.0, -np.pi / 4)
    laser2base = se2.pose_to_matrix(0.2, 0.0, np.pi)
    laser2odom = se2.compose(base2odom, laser2base)
    expected = [5.0 + 0.2 * np.cos(-np.pi / 4), -7.0 + 0.2 * np.sin(-np.pi / 4), 3 * np.pi / 4]
    assert_allclose(se2.matrix_to_pose(laser2odom), expected, rtol=0, atol=1e-12)


def test_lab_scan_geometry_beam_ends() -> None:
    # A beam at alpha in the laser frame, range r, lands at robot + R(th)(mount + R(pi) p).
    base2odom = se2.pose_to_matrix(5.0, -7.0, -np.pi / 4)
    laser2odom = base2odom @ se2.pose_to_matrix(0.2, 0.0, np.pi)
    alpha = np.linspace(-np.pi / 2, np.pi / 2, 361)
    r = np.linspace(0.5, 10.0, 361)
    p_laser = np.stack([r * np.cos(alpha), r * np.sin(alpha)], axis=1)
    got = se2.transform_points(laser2odom, p_laser)
    # Closed form: the beam direction in the world is th_robot + pi + alpha.
    th = -np.pi / 4
    origin = np.array([5.0 + 0.2 * np.cos(th), -7.0 + 0.2 * np.sin(th)])
    expected = origin + np.stack([r * np.cos(th + np.pi + alpha),
                                  r * np.sin(th + np.pi + alpha)], axis=1)
    assert_allclose(got, expected, rtol=0, atol=1e-12)
    # The beam straight ahead of the laser (alpha = 0) points behind the robot.
    heading = np.array([np.cos(th), np.sin(th)])
    assert np.dot(got[180] - np.array([5.0, -7.0]), heading) < 0


def test_transform_points_matches_homogeneous_product() -> None:
    rng = np.random.default_rng(1)
    T = se2.pose_to_matrix(*rng.uniform(-3, 3, 3))
    pts = rng.uniform(-5, 5, (50, 2))
    homogeneous = np.hstack([pts, np.ones((50, 1))]) @ T.T
    assert_allclose(se2.transform_points(T, pts), homogeneous[:, :2], rtol=0, atol=1e-12)


def test_transform_points_per_point_batch() -> None:
    rng = np.random.default_rng(2)
    pose = rng.uniform(-3, 3, (20, 3))
    Ts = se2.pose_to_matrix(pose[:, 0], pose[:, 1], pose[:, 2])
    pts = rng.uniform(-5, 5, (20, 2))
    one_by_one = np.array([se2.transform_points(T, p[None, :])[0] for T, p in zip(Ts, pts)])
    assert_allclose(se2.transform_points(Ts, pts), one_by_one, rtol=0, atol=1e-12)


def test_transform_points_rejects_wrong_shape() -> None:
    with pytest.raises(ValueError, match=r'\(N, 2\)'):
        se2.transform_points(np.eye(3), np.zeros(3))


@pytest.mark.parametrize(('angle', 'expected'), [
    (0.0, 0.0), (np.pi, np.pi), (-np.pi, np.pi), (3 * np.pi, np.pi), (-3 * np.pi, np.pi),
    (2 * np.pi, 0.0), (np.pi + 0.1, -np.pi + 0.1), (-np.pi - 0.1, np.pi - 0.1), (-1e-20, -1e-20),
])
def test_wrap_angle(angle: float, expected: float) -> None:
    assert se2.wrap_angle(angle) == pytest.approx(expected, abs=1e-12)


@given(st.floats(-1e6, 1e6, allow_nan=False))
def test_wrap_angle_range_and_equivalence(a: float) -> None:
    w = float(se2.wrap_angle(a))
    assert -np.pi < w <= np.pi
    assert np.cos(w) == pytest.approx(np.cos(a), abs=1e-9)
    assert np.sin(w) == pytest.approx(np.sin(a), abs=1e-9)


@given(poses)
def test_matrix_times_inverse_is_identity(pose: tuple[float, float, float]) -> None:
    T = se2.pose_to_matrix(*pose)
    assert_allclose(T @ se2.invert(T), np.eye(3), rtol=0, atol=1e-9)
    assert_allclose(se2.invert(T) @ T, np.eye(3), rtol=0, atol=1e-9)
    assert_allclose(se2.invert(T), np.linalg.inv(T), rtol=0, atol=1e-9)


@given(poses, poses, poses)
def test_compose_is_associative(a: tuple, b: tuple, c: tuple) -> None:
    A, B, C = (se2.pose_to_matrix(*p) for p in (a, b, c))
    assert_allclose(se2.compose(se2.compose(A, B), C), se2.compose(A, se2.compose(B, C)),
                    rtol=0, atol=1e-9)


@settings(max_examples=200)
@given(poses, poses)
def test_relative_pose_closed_form_and_round_trip(a: tuple, b: tuple) -> None:
    rel = se2.relative_pose(a, b)
    # Against the matrix product T_a^-1 T_b (the lab's T12, corrected).
    Ta, Tb = se2.pose_to_matrix(*a), se2.pose_to_matrix(*b)
    expected = se2.matrix_to_pose(se2.invert(Ta) @ Tb)
    assert_allclose(rel[:2], expected[:2], rtol=0, atol=1e-9)
    assert np.cos(rel[2] - expected[2]) == pytest.approx(1.0, abs=1e-12)
    # Round trip: T_a @ T_rel = T_b.
    assert_allclose(Ta @ se2.pose_to_matrix(*rel), Tb, rtol=0, atol=1e-9)


def test_relative_pose_lab_errata_entries() -> None:
    x1, y1, th1 = 1.0, 2.0, 0.3
    x2, y2, th2 = -0.5, 4.0, 1.9
    rel = se2.relative_pose([x1, y1, th1], [x2, y2, th2])
    expected = [np.cos(th1) * (x2 - x1) + np.sin(th1) * (y2 - y1),
                -np.sin(th1) * (x2 - x1) + np.cos(th1) * (y2 - y1), th2 - th1]
    assert_allclose(rel, expected, rtol=0, atol=1e-12)


@given(poses)
def test_matrix_pose_round_trip(pose: tuple[float, float, float]) -> None:
    back = se2.matrix_to_pose(se2.pose_to_matrix(*pose))
    assert_allclose(back[:2], pose[:2], rtol=0, atol=1e-12)
    assert back[2] == pytest.approx(float(se2.wrap_angle(pose[2])), abs=1e-9)


@given(angle)
def test_quaternion_round_trip(yaw: float) -> None:
    q = se2.yaw_to_quaternion(yaw)
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-12)
    assert np.cos(se2.quaternion_to_yaw(q) - yaw) == pytest.approx(1.0, abs=1e-12)


def test_quaternion_known_values() -> None:
    assert_allclose(se2.yaw_to_quaternion(np.pi / 2), [0, 0, np.sqrt(0.5), np.sqrt(0.5)],
                    rtol=0, atol=1e-15)
    assert se2.quaternion_to_yaw([0.0, 0.0, 1.0, 0.0]) == pytest.approx(np.pi, abs=1e-12)


def test_batches_broadcast() -> None:
    xs = np.arange(4.0)
    T = se2.pose_to_matrix(xs, 0.0, 0.5)
    assert T.shape == (4, 3, 3)
    assert_allclose(se2.matrix_to_pose(T)[:, 0], xs, rtol=0, atol=1e-15)
    assert se2.invert(T).shape == (4, 3, 3)


@pytest.mark.parametrize('bad', [[1.0, 2.0], [np.nan, 0.0, 0.0], [0.0, np.inf, 0.0]])
def test_check_pose_rejects(bad: list[float]) -> None:
    with pytest.raises(ValueError, match='pose'):
        se2.check_pose(bad)
