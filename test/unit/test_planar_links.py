"""Planar links: the yaw of a rotation about z, and the refusal of 3D rotations."""

from __future__ import annotations

import math

import numpy as np
from numpy.testing import assert_allclose
import pytest

from planar_robot.se2 import PLANAR_TOLERANCE, NonPlanarRotationError, planar_yaw


@pytest.mark.parametrize('yaw', [0.0, 0.3, -1.2, math.pi / 2, math.pi - 1e-9, -math.pi + 1e-9,
                                 math.pi, 2.5, -3.0])
@pytest.mark.parametrize('scale', [1.0, -1.0, 3.5])
def test_yaw_of_a_rotation_about_z(yaw: float, scale: float) -> None:
    q = scale * np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
    got = planar_yaw(q)
    # q and -q are one rotation; the yaw comes back in (-pi, pi]
    assert -math.pi < got <= math.pi
    assert_allclose(math.cos(got), math.cos(yaw), atol=1e-12)
    assert_allclose(math.sin(got), math.sin(yaw), atol=1e-12)
    if abs(yaw) < math.pi - 1e-6:
        assert got == pytest.approx(yaw, abs=1e-12)


@pytest.mark.parametrize('q', [[math.sin(0.2), 0.0, 0.0, math.cos(0.2)],   # roll 0.4 rad
                               [0.0, math.sin(0.2), 0.0, math.cos(0.2)],   # pitch (a wheel)
                               [0.5, 0.5, 0.5, 0.5]])
def test_roll_or_pitch_is_not_planar(q: list[float]) -> None:
    with pytest.raises(NonPlanarRotationError, match='not about z alone'):
        planar_yaw(q)


def test_tolerance_bounds_the_off_axis_part() -> None:
    inside = [0.9 * PLANAR_TOLERANCE, 0.0, 0.0, 1.0]
    outside = [1.1 * PLANAR_TOLERANCE, 0.0, 0.0, 1.0]
    assert planar_yaw(inside) == 0.0
    with pytest.raises(NonPlanarRotationError):
        planar_yaw(outside)


@pytest.mark.parametrize('q', [[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, math.nan, 1.0],
                               [0.0, 0.0, math.inf, 1.0], [0.0, 0.0, 1.0]])
def test_not_a_quaternion_is_a_value_error_not_a_3d_link(q: list[float]) -> None:
    with pytest.raises(ValueError, match='quaternion must be 4 finite numbers') as info:
        planar_yaw(q)
    assert not isinstance(info.value, NonPlanarRotationError)
