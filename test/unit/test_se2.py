"""SE(2) core: closed forms, the lab's sensing geometry, properties."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
from numpy.testing import assert_allclose
import pytest

from planar_robot import kinematics, se2

coord = st.floats(-100.0, 100.0, allow_nan=False)
angle = st.floats(-10.0, 10.0, allow_nan=False)
poses = st.tuples(coord, coord, angle)


# The SE(2) exponential and the relative pose in closed form: the references of the tests
# (the package itself interpolates with ``se2.interpolate``'s closed form).
def relative_pose(pose_a: object, pose_b: object) -> np.ndarray:
    """Pose b in frame a (``T_a^-1 T_b``), closed form; both given in a common frame."""
    a = se2.check_pose(pose_a, 'pose_a')
    b = se2.check_pose(pose_b, 'pose_b')
    dx = b[..., 0] - a[..., 0]
    dy = b[..., 1] - a[..., 1]
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack([c * dx + s * dy, -s * dx + c * dy, se2.wrap_angle(b[..., 2] - a[..., 2])],
                    axis=-1)


def exp(twist: object) -> np.ndarray:
    """Pose ``(..., 3)`` reached from the origin in unit time at body twist ``[vx, vy, w]``."""
    xi = np.asarray(twist, dtype=np.float64)
    h = 0.5 * xi[..., 2]
    k = se2.sinc(h)
    c, s = np.cos(h), np.sin(h)
    return np.stack([k * (c * xi[..., 0] - s * xi[..., 1]),
                     k * (s * xi[..., 0] + c * xi[..., 1]), xi[..., 2]], axis=-1)


def log(pose: object) -> np.ndarray:
    """Body twist ``[vx, vy, w]`` ``(..., 3)`` that reaches ``pose`` in unit time (``exp``^-1)."""
    p = np.asarray(pose, dtype=np.float64)
    w = se2.wrap_angle(p[..., 2])
    h = 0.5 * w
    k = se2.sinc(h)
    c, s = np.cos(h), np.sin(h)
    return np.stack([(c * p[..., 0] + s * p[..., 1]) / k,
                     (-s * p[..., 0] + c * p[..., 1]) / k, w], axis=-1)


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
    rel = relative_pose(a, b)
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
    rel = relative_pose([x1, y1, th1], [x2, y2, th2])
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


def test_wrap_angle_keeps_angles_in_range_to_the_bit() -> None:
    a = np.random.default_rng(4).uniform(-np.pi, np.pi, 1000)
    assert np.array_equal(se2.wrap_angle(a), a)


# check_transform and the functions that call it.

def test_check_transform_accepts_rigid_transforms() -> None:
    T = se2.pose_to_matrix([1.0, -2.0], [3.0, 0.5], [0.3, -2.9])
    assert_allclose(se2.check_transform(T), T, rtol=0, atol=0)
    assert se2.check_transform(T[0].tolist()).shape == (3, 3)


@pytest.mark.parametrize(('bad', 'message'), [
    (np.eye(2), r'shape \(\.\.\., 3, 3\)\), got shape \(2, 2\)'),
    (np.zeros(9), r'got shape \(9,\)'),
    (np.array([[1, 0, np.nan], [0, 1, 0], [0, 0, 1]]), 'finite'),
    (np.array([[1, 0, 0], [0, 1, 0], [0, 1, 1]]), r'bottom row .*got \[0.0, 1.0, 1.0\]'),
    (np.diag([2.0, 2.0, 1.0]), 'orthonormal'),
    (np.diag([1.0, -1.0, 1.0]), 'determinant .*off by 2 '),  # a reflection: det -1
    (np.array([[1, 1e-3, 0], [0, 1, 0], [0, 0, 1]]), r'off by 0\.001'),
])
def test_check_transform_rejects(bad: np.ndarray, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        se2.check_transform(bad)
    if bad.shape == (3, 3):  # one transform is checked on floats, a batch with numpy
        with pytest.raises(ValueError, match=message):
            se2.check_transform(np.stack([np.eye(3), bad, np.eye(3)]))


def test_check_transform_names_the_bad_one_of_a_batch() -> None:
    T = se2.pose_to_matrix(np.zeros(4), 0.0, 0.0)
    T[2, 2, 0] = 0.5
    with pytest.raises(ValueError, match=r'transform 2 of 4'):
        se2.check_transform(T)


def test_check_transform_not_strict_warns_for_a_non_rotation() -> None:
    scaled = np.diag([1.01, 1.01, 1.0])
    with pytest.warns(UserWarning, match='orthonormal'):
        assert_allclose(se2.check_transform(scaled, strict=False), scaled, rtol=0, atol=0)
    with pytest.raises(ValueError, match='bottom row'):  # not a matter of tolerance
        se2.check_transform(np.zeros((3, 3)), strict=False)


def test_rotation_tolerance_bound() -> None:
    # Just inside and just outside ORTHONORMAL_TOLERANCE (the Gram matrix is off by ~2 eps).
    for eps, ok in ((0.4 * se2.ORTHONORMAL_TOLERANCE, True),
                    (0.6 * se2.ORTHONORMAL_TOLERANCE, False)):
        T = np.diag([1.0 + eps, 1.0 + eps, 1.0])
        if ok:
            se2.check_transform(T)
        else:
            with pytest.raises(ValueError, match='orthonormal'):
                se2.check_transform(T)


@pytest.mark.parametrize('call', [
    lambda T: se2.invert(T), lambda T: se2.matrix_to_pose(T),
    lambda T: se2.transform_points(T, np.zeros((1, 2)))])
def test_checked_callers_refuse_a_non_rigid_transform(call: object) -> None:
    with pytest.raises(ValueError, match='orthonormal'):
        call(np.diag([2.0, 2.0, 1.0]))  # type: ignore[operator]


def test_check_false_skips_the_check() -> None:
    # Internal callers pass check=False: the closed forms then apply as they are.
    S = np.array([[2.0, 0.0, 1.0], [0.0, 2.0, 0.0], [0.0, 0.0, 1.0]])
    assert_allclose(se2.invert(S, check=False), [[2, 0, -2], [0, 2, 0], [0, 0, 1]], atol=0)
    assert_allclose(se2.matrix_to_pose(S, check=False), [1.0, 0.0, 0.0], atol=0)
    assert_allclose(se2.transform_points(S, [[1.0, 1.0]], check=False), [[3.0, 2.0]], atol=0)


def test_transform_points_per_point_batch_must_match() -> None:
    with pytest.raises(ValueError, match=r'\(3, 3, 3\)'):
        se2.transform_points(np.broadcast_to(np.eye(3), (2, 3, 3)), np.zeros((3, 2)))


# The SE(2) exponential in pose form, and interpolation along it.

def test_sinc_branches_agree_at_the_seam() -> None:
    assert se2.sinc(0.0) == 1.0
    lo = se2.sinc(se2.SERIES_BELOW * (1 - 1e-12))
    hi = se2.sinc(se2.SERIES_BELOW * (1 + 1e-12))
    assert abs(float(lo - hi)) < 1e-15
    u = np.array([1e-4, 0.3, -2.0, np.pi])
    assert_allclose(se2.sinc(u), np.sin(u) / u, rtol=1e-15, atol=0)


@pytest.mark.parametrize(('v_left', 'v_right', 't'), [
    (0.6, 1.4, 0.5), (1.4, 0.6, 2.0), (-1.0, 1.0, 0.7), (0.7, 0.7, 3.0), (-0.3, -0.9, 1.1)])
def test_exp_is_the_diffdrive_arc(v_left: float, v_right: float, t: float) -> None:
    # kinematics.diffdrive (ICC arc) from the origin for t seconds is exp([v t, 0, w t]).
    L = 0.4
    v, w = (v_right + v_left) / 2, (v_right - v_left) / L
    expected = kinematics.diffdrive([0.0, 0.0, 0.0], v_left, v_right, t, L)
    got = exp([v * t, 0.0, w * t])
    assert_allclose(got[:2], expected[:2], rtol=0, atol=1e-12)
    assert np.cos(got[2] - expected[2]) == pytest.approx(1.0, abs=1e-15)


twists = st.tuples(coord, coord, st.floats(-np.pi + 1e-6, np.pi, allow_nan=False))


@given(twists)
def test_log_inverts_exp(twist: tuple[float, float, float]) -> None:
    assert_allclose(log(exp(twist)), twist, rtol=0, atol=1e-9)


@given(poses)
def test_exp_inverts_log(pose: tuple[float, float, float]) -> None:
    back = exp(log(pose))
    assert_allclose(se2.pose_to_matrix(*back), se2.pose_to_matrix(*pose), rtol=0, atol=1e-9)


def test_exp_log_batches() -> None:
    xi = np.random.default_rng(5).uniform(-3, 3, (4, 7, 3))
    assert exp(xi).shape == (4, 7, 3)
    assert_allclose(log(exp(xi)), xi, rtol=0, atol=1e-12)


@settings(max_examples=200)
@given(poses, poses, st.floats(0.0, 1.0), st.sampled_from(['arc', 'linear']))
def test_along_one_is_interpolate(a: tuple, b: tuple, f: float, rule: str) -> None:
    # The scalar twin (the frame graph's one-stamp path) against the array formula.
    got = se2.along_one(se2.segment_one(tuple(map(float, a)), tuple(map(float, b))), f, rule)
    assert_allclose(got, se2.interpolate(a, b, f, rule), rtol=1e-15, atol=1e-13)


@given(poses, poses)
def test_rigid_composes_and_inverts_as_the_matrices(a: tuple, b: tuple) -> None:
    def matrix(r: se2.Rigid) -> np.ndarray:
        (q, t) = r
        return np.array([[q.real, -q.imag, t.real], [q.imag, q.real, t.imag], [0, 0, 1]])

    A, B = se2.rigid(*map(float, a)), se2.rigid(*map(float, b))
    assert_allclose(matrix(A), se2.pose_to_matrix(*a), rtol=0, atol=1e-15)
    assert_allclose(matrix(se2.compose_rigid(A, B)),
                    se2.pose_to_matrix(*a) @ se2.pose_to_matrix(*b), rtol=0, atol=1e-9)
    assert_allclose(matrix(se2.invert_rigid(A)), se2.invert(se2.pose_to_matrix(*a)),
                    rtol=0, atol=1e-9)


@given(poses, poses, st.sampled_from(['arc', 'linear']))
def test_interpolate_ends(a: tuple, b: tuple, rule: str) -> None:
    assert_allclose(se2.interpolate(a, b, 0.0, rule), a, rtol=0, atol=0)
    end = se2.interpolate(a, b, 1.0, rule)
    assert_allclose(se2.pose_to_matrix(*end), se2.pose_to_matrix(*b), rtol=0, atol=1e-9)


@given(poses, poses, st.floats(0.0, 1.0))
def test_arc_interpolation_follows_one_twist(a: tuple, b: tuple, f: float) -> None:
    # The definition: a @ exp(f log(a^-1 b)), by matrices.
    Ta = se2.pose_to_matrix(*a)
    twist = log(relative_pose(a, b))
    expected = Ta @ se2.pose_to_matrix(*exp(f * twist))
    got = se2.interpolate(a, b, f, 'arc')
    assert_allclose(se2.pose_to_matrix(*got), expected, rtol=0, atol=1e-9)


def test_interpolate_rule_is_checked() -> None:
    with pytest.raises(ValueError, match='rule must be one of'):
        se2.interpolate([0, 0, 0], [1, 0, 0], 0.5, 'cubic')
    with pytest.raises(ValueError, match='rule must be one of'):
        se2.along_one(se2.segment_one((0.0, 0.0, 0.0), (1.0, 0.0, 0.0)), 0.5, 'cubic')
