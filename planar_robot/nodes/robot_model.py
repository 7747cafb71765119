"""A node's robot model on the graph: ``robot_description`` and the wheel links for ``/tf``.

What robot_state_publisher does, for ``diffdrive_sim`` (README.md, "The robot model"): the
geometry is the simulator's parameters, so the drawing cannot disagree with the motion, and the
wheel links ride in the ``/tf`` message of ``odom -> base_link`` (no second message per sample,
no process more per robot). The laser's fixed joint is in the URDF only: ``/tf_static`` gets it
from the laser's node, so each link has one publisher (two would make tf2 flip between them).
"""

from __future__ import annotations

import math

from geometry_msgs.msg import TransformStamped
import numpy as np
from numpy.typing import ArrayLike
from rclpy.node import Node
from std_msgs.msg import String

from planar_robot import adapters
from planar_robot.nodes.common import NO_PUBLISHER_EVENTS, ConfigError, Param, declare_all, require
from planar_robot.qos import ROBOT_DESCRIPTION
from planar_robot.robot_model import (
    RobotGeometry,
    RobotModelError,
    axle_rotation,
    urdf,
    wheel_offsets,
)

TOPIC = 'robot_description'
ROBOT_MODEL = (
    Param('publish_robot_model', True, 'publish robot_description (URDF) and the wheel links '
          'on /tf; false: leave both to robot_state_publisher (fed by joint_states)',
          read_only=True),
    Param('left_wheel_frame', 'left_wheel', 'left wheel link (frame id) of the robot model',
          read_only=True),
    Param('right_wheel_frame', 'right_wheel', 'right wheel link (frame id) of the robot model',
          read_only=True),
    Param('laser_frame', 'laser', "laser link (frame id) of the robot model: the laser node's "
          'frame_id', read_only=True),
    Param('laser_mount', [0.2, 0.0, math.pi], "laser link in base_frame [x m, y m, yaw rad] "
          "in the robot model: the laser node's mount", read_only=True),
)
"""The robot model's parameters (read-only), declared by the node that publishes it."""


class RobotModelPublisher:
    """Declares ``ROBOT_MODEL`` on ``node``, publishes the URDF, builds the wheel links.

    ``base_frame`` is without the prefix; lengths in m. With ``publish_robot_model`` false it
    publishes nothing and ``wheel_links`` is empty. ``ConfigError`` names a bad parameter.
    """

    def __init__(self, node: Node, *, frame_prefix: str, base_frame: str,
                 joints: tuple[str, str], wheel_separation: float,
                 wheel_radius: float) -> None:
        values = declare_all(node, ROBOT_MODEL)
        self.enabled = bool(values['publish_robot_model'])
        mount = list(values['laser_mount'])
        require(len(mount) == 3 and all(math.isfinite(v) for v in mount), 'laser_mount',
                f'expected [x m, y m, yaw rad]: 3 finite numbers, got {mount}')
        seen = {'base_frame': base_frame}
        for name in ('left_wheel_frame', 'right_wheel_frame', 'laser_frame'):
            frame = values[name]
            require(bool(frame) and frame.strip() == frame, name,
                    f'a frame id, non-empty and without spaces at either end, got {frame!r}')
            require(frame not in seen.values(), name, f'{frame!r} is taken by '
                    + ', '.join(k for k, v in seen.items() if v == frame))
            seen[name] = frame
        try:
            self.geometry = RobotGeometry(
                wheel_separation, wheel_radius, tuple(mount), frame_prefix, base_frame,
                values['left_wheel_frame'], values['right_wheel_frame'], values['laser_frame'],
                joints[0], joints[1])
        except RobotModelError as exc:  # the node checked its geometry and joints already
            raise ConfigError(f'robot model: {exc}') from None
        self._offsets = wheel_offsets(self.geometry)
        base, left, right, _ = self.geometry.links
        self._frames = (base, left, right)
        self.description = urdf(self.geometry)
        if self.enabled:
            self._pub = node.create_publisher(String, TOPIC, ROBOT_DESCRIPTION,
                                              event_callbacks=NO_PUBLISHER_EVENTS)
            self._pub.publish(String(data=self.description))

    def wheel_links(self, angles: ArrayLike, stamp_ns: int) -> list[TransformStamped]:
        """``base -> left wheel`` and ``base -> right wheel`` at wheel ``angles`` (rad)."""
        if not self.enabled:
            return []
        base, left, right = self._frames
        rotations = axle_rotation(np.asarray(angles, dtype=np.float64))
        return [adapters.transform(self._offsets[0], rotations[0], base, left, stamp_ns),
                adapters.transform(self._offsets[1], rotations[1], base, right, stamp_ns)]
