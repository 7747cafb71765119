"""OccupancyGrid conversions: values row-major as the message defines, in every check mode."""

from __future__ import annotations

import array

import nav_msgs.msg._occupancy_grid as generated
import numpy as np
from numpy.testing import assert_array_equal
import pytest

from planar_robot import adapters
from planar_robot.testing.messages import occupancy_grid_arrays

STAMP_NS = 1_700_000_123_456_789_012


@pytest.fixture(params=['', '0', '1'], ids=['unset', 'checks-off', 'checks-on'])
def check_fields(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """``ROS_PYTHON_CHECK_FIELDS`` as the generated message module read it at import."""
    monkeypatch.setattr(generated, 'ros_python_check_fields', request.param)
    return request.param


def grid(height: int = 3, width: int = 5, seed: int = 3) -> np.ndarray:
    values = np.random.default_rng(seed).integers(0, 101, size=(height, width)).astype(np.int8)
    values[0, 1] = values[2, 4] = -1
    return values


def test_occupancy_grid_is_row_major_x_fastest(check_fields: str) -> None:
    values = grid()
    msg = adapters.occupancy_grid(values, 0.05, np.array([-1.25, 2.5]), 'odom', STAMP_NS)
    assert msg._check_fields == (check_fields == '1')   # the mode really is exercised
    assert isinstance(msg.data, array.array) and msg.data.typecode == 'b'
    # cell (i, j) = (4, 2) is data[j * width + i]: the last one, -1
    assert list(msg.data) == [int(v) for row in values for v in row]
    assert msg.data[2 * 5 + 4] == -1 and msg.data[0 * 5 + 1] == -1
    assert (msg.info.width, msg.info.height) == (5, 3)
    assert msg.info.resolution == pytest.approx(0.05, rel=1e-7)   # float32 field
    assert (msg.info.origin.position.x, msg.info.origin.position.y) == (-1.25, 2.5)
    q = msg.info.origin.orientation
    assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)
    assert msg.header.frame_id == 'odom'
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_700_000_123, 456_789_012)
    assert msg.info.map_load_time == msg.header.stamp
    back, resolution, origin = occupancy_grid_arrays(msg)
    assert_array_equal(back, values)
    assert back.dtype == np.int8 and resolution == msg.info.resolution
    assert_array_equal(origin, [-1.25, 2.5])


def test_the_message_owns_its_data(check_fields: str) -> None:
    values = grid()
    msg = adapters.occupancy_grid(values, 0.1, np.zeros(2), 'odom', 0)
    values[:] = 7        # the map moves on: the message already built keeps its cells
    assert list(msg.data) == [int(v) for row in grid() for v in row]


def test_a_non_contiguous_view_is_copied_in_row_major_order(check_fields: str) -> None:
    values = grid(4, 6)
    view = values[::2, 1::2]      # (2, 3), strided
    msg = adapters.occupancy_grid(view, 0.1, np.zeros(2), 'odom', 0)
    assert list(msg.data) == [int(v) for row in view for v in row]


def test_an_empty_map_is_a_zero_by_zero_grid() -> None:
    msg = adapters.occupancy_grid(np.zeros((0, 0), dtype=np.int8), 0.05, np.zeros(2), 'map', 5)
    assert (msg.info.width, msg.info.height, len(msg.data)) == (0, 0, 0)
    assert occupancy_grid_arrays(msg)[0].shape == (0, 0)


@pytest.mark.parametrize('bad', [np.zeros((2, 2), dtype=np.int16), np.zeros(4, dtype=np.int8),
                                 np.zeros((2, 2), dtype=np.float64)])
def test_values_must_be_a_2d_int8_array(bad: np.ndarray) -> None:
    with pytest.raises(ValueError, match=r'\(height, width\) int8'):
        adapters.occupancy_grid(bad, 0.05, np.zeros(2), 'odom', 0)


def test_reading_back_refuses_a_short_grid_and_a_rotated_origin() -> None:
    msg = adapters.occupancy_grid(grid(), 0.05, np.zeros(2), 'odom', 0)
    msg.info.width = 6
    with pytest.raises(ValueError, match='holds 15 cells, not width x height = 6 x 3'):
        occupancy_grid_arrays(msg)
    msg.info.width = 5
    msg.info.origin.orientation.z, msg.info.origin.orientation.w = 0.6, 0.8
    with pytest.raises(ValueError, match='rotated'):
        occupancy_grid_arrays(msg)


def test_map_metadata_fields() -> None:
    info = adapters.map_metadata(0.25, 7, 9, np.array([3.0, -4.0]), 2 * 10**9 + 5)
    assert (info.width, info.height, info.resolution) == (7, 9, 0.25)
    assert (info.map_load_time.sec, info.map_load_time.nanosec) == (2, 5)
    assert (info.origin.position.x, info.origin.position.y, info.origin.position.z) == (
        3.0, -4.0, 0.0)
