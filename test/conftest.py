"""Shared pytest fixtures: loopback-only DDS, one private domain per test, real processes."""

from __future__ import annotations

import os

# DDS stays on loopback in every test run, before anything can import rclpy.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

import pytest  # noqa: E402

from planar_robot.testing.fixtures import (  # noqa: E402, F401
    domain_id,
    node,
    ros_context,
    ros_env,
    spawn,
)


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line('markers', 'slow: long-running (make reliability)')
