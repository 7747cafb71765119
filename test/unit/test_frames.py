"""The frame graph: chains both ways, interpolation, history, errors."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st
import numpy as np
from numpy.testing import assert_allclose
import pytest

from planar_robot import kinematics
from planar_robot.frames import (
    ConnectivityError,
    ExtrapolationError,
    FrameGraph,
    FrameLoopError,
    UnknownFrameError,
)
from planar_robot.se2 import SERIES_BELOW, invert, matrix_to_pose, pose_to_matrix, wrap_angle

S = 1_000_000_000
MOUNT = [0.2, 0.0, np.pi]


RULES = ['arc', 'linear']
SEPARATION = 0.4
"""m, wheel separation of the arcs below."""


def lab_graph(interpolation: str = 'arc') -> FrameGraph:
    g = FrameGraph(interpolation=interpolation)
    g.set_transform('odom', 'base_link', 0, [5.0, -7.0, -np.pi / 4])
    g.set_transform('odom', 'base_link', 2 * S, [7.0, -5.0, np.pi / 4])
    g.set_transform('base_link', 'laser', 0, MOUNT, static=True)
    return g


def test_chain_both_directions() -> None:
    g = lab_graph()
    laser2odom = g.lookup('odom', 'laser', 0)
    expected = pose_to_matrix(5.0, -7.0, -np.pi / 4) @ pose_to_matrix(*MOUNT)
    assert_allclose(laser2odom, expected, rtol=0, atol=1e-12)
    assert_allclose(g.lookup('laser', 'odom', 0), invert(expected), rtol=0, atol=1e-12)
    assert_allclose(g.lookup('laser', 'laser', 0), np.eye(3), rtol=0, atol=0)
    assert_allclose(g.lookup('base_link', 'laser', 123), pose_to_matrix(*MOUNT),
                    rtol=0, atol=1e-15)


def test_sibling_frames_through_common_parent() -> None:
    g = lab_graph()
    g.set_transform('base_link', 'bumper', 0, [-0.3, 0.1, 0.5], static=True)
    bumper2laser = g.lookup('laser', 'bumper', S)
    expected = invert(pose_to_matrix(*MOUNT)) @ pose_to_matrix(-0.3, 0.1, 0.5)
    assert_allclose(bumper2laser, expected, rtol=0, atol=1e-12)


def test_interpolation_linear_xy_shortest_yaw() -> None:
    g = lab_graph('linear')
    mid = matrix_to_pose(g.lookup('odom', 'base_link', S))
    assert_allclose(mid, [6.0, -6.0, 0.0], rtol=0, atol=1e-12)
    quarter = matrix_to_pose(g.lookup('odom', 'base_link', S // 2))
    assert_allclose(quarter, [5.5, -6.5, -np.pi / 8], rtol=0, atol=1e-12)


@pytest.mark.parametrize('rule', RULES)
def test_yaw_interpolates_across_pi(rule: str) -> None:
    g = FrameGraph(interpolation=rule)
    g.set_transform('odom', 'base_link', 0, [0, 0, np.pi - 0.1])
    g.set_transform('odom', 'base_link', S, [0, 0, -np.pi + 0.1])
    yaw = matrix_to_pose(g.lookup('odom', 'base_link', S // 2))[2]
    assert abs(yaw) == pytest.approx(np.pi, abs=1e-12)  # through pi, not through 0


@given(st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-3, 3)),
                min_size=2, max_size=20), st.sampled_from(RULES))
def test_interpolation_exact_at_samples(samples: list, rule: str) -> None:
    g = FrameGraph(history_ns=100 * S, interpolation=rule)
    for i, p in enumerate(samples):
        g.set_transform('odom', 'base_link', i * S, p)
    stamps = np.arange(len(samples)) * S
    expected = pose_to_matrix(*np.array(samples).T)
    assert_allclose(g.lookup('odom', 'base_link', stamps), expected, rtol=0, atol=1e-12)
    for stamp, T in zip(stamps, expected):
        assert_allclose(g.lookup('odom', 'base_link', int(stamp)), T, rtol=0, atol=1e-15)


@pytest.mark.parametrize('rule', RULES)
def test_vectorized_lookup_matches_scalar(rule: str) -> None:
    # The one-stamp path (Python floats) and the array path (numpy) are two codings of
    # one formula: they agree to rounding, over several samples of a turning robot.
    g = FrameGraph(interpolation=rule)
    g.set_transform('base_link', 'laser', 0, MOUNT, static=True)
    g.set_transform('laser', 'lens', 0, [0.01, 0.02, 0.3], static=True)
    for k, pose in enumerate(kinematics.simulate([5.0, -7.0, 2.9], [[0.4, 1.0, 0.5]],
                                                 SEPARATION, dt=0.1).poses):
        g.set_transform('odom', 'base_link', k * S // 10, pose)
    stamps = np.linspace(0, S // 2, 37).astype(np.int64)
    batch = g.lookup('odom', 'lens', stamps)
    assert batch.shape == (37, 3, 3)
    for s, T in zip(stamps, batch):
        assert_allclose(T, g.lookup('odom', 'lens', int(s)), rtol=0, atol=1e-14)
    back = g.lookup('lens', 'odom', stamps)
    for s, T in zip(stamps, back):
        assert_allclose(T, g.lookup('lens', 'odom', int(s)), rtol=0, atol=1e-13)


def test_extrapolation_refused_beyond_tolerance() -> None:
    g = lab_graph()
    with pytest.raises(ExtrapolationError, match='after the last') as info:
        g.lookup('odom', 'laser', 2 * S + 1)
    assert (info.value.parent, info.value.child, info.value.before) == (
        'odom', 'base_link', False)
    with pytest.raises(ExtrapolationError, match='before the first') as info:
        g.lookup('odom', 'laser', -1)
    assert info.value.before
    with pytest.raises(ExtrapolationError, match='before the first') as info:
        g.lookup('odom', 'laser', np.array([-1, 2 * S + 1]))  # past both ends
    assert info.value.before
    tolerant = FrameGraph(tolerance_ns=1000)
    tolerant.set_transform('odom', 'base_link', 0, [1.0, 2.0, 0.0])
    assert_allclose(matrix_to_pose(tolerant.lookup('odom', 'base_link', 1000)), [1, 2, 0],
                    rtol=0, atol=1e-15)
    with pytest.raises(ExtrapolationError, match='after the last') as info:
        tolerant.lookup('odom', 'base_link', 1001)
    assert not info.value.before
    with pytest.raises(ExtrapolationError, match='before the first') as info:
        tolerant.lookup('odom', 'base_link', -1001)
    assert info.value.before
    # Within the tolerance before the first sample, past it after the last: "before" still
    # says the history starts later than the earliest stamp asked.
    later = FrameGraph(tolerance_ns=1000)
    later.set_transform('odom', 'base_link', 10, [1.0, 2.0, 0.0])
    with pytest.raises(ExtrapolationError, match='after the last') as info:
        later.lookup('odom', 'base_link', np.array([5, 2000]))
    assert info.value.before


def test_unknown_and_disconnected_frames() -> None:
    g = lab_graph()
    with pytest.raises(UnknownFrameError, match="'map'"):
        g.lookup('map', 'laser', 0)
    g.set_transform('world', 'other', 0, [0, 0, 0], static=True)
    with pytest.raises(ConnectivityError, match="'other' and 'odom' are not connected"):
        g.lookup('odom', 'other', 0)
    with pytest.raises(ConnectivityError):
        g.lookup('odom', 'other', np.array([0, 1]))


def test_loops_are_refused() -> None:
    g = lab_graph()
    with pytest.raises(FrameLoopError):
        g.set_transform('laser', 'odom', 0, [0, 0, 0])
    with pytest.raises(FrameLoopError):
        g.set_transform('odom', 'odom', 0, [0, 0, 0])
    # The graph is unchanged by a refused link.
    assert g.parent_of('odom') is None


def test_history_is_bounded_and_time_reset_restarts() -> None:
    g = FrameGraph(history_ns=5 * S)
    for i in range(20):
        assert not g.set_transform('odom', 'base_link', i * S, [i, 0, 0])
    assert g.time_range('base_link') == (14 * S, 19 * S)
    # Out of order within the window: inserted in place.
    g.set_transform('odom', 'base_link', int(16.5 * S), [100, 0, 0])
    assert matrix_to_pose(g.lookup('odom', 'base_link', int(16.5 * S)))[0] == 100
    # Time jumps back (a bag looped): history restarts from the new sample.
    assert g.set_transform('odom', 'base_link', 0, [-1, 0, 0])
    assert g.time_range('base_link') == (0, 0)


def test_invalid_samples_rejected() -> None:
    g = FrameGraph()
    with pytest.raises(ValueError, match='finite'):
        g.set_transform('odom', 'base_link', 0, [np.nan, 0, 0])
    with pytest.raises(ValueError, match='non-empty'):
        g.set_transform('', 'base_link', 0, [0, 0, 0])
    assert g.frames == set()


def test_interpolation_rule_is_checked() -> None:
    with pytest.raises(ValueError, match="interpolation must be one of .*'spline'"):
        FrameGraph(interpolation='spline')


def test_a_changed_static_link_is_used_at_once() -> None:
    # Static chains are composed once per (target, source): a new value must replace them.
    g = lab_graph()
    assert_allclose(g.lookup('base_link', 'laser', 0), pose_to_matrix(*MOUNT), rtol=0,
                    atol=1e-15)
    g.set_transform('base_link', 'laser', 0, [0.3, 0.1, 0.5], static=True)
    assert_allclose(g.lookup('base_link', 'laser', 0), pose_to_matrix(0.3, 0.1, 0.5),
                    rtol=0, atol=1e-15)
    assert_allclose(g.lookup('odom', 'laser', np.array([0, S])),
                    pose_to_matrix(*matrix_to_pose(g.lookup('odom', 'base_link', [0, S])).T)
                    @ pose_to_matrix(0.3, 0.1, 0.5), rtol=0, atol=1e-12)
    # Re-parented: the laser now hangs from odom directly.
    g.set_transform('odom', 'laser', 0, [1.0, 2.0, 0.0], static=True)
    assert_allclose(g.lookup('odom', 'laser', S), pose_to_matrix(1.0, 2.0, 0.0), rtol=0,
                    atol=1e-15)


def test_empty_or_2d_stamp_arrays_are_refused() -> None:
    g = lab_graph()
    with pytest.raises(ValueError, match='non-empty'):
        g.lookup('odom', 'laser', np.array([], dtype=np.int64))
    with pytest.raises(ValueError, match=r'\(2, 2\)'):
        g.lookup('odom', 'laser', np.zeros((2, 2), dtype=np.int64))


# Arcs: (v_left, v_right) m/s over one 20 ms interval, then a check of interior stamps.
ARCS = [(0.6, 1.4), (1.4, 0.6), (-0.8, 0.2), (-1.0, 1.0), (-0.5, -0.9), (1.0, 1.0), (0.0, 0.0),
        (3.0, -3.0)]


def arc_graph(pose0: list[float], v_left: float, v_right: float, dt_ns: int,
              rule: str, t0: int = 1_700_000_000 * S) -> FrameGraph:
    g = FrameGraph(interpolation=rule)
    g.set_transform('odom', 'base_link', t0, pose0)
    g.set_transform('odom', 'base_link', t0 + dt_ns,
                    kinematics.diffdrive(pose0, v_left, v_right, dt_ns / S, SEPARATION))
    return g


@pytest.mark.parametrize(('v_left', 'v_right'), ARCS)
@pytest.mark.parametrize('theta', [0.0, 2.0, np.pi, -3.0])
def test_arc_rule_is_exact_on_diffdrive_arcs(v_left: float, v_right: float,
                                             theta: float) -> None:
    # Reference: kinematics.diffdrive (the ICC arc in closed form), independent of se2's
    # exp/log; both one-stamp and array lookups, at interior stamps.
    t0, dt = 1_700_000_000 * S, 20_000_000
    pose0 = [3.0, -4.0, theta]
    g = arc_graph(pose0, v_left, v_right, dt, 'arc', t0)
    offsets = np.array([1, 1_234_567, dt // 4, dt // 2, 3 * dt // 4, dt - 1])
    expected = kinematics.diffdrive(pose0, v_left, v_right, offsets / S, SEPARATION)
    batch = g.lookup('odom', 'base_link', t0 + offsets)
    for off, pose, T in zip(offsets, expected, batch):
        for got in (T, g.lookup('odom', 'base_link', t0 + int(off))):
            got_pose = matrix_to_pose(got)
            assert_allclose(got_pose[:2], pose[:2], rtol=0, atol=1e-9)
            assert abs(float(wrap_angle(got_pose[2] - pose[2]))) < 1e-9


@pytest.mark.parametrize(('v', 'w', 'dt'), [(1.0, 1.6, 0.02), (0.5, -3.0, 0.1), (2.0, 0.7, 0.2)])
def test_linear_rule_is_off_the_arc_by_the_sagitta(v: float, w: float, dt: float) -> None:
    # At mid-interval the chord's midpoint is the sagitta R (1 - cos(w dt / 2)) from the
    # arc, ~ v w dt^2 / 8 (8e-5 m at 1 m/s, 1.6 rad/s, 20 ms); the arc rule is on it.
    v_left, v_right = kinematics.body_to_wheels(v, w, SEPARATION)
    t0, dt_ns = 10 * S, round(dt * S)
    pose0 = [1.0, 2.0, 0.4]
    truth = kinematics.diffdrive(pose0, v_left, v_right, dt / 2, SEPARATION)
    errors = {}
    for rule in RULES:
        g = arc_graph(pose0, float(v_left), float(v_right), dt_ns, rule, t0)
        mid = matrix_to_pose(g.lookup('odom', 'base_link', t0 + dt_ns // 2))
        errors[rule] = float(np.hypot(*(mid[:2] - truth[:2])))
    sagitta = abs(v / w) * (1.0 - np.cos(w * dt / 2))
    assert errors['linear'] == pytest.approx(sagitta, rel=1e-6)
    assert errors['linear'] == pytest.approx(abs(v * w) * dt**2 / 8, rel=(w * dt) ** 2 / 40)
    assert errors['arc'] < 1e-12


@pytest.mark.parametrize('theta', [0.0, 1.0, np.pi])
def test_straight_motion_both_rules_agree(theta: float) -> None:
    t0, dt = 5 * S, 40_000_000
    stamps = t0 + np.array([0, 7_000_001, dt // 2, dt - 3, dt])
    got = {}
    for rule in RULES:
        g = arc_graph([1.0, -1.0, theta], 0.7, 0.7, dt, rule, t0)
        got[rule] = (g.lookup('odom', 'base_link', stamps),
                     [g.lookup('odom', 'base_link', int(s)) for s in stamps])
    # d theta = 0 exactly: sinc(0) = 1, cos 0 = 1, sin 0 = 0, so the arc formula reduces to
    # the linear one operation for operation.
    assert_allclose(got['arc'][0], got['linear'][0], rtol=0, atol=0)
    assert_allclose(got['arc'][1], got['linear'][1], rtol=0, atol=0)
    expected = kinematics.diffdrive([1.0, -1.0, theta], 0.7, 0.7, (stamps - t0) / S, SEPARATION)
    assert_allclose(matrix_to_pose(got['arc'][0])[:, :2], expected[:, :2], rtol=0, atol=1e-12)


@pytest.mark.parametrize('side', [1 - 1e-9, 1 + 1e-9])
@pytest.mark.parametrize('fraction', [0.25, 0.5, 0.999])
def test_arc_rule_at_the_straight_line_seam(side: float, fraction: float) -> None:
    # Turns of |d theta / 2| just below and above SERIES_BELOW: series and sin(u)/u branches
    # of sinc, both against the ICC arc in extended precision.
    v, dt = 1.5, 0.02
    w = 2 * SERIES_BELOW * side / dt
    v_left, v_right = kinematics.body_to_wheels(v, w, SEPARATION)
    t0, dt_ns = 3 * S, round(dt * S)
    pose0 = [0.5, 0.25, 0.3]
    g = arc_graph(pose0, float(v_left), float(v_right), dt_ns, 'arc', t0)
    t = round(fraction * dt_ns)
    got = matrix_to_pose(g.lookup('odom', 'base_link', t0 + t))
    batch = matrix_to_pose(g.lookup('odom', 'base_link', np.array([t0 + t])))[0]
    R = np.longdouble(v) / np.longdouble(w)
    th = np.longdouble(pose0[2])
    wt = np.longdouble(w) * np.longdouble(t) / np.longdouble(S)
    ref = np.array([pose0[0] - R * np.sin(th) + R * np.sin(th + wt),
                    pose0[1] + R * np.cos(th) - R * np.cos(th + wt)], dtype=np.float64)
    assert_allclose(got[:2], ref, rtol=0, atol=1e-12)
    assert_allclose(batch[:2], ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize('rule', RULES)
def test_headings_wrap_across_pi_on_an_arc(rule: str) -> None:
    # A left turn through +pi: the samples read pi - 0.05 and -pi + 0.05 (wrapped).
    t0, dt = S, 100_000_000
    v_left, v_right = kinematics.body_to_wheels(1.0, 1.0, SEPARATION)
    pose0 = [0.0, 0.0, np.pi - 0.05]
    g = arc_graph(pose0, float(v_left), float(v_right), dt, rule, t0)
    assert matrix_to_pose(g.lookup('odom', 'base_link', t0 + dt))[2] == pytest.approx(
        -np.pi + 0.05, abs=1e-12)
    offsets = np.arange(1, 10) * dt // 10
    truth = kinematics.diffdrive(pose0, v_left, v_right, offsets / S, SEPARATION)
    got = matrix_to_pose(g.lookup('odom', 'base_link', t0 + offsets))
    heading_error = np.abs(wrap_angle(got[:, 2] - truth[:, 2]))
    assert np.max(heading_error) < 1e-12  # both rules turn the short way, through pi
    position_error = np.max(np.hypot(*(got[:, :2] - truth[:, :2]).T))
    if rule == 'arc':
        assert position_error < 1e-12
    else:
        assert position_error == pytest.approx(1.0 * (1 - np.cos(0.05)), rel=1e-3)


@given(st.permutations(list(range(12))), st.sampled_from(RULES))
def test_samples_in_any_order_give_the_same_lookups(order: list[int], rule: str) -> None:
    # Each pair of samples' interpolation constants are made as samples arrive: out of
    # order, replaced or inserted in between, they must end up as if sent in order.
    poses = kinematics.simulate([1.0, 2.0, 3.0], [[0.3, 0.9, 0.6], [-0.5, 0.5, 0.5]],
                                SEPARATION, dt=0.1).poses[:12]
    in_order, shuffled = FrameGraph(interpolation=rule), FrameGraph(interpolation=rule)
    for k, pose in enumerate(poses):
        in_order.set_transform('odom', 'base_link', k * S // 10, pose)
    for k in order:
        shuffled.set_transform('odom', 'base_link', k * S // 10, poses[(k + 5) % 12])
    for k in order[:4]:  # replaced by the right value
        shuffled.set_transform('odom', 'base_link', k * S // 10, poses[k])
    for k in order[4:]:
        shuffled.set_transform('odom', 'base_link', k * S // 10, poses[k])
    stamps = np.linspace(0, 11 * S // 10, 50).astype(np.int64)
    assert_allclose(shuffled.lookup('odom', 'base_link', stamps),
                    in_order.lookup('odom', 'base_link', stamps), rtol=0, atol=0)
    for s in stamps[::7]:
        assert_allclose(shuffled.lookup('odom', 'base_link', int(s)),
                        in_order.lookup('odom', 'base_link', int(s)), rtol=0, atol=0)


def test_history_cut_keeps_segments_aligned() -> None:
    g = FrameGraph(history_ns=5 * S)
    reference = FrameGraph(history_ns=100 * S)
    poses = kinematics.simulate([0.0, 0.0, 0.0], [[0.2, 0.8, 20.0]], SEPARATION, dt=1.0).poses
    for k, pose in enumerate(poses):
        g.set_transform('odom', 'base_link', k * S, pose)
        reference.set_transform('odom', 'base_link', k * S, pose)
    assert g.time_range('base_link') == (15 * S, 20 * S)
    stamps = np.linspace(15 * S, 20 * S, 23).astype(np.int64)
    assert_allclose(g.lookup('odom', 'base_link', stamps),
                    reference.lookup('odom', 'base_link', stamps), rtol=0, atol=0)


def test_clear_keep_static_forgets_only_the_dynamic_links() -> None:
    g = lab_graph()
    mount = g.lookup('base_link', 'laser', 5 * S)  # static: any stamp
    g.clear(keep_static=True)
    assert g.frames == {'base_link', 'laser'}
    assert_allclose(g.lookup('base_link', 'laser', 0), mount, atol=0)
    with pytest.raises(UnknownFrameError, match="'odom'"):
        g.lookup('odom', 'laser', S)
    g.set_transform('odom', 'base_link', 3 * S, [1.0, 2.0, 0.0])  # a new history
    assert_allclose(g.lookup('odom', 'laser', 3 * S), pose_to_matrix(1.0, 2.0, 0.0) @ mount,
                    atol=1e-15)
    g.clear()
    assert g.frames == set()
