"""The robot as a URDF, built from its geometry, and its wheel links at given angles (no ROS).

::

    base_link ─┬─ left_wheel_joint  (continuous, axis +y) ── left_wheel    at (0, +l/2, r)
               ├─ right_wheel_joint (continuous, axis +y) ── right_wheel   at (0, -l/2, r)
               └─ laser_joint       (fixed) ──────────────── laser         at the mount

``base_link`` is on the ground between the wheels' contact points (the odometry pose). A
wheel rolling forward by ``phi`` rotates its link by ``axle_rotation(phi)``. The laser joint
is at z = 0, the scan plane. Link names carry ``frame_prefix`` (they are the /tf frame ids),
joint names do not (``joint_states`` names them in the robot's namespace).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import xml.etree.ElementTree as ET

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ['RobotGeometry', 'RobotModelError', 'axle_rotation', 'urdf', 'wheel_offsets']

COLORS = {
    'body': (0.30, 0.45, 0.70, 1.0),
    'wheel': (0.12, 0.12, 0.12, 1.0),
    'spoke': (0.95, 0.75, 0.10, 1.0),
    'laser': (0.85, 0.20, 0.15, 1.0),
}
"""Material name -> RGBA, 0..1."""


class RobotModelError(ValueError):
    """A geometry no robot model can be built from; the message names the field."""


@dataclass(frozen=True)
class RobotGeometry:
    """What the model is built from: sizes (m, rad) and names, as the simulator's parameters."""

    wheel_separation: float  # between the wheels' contact points, m (> 0)
    wheel_radius: float  # m (> 0)
    laser_mount: tuple[float, float, float] = (0.2, 0.0, math.pi)  # in the base frame, m, rad
    frame_prefix: str = ''  # before every link name (robot1/)
    base_link: str = 'base_link'
    left_wheel_link: str = 'left_wheel'
    right_wheel_link: str = 'right_wheel'
    laser_link: str = 'laser'
    left_wheel_joint: str = 'left_wheel_joint'
    right_wheel_joint: str = 'right_wheel_joint'
    name: str = 'planar_robot'  # the <robot name>

    def __post_init__(self) -> None:
        """Validate; raise ``RobotModelError`` naming the first bad field."""
        for field in ('wheel_separation', 'wheel_radius'):
            value = getattr(self, field)
            if not (math.isfinite(value) and value > 0.0):
                raise RobotModelError(f'{field}: must be a finite number > 0, got {value}')
        mount = tuple(self.laser_mount)
        if len(mount) != 3 or not all(math.isfinite(v) for v in mount):
            raise RobotModelError(f'laser_mount: expected [x m, y m, yaw rad], 3 finite '
                                  f'numbers, got {list(mount)}')
        links = self.links
        if len(set(links)) != len(links) or not all(
                name and name.strip() == name for name in (*self._link_names, self.name)):
            raise RobotModelError(f'link names must be distinct and non-empty, without '
                                  f'spaces at either end, got {list(links)}')
        joints = (self.left_wheel_joint, self.right_wheel_joint)
        if joints[0] == joints[1] or not all(joints):
            raise RobotModelError(f'wheel joint names must be distinct and non-empty, got '
                                  f'{list(joints)}')

    @property
    def _link_names(self) -> tuple[str, str, str, str]:
        return (self.base_link, self.left_wheel_link, self.right_wheel_link, self.laser_link)

    @property
    def links(self) -> tuple[str, str, str, str]:
        """Frame ids of base, left wheel, right wheel, laser (``frame_prefix`` + name)."""
        base, left, right, laser = self._link_names
        p = self.frame_prefix
        return (p + base, p + left, p + right, p + laser)

    @property
    def wheel_width(self) -> float:
        """m: 0.8 wheel radii, at most a quarter of the separation."""
        return min(0.8 * self.wheel_radius, 0.25 * self.wheel_separation)


def wheel_offsets(geometry: RobotGeometry) -> NDArray[np.float64]:
    """(2, 3) axle centres of the left and right wheels in the base frame, m: (0, +-l/2, r)."""
    half, r = geometry.wheel_separation / 2.0, geometry.wheel_radius
    return np.array([[0.0, half, r], [0.0, -half, r]])


def axle_rotation(angles: ArrayLike) -> NDArray[np.float64]:
    """(..., 4) quaternions [x, y, z, w] of a rotation by ``angles`` (rad) about +y."""
    half = np.asarray(angles, dtype=np.float64) / 2.0
    q = np.zeros((*half.shape, 4))
    q[..., 1] = np.sin(half)
    q[..., 3] = np.cos(half)
    return q


