"""A node's robot model on the graph: ``robot_description`` and the wheel links for ``/tf``.

The part robot_state_publisher plays on a ROS robot, for a node that knows the robot's
geometry and its wheel angles (``diffdrive_sim``): its parameters (``ROBOT_MODEL``) and the
node's geometry make a ``robot_model.RobotGeometry``; the URDF (``robot_model.urdf``) is
published once on ``robot_description`` (``std_msgs/String``, reliable, transient local: a
viewer connecting later gets it), relative, so a namespaced robot has its own; and
``wheel_links(angles, stamp)`` gives the two wheel links (continuous joints) for the node to
send on ``/tf`` with its other links of that stamp. The laser's fixed joint is in the URDF
only: ``/tf_static`` gets it from the laser's own node, so that each link has one publisher
(two that disagree would make tf2 flip between them).

Why the simulator and not a robot_state_publisher of the package's own: the geometry is the
simulator's parameters, so the drawing cannot disagree with the motion; the wheel links go in
the ``/tf`` message that carries ``odom -> base_link`` at the same stamp (no second message
per sample for every ``/tf`` listener, no process more per robot); and every way of starting
the simulator (the lab, the launch file, a fleet, a test) gets the model. On a ROS install
whose robot_state_publisher should do it: ``publish_robot_model:=false``, and give it the
URDF (``robot_model.urdf`` of the same geometry) and this node's ``joint_states``.
"""

from __future__ import annotations

import math

from geometry_msgs.msg import TransformStamped
import numpy as np
from numpy.typing import ArrayLike
from rclpy.node import Node
from std_msgs.msg import String

from planar_robot import adapters
from planar_robot.nodes.common import (
    NO_PUBLISHER_EVENTS,
    ConfigError,
    Param,
    declare_all,
    require,
)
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
"""Parameters of the robot model (read-only), declared by the node that publishes it."""


class RobotModelPublisher:
    """Declares ``ROBOT_MODEL`` on ``node``, publishes the URDF, builds the wheel links.

    ``base_frame`` and the wheel ``joints`` are the node's (``base_frame`` without the prefix);
    ``wheel_separation`` and ``wheel_radius`` in m. With ``publish_robot_model`` false it
    publishes nothing and ``wheel_links`` is empty. Raises ``ConfigError`` naming a bad
    parameter.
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
        """The URDF text published."""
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
