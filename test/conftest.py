"""Shared pytest fixtures: loopback-only DDS, one private domain per test, real processes."""

from __future__ import annotations

import os

import pytest

from planar_robot.processes import dds_env

# DDS stays on loopback in every test run, before anything can import rclpy.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.update(dds_env())  # the package's quick-discovery profile, in-process too

# domain_id, ros_env, ros_context, node, spin, spawn
pytest_plugins = ['planar_robot.testing.fixtures']


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line('markers', 'slow: long-running (make reliability)')
