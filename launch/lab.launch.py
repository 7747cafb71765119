"""The lab's scenarios on a ROS 2 install: ``ros2 launch planar_robot lab.launch.py``.

::

    ros2 launch planar_robot lab.launch.py scenario:=sensing
    ros2 launch planar_robot lab.launch.py scenario:=locomotion record:=true bag:=lab_bag
    ros2 launch planar_robot lab.launch.py scenario:=survey    # laser_sim, the robot driving
    ros2 launch planar_robot lab.launch.py scenario:=locomotion robots:=2 record:=true

Reads the same files as ``lab_demo``, through the same ``planar_robot.lab.scenario``:
``share/planar_robot/config/<scenario>.yaml`` (its ``lab_scenario`` section lists the nodes,
the driver and its actions file) and ``config/robot.yaml``; every node gets
``[robot.yaml, <scenario>.yaml]`` as parameter files; the scenarios are the config files
that have a ``lab_scenario`` section. ``record:=true`` also runs ``bag_record -o <bag>``; the
driver (drive_script) then waits for two ``wheel_cmd`` subscribers (the simulator and the
recorder) so the bag has every command. ``robots:=N`` starts N robots as ``lab_demo --robots N``
does (``planar_robot.lab.fleet``): robot k's nodes in namespace ``/robot<k>`` with
``frame_prefix:=robot<k>/``, 1 m left of robot k - 1, even robots driving the actions
mirrored (written to a temporary folder); each node gets its parameters as one dictionary
(the scenario's for it plus the robot's), since a namespaced node does not match the
scenario file's ``<node>:`` sections.

Written for real ROS installs (``launch`` and ``launch_ros`` are not in the pip world; use
``lab_demo`` there). The plan itself (``plan``) needs neither (only ``planar_robot``, for
the scenario files) and is importable anywhere.
"""

from __future__ import annotations

from pathlib import Path
import tempfile
from typing import Any

from planar_robot.actions import load_actions, write_actions
from planar_robot.lab.fleet import fleet, node_parameters
from planar_robot.lab.scenario import Scenario, available

PACKAGE = 'planar_robot'
RECORDER = 'bag_record'


def plan(share: Path, scenario: str, record: bool = False, bag: str = '',
         actions_file: str = '', robots: int = 1,
         work_dir: Path | None = None) -> list[dict[str, Any]]:
    """The processes of ``scenario``: dicts with executable, namespace, parameters, arguments.

    Order: the recorder (if any), then each robot's nodes and its driver (with its actions
    file, or ``actions_file``, and the subscribers to wait for). One robot: namespace '' and
    the scenario's files; several: ``/robot<k>`` and one dictionary each, the mirrored
    robots' actions written to ``work_dir``.
    """
    config = share / 'config'
    names = available(config)
    if scenario not in names:
        raise ValueError(f"scenario must be one of {', '.join(names)}, got {scenario!r}")
    s = Scenario.load(config, scenario)
    params_files = [str(path) for path in s.params_files]
    processes: list[dict[str, Any]] = []
    if record:
        processes.append({'executable': RECORDER, 'namespace': '', 'parameters': [],
                          'arguments': ['-o', bag or f'lab_{scenario}']})
    fleet_ = fleet(s, robots)
    if len(fleet_) == 1:
        for name in s.nodes:
            processes.append({'executable': name, 'namespace': '',
                              'parameters': list(params_files), 'arguments': []})
        if s.driver:
            overrides = s.driver_overrides(recorded=record, actions_file=actions_file or None)
            processes.append({'executable': s.driver, 'namespace': '',
                              'parameters': [*params_files, overrides], 'arguments': []})
        return processes
    if s.driver and work_dir is None:
        raise ValueError('several robots that drive need a work_dir for their actions')
    for robot in fleet_:
        for name in s.nodes:
            processes.append({'executable': name, 'namespace': robot.namespace,
                              'parameters': [node_parameters(s, robot, name)], 'arguments': []})
        if s.driver:
            assert work_dir is not None and s.actions_file is not None
            own = actions_file or str(s.actions_file)
            if robot.mirrored:
                own = str(write_actions(work_dir / f'{scenario}_{robot.name}_actions.yaml',
                                        robot.actions(load_actions(own)),
                                        f'{own}, left and right wheels swapped (mirrored)'))
            overrides = s.driver_overrides(recorded=record, actions_file=own)
            processes.append({'executable': s.driver, 'namespace': robot.namespace,
                              'parameters': [node_parameters(s, robot, s.driver, overrides)],
                              'arguments': []})
    return processes


def _launch_processes(context: Any) -> list[Any]:
    from ament_index_python.packages import get_package_share_directory
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    share = Path(get_package_share_directory(PACKAGE))
    try:
        robots = int(arg('robots'))
    except ValueError:
        raise ValueError(f"robots must be an integer, got {arg('robots')!r}") from None
    steps = plan(share, arg('scenario'), arg('record').lower() in ('true', '1', 'yes'),
                 arg('bag'), arg('actions_file'), robots,
                 Path(tempfile.mkdtemp(prefix='lab_launch_')) if robots > 1 else None)
    return [Node(package=PACKAGE, executable=step['executable'],
                 namespace=step['namespace'] or None,
                 parameters=step['parameters'] or None, arguments=step['arguments'],
                 output='screen', emulate_tty=True)
            for step in steps]


def generate_launch_description() -> Any:
    """Launch arguments ``scenario``, ``record``, ``bag``, ``actions_file``, ``robots``."""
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
        DeclareLaunchArgument('robots', default_value='1',
                              description='robots (1..8): robot k in /robot<k>, frames '
                                          'robot<k>/*, 1 m left of robot k-1'),
        OpaqueFunction(function=_launch_processes),
    ])
