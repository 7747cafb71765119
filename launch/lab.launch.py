"""The lab's scenarios on a ROS 2 install: ``ros2 launch planar_robot lab.launch.py``.

::

    ros2 launch planar_robot lab.launch.py scenario:=sensing
    ros2 launch planar_robot lab.launch.py scenario:=locomotion record:=true bag:=lab_bag
    ros2 launch planar_robot lab.launch.py scenario:=survey    # laser_sim, the robot driving

Reads the same files as ``lab_demo``, through the same ``planar_robot.lab.scenario``:
``share/planar_robot/config/<scenario>.yaml`` (its ``lab_scenario`` section lists the nodes,
the driver and its actions file) and ``config/robot.yaml``; every node gets
``[robot.yaml, <scenario>.yaml]`` as parameter files; the scenarios are the config files
that have a ``lab_scenario`` section. ``record:=true`` also runs ``bag_record -o <bag>``; the
driver (drive_script) then waits for two ``wheel_cmd`` subscribers (the simulator and the
recorder) so the bag has every command.

Written for real ROS installs (``launch`` and ``launch_ros`` are not in the pip world; use
``lab_demo`` there). The plan itself (``plan``) needs neither (only ``planar_robot``, for
the scenario files) and is importable anywhere.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from planar_robot.lab.scenario import Scenario, available

PACKAGE = 'planar_robot'
RECORDER = 'bag_record'


def plan(share: Path, scenario: str, record: bool = False, bag: str = '',
         actions_file: str = '') -> list[dict[str, Any]]:
    """The processes of ``scenario``: dicts with executable, parameters and arguments.

    Order: the recorder (if any), the scenario's nodes, then its driver (with its actions
    file, or ``actions_file``, and the subscribers to wait for).
    """
    config = share / 'config'
    names = available(config)
    if scenario not in names:
        raise ValueError(f"scenario must be one of {', '.join(names)}, got {scenario!r}")
    s = Scenario.load(config, scenario)
    params_files = [str(path) for path in s.params_files]
    processes: list[dict[str, Any]] = []
    if record:
        processes.append({'executable': RECORDER, 'parameters': [],
                          'arguments': ['-o', bag or f'lab_{scenario}']})
    for name in s.nodes:
        processes.append({'executable': name, 'parameters': list(params_files),
                          'arguments': []})
    if s.driver:
        overrides = s.driver_overrides(recorded=record, actions_file=actions_file or None)
        processes.append({'executable': s.driver, 'parameters': [*params_files, overrides],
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
    from ament_index_python.packages import get_package_share_directory
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    names = available(Path(get_package_share_directory(PACKAGE)) / 'config')
    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value=names[0], choices=list(names),
                              description='which lab scenario to run'),
        DeclareLaunchArgument('record', default_value='false', choices=['true', 'false'],
                              description='also record everything with bag_record'),
        DeclareLaunchArgument('bag', default_value='',
                              description='bag directory to create (default lab_<scenario>)'),
        DeclareLaunchArgument('actions_file', default_value='',
                              description="the driver's actions YAML (default: the scenario's)"),
        OpaqueFunction(function=_launch_processes),
    ])
