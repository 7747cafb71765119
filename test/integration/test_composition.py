"""Several diffdrive_sim nodes in one process: each in its namespace, with its own parameters."""

from __future__ import annotations

from typing import Any

from nav_msgs.msg import Odometry
from numpy.testing import assert_allclose
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from planar_robot import adapters
from planar_robot.nodes.diffdrive_sim import DiffDriveSim
from planar_robot.qos import STATE
from planar_robot.testing.fixtures import collect, wait_for

POSES = {'/robot1': [1.0, 2.0, 0.5], '/robot2': [-3.0, 4.0, -1.5]}


def test_two_sims_in_one_executor_publish_in_their_namespaces(ros_context: Any,
                                                                node: Any) -> None:
    sims = [DiffDriveSim(namespace=ns, context=ros_context, parameter_overrides=[
        Parameter('initial_pose', value=pose)]) for ns, pose in POSES.items()]
    executor = SingleThreadedExecutor(context=ros_context)
    try:
        for n in (*sims, node):
            executor.add_node(n)
        odoms = {ns: collect(node, Odometry, f'{ns}/odom', STATE) for ns in POSES}
        wait_for(lambda: all(len(v) >= 3 for v in odoms.values()), 15.0,
                 spin=lambda t: executor.spin_once(timeout_sec=t))
        assert [sim.get_fully_qualified_name() for sim in sims] == [
            '/robot1/diffdrive_sim', '/robot2/diffdrive_sim']
        for ns, pose in POSES.items():
            for msg in odoms[ns]:
                assert_allclose(adapters.odometry_to_pose(msg)[1], pose, rtol=0, atol=1e-12)
    finally:
        executor.shutdown()
        for sim in sims:
            sim.destroy_node()


def test_sim_endpoints_carry_no_qos_event_handlers(ros_context: Any) -> None:
    """The sim's endpoints have no QoS event waitables, its commands drain (the 1 kHz path).

    rclpy's defaults add two to every endpoint, each in every executor wait; only the
    ``/parameter_events`` publisher rclpy's Node makes itself keeps them.
    """
    sim = DiffDriveSim(context=ros_context, parameter_overrides=[
        Parameter('cmd_vel_stamped', value=False)])
    try:
        endpoints = [*sim.publishers, *sim.subscriptions]
        with_events = sorted(e.topic_name for e in endpoints if e.event_handlers)
        assert with_events == ['/parameter_events']
        assert sorted(e.topic_name for e in endpoints) == [
            '/cmd_vel', '/ground_truth', '/joint_states', '/odom', '/parameter_events',
            '/robot_description', '/tf', '/wheel_cmd', '/wheel_left/velocity',
            '/wheel_right/velocity']
        assert len(list(sim.waitables)) == 2
        # every command subscription also takes what is queued behind (a backlog in one cycle)
        drained = sorted(s.topic_name for s in sim.subscriptions
                         if s.callback.__qualname__ == 'draining_subscription.<locals>.on_message')
        assert drained == ['/cmd_vel', '/wheel_cmd', '/wheel_left/velocity',
                           '/wheel_right/velocity']
    finally:
        sim.destroy_node()
