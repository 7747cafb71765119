"""The frame graph: chains both ways, interpolation, history, errors."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st
import numpy as np
from numpy.testing import assert_allclose
import pytest

from planar_robot.frames import (
    ExtrapolationError,
    FrameGraph,
    FrameLoopError,
    UnknownFrameError,
)
from planar_robot.se2 import invert, matrix_to_pose, pose_to_matrix

S = 1_000_000_000
MOUNT = [0.2, 0.0, np.pi]


def lab_graph() -> FrameGraph:
    g = FrameGraph()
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
    g = lab_graph()
    mid = matrix_to_pose(g.lookup('odom', 'base_link', S))
    assert_allclose(mid, [6.0, -6.0, 0.0], rtol=0, atol=1e-12)
    quarter = matrix_to_pose(g.lookup('odom', 'base_link', S // 2))
    assert_allclose(quarter, [5.5, -6.5, -np.pi / 8], rtol=0, atol=1e-12)


def test_yaw_interpolates_across_pi() -> None:
    g = FrameGraph()
    g.set_transform('odom', 'base_link', 0, [0, 0, np.pi - 0.1])
    g.set_transform('odom', 'base_link', S, [0, 0, -np.pi + 0.1])
    yaw = matrix_to_pose(g.lookup('odom', 'base_link', S // 2))[2]
    assert abs(yaw) == pytest.approx(np.pi, abs=1e-12)  # through pi, not through 0


@given(st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-3, 3)),
                min_size=2, max_size=20))
def test_interpolation_exact_at_samples(samples: list) -> None:
    g = FrameGraph(history_ns=100 * S)
    for i, p in enumerate(samples):
        g.set_transform('odom', 'base_link', i * S, p)
    stamps = np.arange(len(samples)) * S
    got = g.lookup('odom', 'base_link', stamps)
    assert_allclose(got, pose_to_matrix(*np.array(samples).T), rtol=0, atol=1e-12)


def test_vectorized_lookup_matches_scalar() -> None:
    g = lab_graph()
    stamps = np.linspace(0, 2 * S, 37).astype(np.int64)
    batch = g.lookup('odom', 'laser', stamps)
    assert batch.shape == (37, 3, 3)
    for s, T in zip(stamps, batch):
        assert_allclose(T, g.lookup('odom', 'laser', int(s)), rtol=0, atol=1e-15)


def test_extrapolation_refused_beyond_tolerance() -> None:
    g = lab_graph()
    with pytest.raises(ExtrapolationError, match='after the last') as info:
        g.lookup('odom', 'laser', 2 * S + 1)
    assert (info.value.parent, info.value.child) == ('odom', 'base_link')
    with pytest.raises(ExtrapolationError, match='before the first'):
        g.lookup('odom', 'laser', -1)
    tolerant = FrameGraph(tolerance_ns=1000)
    tolerant.set_transform('odom', 'base_link', 0, [1.0, 2.0, 0.0])
    assert_allclose(matrix_to_pose(tolerant.lookup('odom', 'base_link', 1000)), [1, 2, 0],
                    rtol=0, atol=1e-15)
    assert not tolerant.can_transform('odom', 'base_link', 1001)


def test_unknown_and_disconnected_frames() -> None:
    g = lab_graph()
    with pytest.raises(UnknownFrameError, match="'map'"):
        g.lookup('map', 'laser', 0)
    g.set_transform('world', 'other', 0, [0, 0, 0], static=True)
    with pytest.raises(UnknownFrameError, match='not connected'):
        g.lookup('odom', 'other', 0)
    assert not g.can_transform('odom', 'other', 0)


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