def urdf(geometry: RobotGeometry) -> str:
    """The URDF (XML text) of the robot of ``geometry``; see the module docstring."""
    g = geometry
    base, left, right, laser = g.links
    r, w = g.wheel_radius, g.wheel_width
    body_length = _drawn(max(0.8 * g.wheel_separation, 2.0 * (abs(g.laser_mount[0]) + 0.05)))
    body_width = _drawn(max(g.wheel_separation - w - 0.01, 0.5 * g.wheel_separation))
    body_height = _drawn(1.2 * r)
    body_top = r + body_height / 2.0

    robot = ET.Element('robot', name=g.name)
    for name, rgba in COLORS.items():
        ET.SubElement(ET.SubElement(robot, 'material', name=name), 'color', rgba=_numbers(rgba))

    link = _link(robot, base)
    _visual(link, ('box', {'size': _numbers((body_length, body_width, body_height))}), 'body',
            xyz=(0.0, 0.0, r))
    _visual(link, ('sphere', {'radius': _number(_drawn(r / 2.0))}), 'wheel',
            xyz=(_drawn(-body_length / 2.0 + r / 2.0), 0.0, _drawn(r / 2.0)))
    for wheel, joint, (x, y, z) in zip((left, right), (g.left_wheel_joint, g.right_wheel_joint),
                                       wheel_offsets(g)):
        link = _link(robot, wheel)
        # URDF cylinders lie along z: turned onto the axle (y) by a roll of pi/2
        _visual(link, ('cylinder', {'radius': _number(r), 'length': _number(_drawn(w))}),
                'wheel', rpy=(math.pi / 2.0, 0.0, 0.0))
        spoke = (_drawn(0.3 * r), _drawn(w + 0.004), _drawn(1.8 * r))
        _visual(link, ('box', {'size': _numbers(spoke)}), 'spoke')
        _joint(robot, joint, 'continuous', base, wheel, (x, y, z), (0.0, 0.0, 0.0),
               axis=(0.0, 1.0, 0.0))
    link = _link(robot, laser)
    height = _drawn(0.8 * r)
    laser_z = _drawn(body_top + height / 2.0)
    _visual(link, ('cylinder', {'radius': _number(_drawn(0.7 * r)), 'length': _number(height)}),
            'laser', xyz=(0.0, 0.0, laser_z))
    tab = (_drawn(0.6 * r), _drawn(0.3 * r), _drawn(0.3 * r))
    _visual(link, ('box', {'size': _numbers(tab)}), 'laser', xyz=(_drawn(0.9 * r), 0.0, laser_z))
    mx, my, yaw = (float(v) for v in g.laser_mount)
    _joint(robot, 'laser_joint', 'fixed', base, laser, (mx, my, 0.0), (0.0, 0.0, yaw))
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding='unicode') + '\n'


def _number(x: float) -> str:
    return repr(float(x))  # the shortest text that reads back as the same double


def _drawn(x: float) -> float:
    """A size or offset of a drawing only (not of the geometry): to the micrometre."""
    return round(float(x), 6)


def _numbers(values: ArrayLike) -> str:
    return ' '.join(_number(v) for v in np.asarray(values, dtype=np.float64).ravel())


def _link(robot: ET.Element, name: str) -> ET.Element:
    return ET.SubElement(robot, 'link', name=name)


def _visual(link: ET.Element, shape: tuple[str, dict[str, str]], material: str,
            xyz: tuple[float, float, float] = (0.0, 0.0, 0.0),
            rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
    visual = ET.SubElement(link, 'visual')
    ET.SubElement(visual, 'origin', xyz=_numbers(xyz), rpy=_numbers(rpy))
    ET.SubElement(ET.SubElement(visual, 'geometry'), shape[0], shape[1])
    ET.SubElement(visual, 'material', name=material)


def _joint(robot: ET.Element, name: str, kind: str, parent: str, child: str,
           xyz: tuple[float, float, float], rpy: tuple[float, float, float],
           axis: tuple[float, float, float] | None = None) -> None:
    joint = ET.SubElement(robot, 'joint', name=name, type=kind)
    ET.SubElement(joint, 'parent', link=parent)
    ET.SubElement(joint, 'child', link=child)
    ET.SubElement(joint, 'origin', xyz=_numbers(xyz), rpy=_numbers(rpy))
    if axis is not None:
        ET.SubElement(joint, 'axis', xyz=_numbers(axis))
