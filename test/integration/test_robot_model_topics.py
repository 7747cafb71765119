"""diffdrive_sim's robot model over real DDS: robot_description (URDF) and the wheels on /tf."""

from __future__ import annotations

import math
import subprocess
from typing import Any

from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
from numpy.testing import assert_allclose
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from urdf_parser_py.urdf import URDF

from planar_robot import adapters
from planar_robot.qos import COMMAND, ROBOT_DESCRIPTION, STATE
from planar_robot.robot_model import axle_rotation
from planar_robot.testing.fixtures import collect, collect_links, executable, wait_for

STARTUP = 15.0
"""Seconds allowed for processes to start and discover each other."""
S = 1_000_000_000
NS, PREFIX = '/robot2', 'robot2/'
SEPARATION, RADIUS = 0.4, 0.08
MOUNT = [0.1, -0.05, 1.0]


def stamp(msg: Any) -> int:
    return adapters.stamp_to_ns(msg.header.stamp)


def test_the_urdf_is_latched_and_the_wheel_links_turn_with_the_joint_states(
        spawn: Any, node: Any, spin: Any) -> None:
    links = collect_links(node)
    joints = collect(node, JointState, f'{NS}/joint_states', STATE)
    odoms = collect(node, Odometry, f'{NS}/odom', STATE)
    spawn('diffdrive_sim', namespace=NS, params={
        'frame_prefix': PREFIX, 'wheel_separation': SEPARATION, 'wheel_radius': RADIUS,
        'laser_mount': MOUNT, 'cmd_timeout': 0.0})
    cmd_vel = node.create_publisher(TwistStamped, f'{NS}/cmd_vel', COMMAND)
    wait_for(lambda: odoms and cmd_vel.get_subscription_count() == 1, STARTUP, spin=spin)
    msg = TwistStamped()  # v = 0.3 m/s, w = 0.5 rad/s: rims 0.2 and 0.4 m/s, 2.5 and 5 rad/s
    msg.twist.linear.x, msg.twist.angular.z = 0.3, 0.5
    cmd_vel.publish(msg)
    wait_for(lambda: joints and joints[-1].position[1] > 2.0 * math.pi, STARTUP, spin=spin)

    # A late joiner gets the URDF (transient local), once, built from the node's parameters.
    descriptions = collect(node, String, f'{NS}/robot_description', ROBOT_DESCRIPTION)
    wait_for(lambda: descriptions, STARTUP, spin=spin)
    robot = URDF.from_xml_string(descriptions[0].data)
    assert robot.get_root() == f'{PREFIX}base_link'
    joint = {j.name: j for j in robot.joints}
    assert joint['left_wheel_joint'].child == f'{PREFIX}left_wheel'
    assert joint['left_wheel_joint'].origin.xyz == [0.0, SEPARATION / 2, RADIUS]
    assert joint['right_wheel_joint'].origin.xyz == [0.0, -SEPARATION / 2, RADIUS]
    assert joint['laser_joint'].child == f'{PREFIX}laser'
    assert joint['laser_joint'].origin.xyz == [MOUNT[0], MOUNT[1], 0.0]
    assert joint['laser_joint'].origin.rpy == [0.0, 0.0, MOUNT[2]]

    # /tf: with odom -> base_link, both wheel links of the same stamp, in the same message,
    # at the joint angles joint_states gives for that stamp.
    by_link = {(t.child_frame_id, stamp(t)): t for t in links}
    base_stamps = {s for child, s in by_link if child == f'{PREFIX}base_link'}
    moving = [m for m in joints if stamp(m) in base_stamps and m.velocity[0] != 0.0]
    assert len(moving) > 20
    for m in moving:
        for k, (side, y) in enumerate((('left', SEPARATION / 2), ('right', -SEPARATION / 2))):
            link = by_link[(f'{PREFIX}{side}_wheel', stamp(m))]
            assert link.header.frame_id == f'{PREFIX}base_link'
            t, q = link.transform.translation, link.transform.rotation
            assert (t.x, t.y, t.z) == (0.0, y, RADIUS)
            # the same formula on the same double: equal but for a last-bit difference
            assert_allclose([q.x, q.y, q.z, q.w], axle_rotation(m.position[k]), atol=1e-15)
    speeds = np.array([m.velocity for m in moving])
    assert_allclose(speeds, np.tile([0.2 / RADIUS, 0.4 / RADIUS], (len(moving), 1)), rtol=1e-12)


def test_publish_robot_model_false_leaves_it_to_robot_state_publisher(
        spawn: Any, node: Any, spin: Any) -> None:
    links = collect_links(node)
    odoms = collect(node, Odometry, 'odom', STATE)
    spawn('diffdrive_sim', params={'publish_robot_model': False})
    wait_for(lambda: len(odoms) >= 5 and len(links) >= 5, STARTUP, spin=spin)
    assert {t.child_frame_id for t in links} == {'base_link'}
    assert node.count_publishers('/robot_description') == 0
    assert node.count_publishers('/odom') == 1  # the graph knows the node's publishers


@pytest.mark.parametrize(('param', 'value'), [
    ('laser_mount', '[0.2, 0.0]'), ('laser_mount', '[0.2, 0.0, .nan]'),
    ('left_wheel_frame', 'base_link'), ('laser_frame', 'right_wheel'),
    ('right_wheel_frame', "' right'"),
])
def test_a_bad_robot_model_parameter_exits_2_naming_it(ros_env: dict[str, str], param: str,
                                                        value: str) -> None:
    done = subprocess.run([executable('diffdrive_sim'), '--ros-args', '-p', f'{param}:={value}'],
                          env=ros_env, capture_output=True, text=True, timeout=STARTUP)
    assert done.returncode == 2, done.stdout + done.stderr
    assert f"error: parameter '{param}'" in done.stdout + done.stderr
