"""Exact differential drive: the lab's action table, seams, step invariance."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
from numpy.testing import assert_allclose
import pytest

from planar_robot import kinematics as k
from planar_robot.se2 import wrap_angle
from planar_robot.testing.reference import lab_pose_at, lab_step

LAB_ACTIONS = np.array([
    [0.1, 0.5, 2.0], [0.5, 0.1, 2.0], [0.2, 0.2, 2.0], [1.0, 0.0, 4.0],
    [0.4, 0.4, 2.0], [0.2, -0.2, 2.0], [0.5, 0.5, 2.0],
])
LAB_START = np.array([0.0, 0.0, np.pi / 4])
L = 0.5


def test_lab_table_against_closed_form() -> None:
    boundary = k.simulate(LAB_START, LAB_ACTIONS, L).poses
    assert boundary.shape == (8, 3)
    pose = tuple(LAB_START)
    expected = [pose]
    for vl, vr, t in LAB_ACTIONS:
        pose = lab_step(*pose, vl, vr, t, L)
        expected.append(pose)
    assert_allclose(boundary, np.array(expected, dtype=float), rtol=0, atol=1e-9)


def test_pose_at_matches_the_lab_reference_at_any_time() -> None:
    """pose_at (the sinc form) against the R form chained action by action (testing.reference)."""
    times = np.linspace(-1.0, 18.0, 2001)
    got = k.pose_at(LAB_START, LAB_ACTIONS, L, times)
    want = lab_pose_at(LAB_START, LAB_ACTIONS, L, times)
    d = np.abs(got - want)
    d[:, 2] = np.abs(wrap_angle(got[:, 2] - want[:, 2]))
    assert d.max() < 1e-12
    assert_allclose(want[times <= 0.0], np.tile(LAB_START, ((times <= 0.0).sum(), 1)), atol=0)


def test_lab_table_hand_values() -> None:
    # Hand-derived checks of individual rows.
    b = k.simulate(LAB_START, LAB_ACTIONS, L).poses
    # Row 1: v = 0.3, w = 0.8 rad/s for 2 s: R = 0.375, dtheta = 1.6.
    R, dth = 0.375, 1.6
    th0 = np.pi / 4
    assert_allclose(b[1], [-R * np.sin(th0) + R * np.sin(th0 + dth),
                           R * np.cos(th0) - R * np.cos(th0 + dth), th0 + dth],
                    rtol=0, atol=1e-12)
    # Row 3: straight at 0.2 m/s for 2 s along theta = pi/4.
    assert_allclose(b[3, :2] - b[2, :2], 0.4 * np.array([np.cos(b[2, 2]), np.sin(b[2, 2])]),
                    rtol=0, atol=1e-12)
    # Row 6: spin in place (v = 0, w = -0.8) for 2 s: position unchanged.
    assert_allclose(b[6, :2], b[5, :2], rtol=0, atol=1e-12)
    assert b[6, 2] == pytest.approx(float(wrap_angle(b[5, 2] - 1.6)), abs=1e-12)
    # The final pose of the lab sequence.
    assert_allclose(b[-1], [0.30233557, 0.11617531, -2.53141653], rtol=0, atol=1e-8)


@pytest.mark.parametrize('dt', [0.05, 0.03, 0.7, 3.0, 10.0])
def test_simulate_dt_keeps_boundaries_and_remainders(dt: float) -> None:
    exact = k.simulate(LAB_START, LAB_ACTIONS, L)
    sampled = k.simulate(LAB_START, LAB_ACTIONS, L, dt=dt)
    assert np.all(np.diff(sampled.times) > 0)
    assert sampled.times[-1] == pytest.approx(16.0, abs=1e-12)
    idx = [int(np.argmin(np.abs(sampled.times - t))) for t in exact.times]
    assert_allclose(sampled.times[idx], exact.times, rtol=0, atol=1e-12)
    assert_allclose(sampled.poses[idx], exact.poses, rtol=0, atol=1e-9)
    # Every sample is the closed-form pose at its time.
    assert_allclose(sampled.poses[:, :2], k.pose_at(LAB_START, LAB_ACTIONS, L,
                                                    sampled.times)[:, :2], rtol=0, atol=1e-9)


def test_simulate_remainder_is_integrated() -> None:
    # 2 s at dt = 0.3: six steps and a 0.2 s remainder (round(t/dt) would give 7 steps).
    traj = k.simulate([0, 0, 0], [[1.0, 1.0, 2.0]], L, dt=0.3)
    assert_allclose(traj.times, [0, 0.3, 0.6, 0.9, 1.2, 1.5, 1.8, 2.0], rtol=0, atol=1e-12)
    assert_allclose(traj.poses[-1], [2.0, 0.0, 0.0], rtol=0, atol=1e-12)


@settings(max_examples=300)
@given(st.floats(-2, 2), st.floats(-2, 2), st.floats(0.01, 20), st.integers(2, 50),
       st.floats(-np.pi, np.pi))
def test_one_step_equals_k_steps(vl: float, vr: float, t: float, n: int, th: float) -> None:
    one = k.diffdrive([1.0, -2.0, th], vl, vr, t, L)
    pose = np.array([1.0, -2.0, th])
    for _ in range(n):
        pose = k.diffdrive(pose, vl, vr, t / n, L)
    assert_allclose(pose[:2], one[:2], rtol=0, atol=1e-9)
    assert np.cos(pose[2] - one[2]) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize('th', [0.0, 0.7, -2.5, np.pi])
def test_branches_agree_at_the_seam(th: float) -> None:
    # |w t / 2| just below and just above SERIES_BELOW: series and sin(u)/u branches.
    v, t = 1.0, 2.0
    for u in (k.SERIES_BELOW * (1 - 1e-9), k.SERIES_BELOW * (1 + 1e-9)):
        w = 2 * u / t
        vl, vr = k.body_to_wheels(v, w, L)
        got = k.diffdrive([0.0, 0.0, th], vl, vr, t, L)
        # Reference: the R form in extended precision.
        R = np.longdouble(v) / np.longdouble(w)
        thl = np.longdouble(th)
        wt = np.longdouble(w) * np.longdouble(t)
        ref = np.array([-R * np.sin(thl) + R * np.sin(thl + wt),
                        R * np.cos(thl) - R * np.cos(thl + wt)], dtype=np.float64)
        assert_allclose(got[:2], ref, rtol=0, atol=1e-12)
    # And the two sides of the seam are continuous.
    lo = k._sinc(np.array(k.SERIES_BELOW * (1 - 1e-12)))
    hi = k._sinc(np.array(k.SERIES_BELOW * (1 + 1e-12)))
    assert abs(float(lo - hi)) < 1e-15


def test_straight_branch_as_w_goes_to_zero() -> None:
    straight = k.diffdrive([1.0, 1.0, 0.3], 0.7, 0.7, 3.0, L)
    assert_allclose(straight, [1.0 + 2.1 * np.cos(0.3), 1.0 + 2.1 * np.sin(0.3), 0.3],
                    rtol=0, atol=1e-15)
    nearly = k.diffdrive([1.0, 1.0, 0.3], 0.7, 0.7 + 1e-12, 3.0, L)
    assert_allclose(nearly, straight, rtol=0, atol=1e-11)


def test_theta_wrapped_to_ros_range() -> None:
    out = k.diffdrive([0.0, 0.0, 3.0], -1.0, 1.0, 1.0, L)  # turns +4 rad
    assert -np.pi < out[2] <= np.pi
    assert out[2] == pytest.approx(7.0 - 2 * np.pi, abs=1e-12)


def test_vectorized_over_batches() -> None:
    rng = np.random.default_rng(7)
    p = np.column_stack([rng.uniform(-1, 1, (100, 2)), rng.uniform(-3, 3, 100)])
    vl, vr, t = rng.uniform(-1, 1, 100), rng.uniform(-1, 1, 100), rng.uniform(0, 5, 100)
    batch = k.diffdrive(p, vl, vr, t, L)
    single = np.array([k.diffdrive(p[i], vl[i], vr[i], t[i], L) for i in range(100)])
    assert_allclose(batch, single, rtol=0, atol=1e-15)


def test_wheel_speed_conversions() -> None:
    assert_allclose(k.wheel_linear_speed([2.0, -4.0], 0.05), [0.1, -0.2], rtol=0, atol=1e-15)
    v, w = k.wheels_to_body(0.1, 0.5, L)
    assert (float(v), float(w)) == pytest.approx((0.3, 0.8), abs=1e-15)
    vl, vr = k.body_to_wheels(v, w, L)
    assert (float(vl), float(vr)) == pytest.approx((0.1, 0.5), abs=1e-15)


def test_pose_at_before_between_after() -> None:
    b = k.simulate(LAB_START, LAB_ACTIONS, L).poses
    got = k.pose_at(LAB_START, LAB_ACTIONS, L, [-1.0, 0.0, 2.0, 16.0, 99.0])
    assert_allclose(got, [LAB_START, LAB_START, b[1], b[-1], b[-1]], rtol=0, atol=1e-12)
    mid = k.pose_at(LAB_START, LAB_ACTIONS, L, 3.0)
    assert_allclose(mid, k.diffdrive(b[1], 0.5, 0.1, 1.0, L), rtol=0, atol=1e-12)


@pytest.mark.parametrize(('call', 'match'), [
    (lambda: k.diffdrive([0, 0, 0], 1, 1, 1, 0.0), 'wheel_separation'),
    (lambda: k.diffdrive([0, 0, 0], 1, 1, 1, -0.5), 'wheel_separation'),
    (lambda: k.wheel_linear_speed(1.0, 0.0), 'wheel_radius'),
    (lambda: k.simulate([0, 0, 0], [[1, 1, -1]], L), 'row 0'),
    (lambda: k.simulate([0, 0, 0], [[1, 1, 1], [np.nan, 1, 1]], L), 'row 1'),
    (lambda: k.simulate([0, 0, 0], [[1, 1]], L), 'rows'),
    (lambda: k.simulate([0, 0, 0], [[1, 1, 1]], L, dt=0.0), 'dt'),
    (lambda: k.simulate([0, 0], [[1, 1, 1]], L), 'pose'),
])
def test_errors_name_the_problem(call, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call()
