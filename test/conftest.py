"""The project's tests use the fixtures of its own pytest plugin, as a user's tests do.

The plugin ``planar_robot.testing.plugin`` (a ``pytest11`` entry point of the same name) is
loaded by pytest from the installed package (``make setup`` and ``source setup.bash``), as in
a user's package; it is not listed in ``pytest_plugins`` here. The plugin sets DDS's
environment only for the tests that use its fixtures; this project wants it for every test
(some make their own contexts and processes), so it is set here, before any test module loads.
"""

from __future__ import annotations

import os
import sys

import pytest

from planar_robot.processes import dds_env

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.update(dds_env())


def pytest_configure(config: pytest.Config) -> None:
    plugin = sys.modules.get('planar_robot.testing.plugin')
    if plugin is None or not config.pluginmanager.is_registered(plugin):
        raise pytest.UsageError(
            'the planar_robot pytest plugin is not loaded: run `make setup` and `source '
            'setup.bash` (with PYTEST_DISABLE_PLUGIN_AUTOLOAD set, add '
            '`-p planar_robot.testing.plugin`)')
    config.addinivalue_line('markers', 'slow: long-running (make reliability)')
    config.addinivalue_line(
        'markers', 'realtime: measures wall-clock rates or latency; `make test` runs these '
        'after the others, alone (not on xdist workers beside other tests)')
