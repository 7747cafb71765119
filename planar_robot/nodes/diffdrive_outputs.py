"""diffdrive_sim's outputs: one sample of the drive on odom, /tf, joint_states, ground_truth.

Every topic of a sample carries its one stamp; ``odom`` and ``/tf`` the odometry's estimate,
``ground_truth`` the true pose in ``world_frame`` only while it has a subscriber.
"""

from __future__ import annotations

from nav_msgs.msg import Odometry
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState

from planar_robot import adapters
from planar_robot._typing import Array
from planar_robot.drive_model import DriveState
from planar_robot.nodes.common import NO_PUBLISHER_EVENTS
from planar_robot.nodes.diffdrive_params import Fixed, Settings
from planar_robot.nodes.robot_model import RobotModelPublisher
from planar_robot.nodes.tf import FrameBroadcaster
from planar_robot.qos import STATE

_EXACT = np.zeros(6)
"""Covariance diagonal of ground truth."""


class DriveOutputs:
    """The publishers of one simulated base, and the messages of each sample."""

    def __init__(self, node: Node, fixed: Fixed, world_frame: str, settings: Settings) -> None:
        self._fixed, self._world_frame = fixed, world_frame
        quiet = {'event_callbacks': NO_PUBLISHER_EVENTS}
        self._odom_pub = node.create_publisher(Odometry, 'odom', STATE, **quiet)
        self._tf = FrameBroadcaster(node)
        self._robot = RobotModelPublisher(  # robot_description, and the wheel links on /tf
            node, frame_prefix=node.get_parameter('frame_prefix').value,
            base_frame=node.get_parameter('base_frame').value, joints=tuple(fixed.joints),
            wheel_separation=settings.config.wheel_separation,
            wheel_radius=settings.config.wheel_radius)
        self._joints_pub = node.create_publisher(JointState, 'joint_states', STATE, **quiet)
        self._truth_pub = node.create_publisher(Odometry, 'ground_truth', STATE, **quiet)

    def publish(self, state: DriveState, estimate: tuple[Array, float, float],
                settings: Settings) -> None:
        """Publish ``state`` (the truth) and ``estimate`` (pose (3,), v, w) with its stamp."""
        odom, base, stamp = self._fixed.odom_frame, self._fixed.base_frame, state.stamp_ns
        pose, v, w = estimate
        self._odom_pub.publish(adapters.odometry(
            pose, v, w, odom, base, stamp, settings.pose_variance, settings.twist_variance))
        self._tf.send([adapters.pose_to_transform(pose, odom, base, stamp),
                       *self._robot.wheel_links(state.wheel_angles, stamp)])
        if self._truth_pub.get_subscription_count():  # a message costs ~1/4 of a sample
            self._truth_pub.publish(adapters.odometry(
                state.pose, state.v, state.w, self._world_frame, base, stamp, _EXACT, _EXACT))
        self._joints_pub.publish(adapters.joint_state(
            self._fixed.joints, state.wheel_angles,
            state.wheel_speeds / settings.config.wheel_radius, stamp))
