"""The lab's scenarios on a ROS 2 install: ``ros2 launch planar_robot lab.launch.py``.

::

    ros2 launch planar_robot lab.launch.py scenario:=sensing
    ros2 launch planar_robot lab.launch.py scenario:=locomotion record:=true bag:=lab_bag

Reads the same files as ``lab_demo``: ``share/planar_robot/config/<scenario>.yaml`` (its
``lab_scenario`` section lists the nodes and the driver) and ``config/robot.yaml``; every
node gets ``[robot.yaml, <scenario>.yaml]`` as parameter files. ``record:=true`` also runs
``bag_record -o <bag>``; the driver (drive_script) then waits for two ``wheel_cmd``
subscribers (the simulator and the recorder) so the bag has every command.

Written for real ROS installs (``launch`` and ``launch_ros`` are not in the pip world; use
``lab_demo`` there). The plan itself (``plan``) needs neither and is importable anywhere.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

PACKAGE = 'planar_robot'
SCENARIOS = ('sensing', 'locomotion')
RECORDER = 'bag_record'


def _section(path: Path, node: str) -> dict[str, Any]:
    doc = yaml.safe_load(path.read_text(encoding='utf-8')) or {}
    return (doc.get(node) or {}).get('ros__parameters') or {}


def plan(share: Path, scenario: str, record: bool = False, bag: str = '',
         actions_file: str = '') -> list[dict[str, Any]]:
    """The processes of ``scenario``: dicts with executable, parameters and arguments.

    Order: the recorder (if any), the scenario's nodes, then its driver.
    """
    if scenario not in SCENARIOS:
        raise ValueError(f"scenario must be one of {', '.join(SCENARIOS)}, got {scenario!r}")
    config = share / 'config'
    params_files = [str(config / 'robot.yaml'), str(config / f'{scenario}.yaml')]
    for path in params_files:
        if not Path(path).is_file():
            raise FileNotFoundError(f'{path}: no such file (build and install {PACKAGE})')
    section = _section(Path(params_files[1]), 'lab_scenario')
    processes: list[dict[str, Any]] = []
    if record:
        processes.append({'executable': RECORDER, 'parameters': [],
                          'arguments': ['-o', bag or f'lab_{scenario}']})
    for name in section.get('nodes') or []:
        processes.append({'executable': str(name), 'parameters': list(params_files),
                          'arguments': []})
    driver = str(section.get('driver') or '')
    if driver:
        overrides: dict[str, Any] = {'min_subscribers': 2 if record else 1}
        if actions_file:
            overrides['actions_file'] = actions_file
        processes.append({'executable': driver, 'parameters': [*params_files, overrides],
                          'arguments': []})
    return processes


def _launch_processes(context: Any) -> list[Any]:
    from ament_index_python.packages import get_package_share_directory
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    share = Path(get_package_share_directory(PACKAGE))
    steps = plan(share, arg('scenario'), arg('record').lower() in ('true', '1', 'yes'),
                 arg('bag'), arg('actions_file'))
    return [Node(package=PACKAGE, executable=step['executable'],
                 parameters=step['parameters'] or None, arguments=step['arguments'],
                 output='screen', emulate_tty=True)
            for step in steps]


def generate_launch_description() -> Any:
    """Launch arguments ``scenario``, ``record``, ``bag``, ``actions_file``; the processes."""
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value='sensing', choices=list(SCENARIOS),
                              description='which lab scenario to run'),
        DeclareLaunchArgument('record', default_value='false', choices=['true', 'false'],
                              description='also record everything with bag_record'),
        DeclareLaunchArgument('bag', default_value='',
                              description='bag directory to create (default lab_<scenario>)'),
        DeclareLaunchArgument('actions_file', default_value='',
                              description="drive_script's actions YAML (default: the lab's)"),
        OpaqueFunction(function=_launch_processes),
    ])
