"""The robot's URDF, read back by ROS's own parser (urdf_parser_py), and the wheel rotation."""

from __future__ import annotations

import math

import numpy as np
from numpy.testing import assert_allclose
import pytest
from urdf_parser_py.urdf import URDF, Box, Cylinder

from planar_robot.robot_model import (
    RobotGeometry,
    RobotModelError,
    axle_rotation,
    urdf,
    wheel_offsets,
)

GEOMETRIES = [
    RobotGeometry(0.5, 0.05),  # the lab's robot, laser backwards at (0.2, 0)
    RobotGeometry(0.37, 0.081, (-0.1, 0.05, 0.3), 'robot2/'),
    RobotGeometry(2.0, 0.3, (0.0, 0.0, 0.0), 'fleet/a/', 'base', 'wl', 'wr', 'scanner',
                  'jl', 'jr', 'big'),
]


def parse(geometry: RobotGeometry) -> URDF:
    return URDF.from_xml_string(urdf(geometry))


@pytest.mark.parametrize('g', GEOMETRIES)
def test_the_urdf_is_the_robot_of_its_geometry(g: RobotGeometry) -> None:
    robot = parse(g)
    p = g.frame_prefix
    assert robot.name == g.name
    assert robot.get_root() == p + g.base_link
    assert sorted(link.name for link in robot.links) == sorted(g.links)
    joints = {j.name: j for j in robot.joints}
    assert sorted(joints) == sorted([g.left_wheel_joint, g.right_wheel_joint, 'laser_joint'])
    half = g.wheel_separation / 2.0
    for name, child, y in ((g.left_wheel_joint, g.left_wheel_link, half),
                           (g.right_wheel_joint, g.right_wheel_link, -half)):
        joint = joints[name]
        assert (joint.type, joint.parent, joint.child) == ('continuous', p + g.base_link,
                                                           p + child)
        assert joint.origin.xyz == [0.0, y, g.wheel_radius]  # exact: repr round-trips
        assert joint.origin.rpy == [0.0, 0.0, 0.0]
        assert joint.axis == [0.0, 1.0, 0.0]
    laser = joints['laser_joint']
    assert (laser.type, laser.parent, laser.child) == ('fixed', p + g.base_link,
                                                       p + g.laser_link)
    x, y, yaw = g.laser_mount
    assert laser.origin.xyz == [x, y, 0.0] and laser.origin.rpy == [0.0, 0.0, yaw]
    assert robot.get_chain(p + g.base_link, p + g.laser_link, links=False) == ['laser_joint']


@pytest.mark.parametrize('g', GEOMETRIES)
def test_every_link_is_drawn_the_wheels_on_the_ground_with_a_bar_to_see_them_turn(
        g: RobotGeometry) -> None:
    robot = parse(g)
    materials = {m.name for m in robot.materials}
    for link in robot.links:
        assert link.visuals, link.name
        assert {v.material.name for v in link.visuals} <= materials
    for name in (g.left_wheel_link, g.right_wheel_link):
        wheel, bar = robot.link_map[g.frame_prefix + name].visuals
        assert isinstance(wheel.geometry, Cylinder) and isinstance(bar.geometry, Box)
        assert wheel.geometry.radius == g.wheel_radius
        assert wheel.origin.rpy == [math.pi / 2.0, 0.0, 0.0]  # the cylinder along the axle
        # the axle is a radius above the ground: the wheel touches it
        assert wheel_offsets(g)[:, 2].tolist() == [g.wheel_radius] * 2
        assert bar.geometry.size[1] > wheel.geometry.length  # through both faces
        assert 0.5 * g.wheel_radius < bar.geometry.size[2] / 2 < g.wheel_radius


@pytest.mark.parametrize('angle', [0.0, 0.3, -1.2, math.pi, 7.5])
def test_axle_rotation_is_a_rotation_about_y_rolling_forward(angle: float) -> None:
    x, y, z, w = axle_rotation(angle)
    rotation = np.array([  # the quaternion's matrix
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    c, s = math.cos(angle), math.sin(angle)
    assert_allclose(rotation, [[c, 0, s], [0, 1, 0], [-s, 0, c]], atol=1e-15)
    # Positive angles roll forward: the contact point (below the axle) goes back, as a wheel
    # rolling along +x without slipping turns its rim under it.
    contact = rotation @ [0.0, 0.0, -1.0]
    assert np.sign(contact[0]) == -np.sign(math.sin(angle))


def test_axle_rotation_is_vectorized() -> None:
    angles = np.array([[0.1, -0.2], [3.0, 4.0]])
    q = axle_rotation(angles)
    assert q.shape == (2, 2, 4)
    assert_allclose(q[1, 0], axle_rotation(3.0), atol=0)
    assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-15)


@pytest.mark.parametrize(('kwargs', 'field'), [
    ({'wheel_separation': 0.0}, 'wheel_separation'),
    ({'wheel_radius': math.nan}, 'wheel_radius'),
    ({'laser_mount': (0.2, 0.0)}, 'laser_mount'),
    ({'laser_mount': (0.2, math.inf, 0.0)}, 'laser_mount'),
    ({'laser_link': 'left_wheel'}, 'link names'),
    ({'base_link': ''}, 'link names'),
    ({'right_wheel_joint': 'left_wheel_joint'}, 'wheel joint names'),
])
def test_a_bad_geometry_is_refused_naming_the_field(kwargs: dict, field: str) -> None:
    values = {'wheel_separation': 0.5, 'wheel_radius': 0.05} | kwargs
    with pytest.raises(RobotModelError, match=f'^{field}'):
        RobotGeometry(**values)
