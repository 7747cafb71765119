"""The lab's scenarios on a ROS 2 install: ``ros2 launch planar_robot lab.launch.py``.

::

    ros2 launch planar_robot lab.launch.py scenario:=sensing
    ros2 launch planar_robot lab.launch.py scenario:=locomotion record:=true bag:=lab_bag
    ros2 launch planar_robot lab.launch.py scenario:=survey    # laser_sim, the robot driving
    ros2 launch planar_robot lab.launch.py scenario:=locomotion robots:=2 record:=true
    ros2 launch planar_robot lab.launch.py scenario:=locomotion keep_alive:=true

Reads the same files as ``lab_demo``, through the same ``planar_robot.lab.scenario``:
``share/planar_robot/config/<scenario>.yaml`` (its ``lab_scenario`` section lists the nodes,
the driver and its actions file) and ``config/robot.yaml``; every node gets
``[robot.yaml, <scenario>.yaml]`` as parameter files; the scenarios are the config files
that have a ``lab_scenario`` section. ``record:=true`` also runs ``bag_record -o <bag>``; the
driver (drive_script) then waits for two ``wheel_cmd`` subscribers (the simulator and the
recorder) so the bag has every command. ``robots:=N`` starts N robots as ``lab_demo --robots N``
does (``planar_robot.lab.fleet``): robot k's nodes in namespace ``/robot<k>`` with
``frame_prefix:=robot<k>/``, 1 m left of robot k - 1, even robots driving the actions
mirrored (written to a temporary folder, made once the arguments are valid and removed when
the launch ends); each node gets its parameters as one dictionary (the scenario's for it plus
the robot's), since a namespaced node does not match the scenario file's ``<node>:``
sections; the drivers all start at one ``start_at`` (a whole second, ``start_after`` s after
the launch; by default ``fleet_start_at``'s estimate of the start-up), so the robots drive in
step and finish together. A driver not ready by then warns and starts on its own: on a slow
or busy computer, give ``start_after:=20`` or more.

A scenario with a driver ends as ``lab_demo``'s does: ``settle`` s after the last driver has
exited, the launch shuts down (every node gets SIGINT; the recorder finishes its bag).
``keep_alive:=true`` keeps every node running until Ctrl-C instead (to drive on by hand, or
look around in RViz or Foxglove); a scenario without a driver (sensing) always does. The
recorder runs without a pseudo-terminal, so its progress is a plain line every few seconds
(``bag_record --status-interval``) in launch's output, not a line rewritten in place.

Written for real ROS installs (``launch`` and ``launch_ros`` are not in the pip world; use
``lab_demo`` there). The plan itself (``plan``) needs neither (only ``planar_robot``, for
the scenario files) and is importable anywhere.
"""

from __future__ import annotations

from collections.abc import Callable
import math
from pathlib import Path
import shutil
import tempfile
import time
from typing import Any

from planar_robot import PACKAGE
from planar_robot.actions import load_actions, write_actions
from planar_robot.lab.fleet import fleet, node_parameters
from planar_robot.lab.scenario import Scenario, available

RECORDER = 'bag_record'
START_LEAD_S = 3.0
START_PER_PROCESS_S = 1.0
"""By default several robots' drivers start ``START_LEAD_S`` plus this per process after the
launch (``fleet_start_at``): the processes' start and discovery on a computer that is not
busy with other work. A driver ready later than that warns and starts on its own
(drive_script's ``start_at``)."""
WORK_PREFIX = 'lab_launch_'
"""The temporary folder of the mirrored robots' actions (removed when the launch ends)."""


def fleet_start_at(now_s: float, processes: int, after: float | None = None) -> float:
    """The whole second (wall clock, s) at which several robots' drivers start.

    ``after`` s after ``now_s`` (None: the default lead for ``processes`` processes), rounded up.
    """
    if after is None:
        after = START_LEAD_S + START_PER_PROCESS_S * processes
    return float(math.ceil(now_s + after))


def end_after(share: Path, scenario: str) -> float | None:
    """When the launch ends: ``settle`` s after the last driver's exit (None: no driver)."""
    s = Scenario.load(share / 'config', scenario)
    return s.settle if s.driver else None


def _step(executable: str, namespace: str, parameters: list[Any], role: str,
          arguments: list[str] | None = None) -> dict[str, Any]:
    """One process of the plan; only the recorder runs without a pseudo-terminal."""
    return {'executable': executable, 'namespace': namespace, 'parameters': parameters,
            'arguments': arguments or [], 'role': role, 'emulate_tty': role != 'recorder'}


def plan(share: Path, scenario: str, record: bool = False, bag: str = '',
         actions_file: str = '', robots: int = 1,
         work_dir: Path | Callable[[], Path] | None = None,
         now: Callable[[], float] = time.time,
         start_after: float | None = None) -> list[dict[str, Any]]:
    """The processes of ``scenario``, as dicts.

    Each has executable, namespace, parameters, arguments, role (recorder, node or driver)
    and emulate_tty (all but the recorder).

    Order: the recorder (if any), then each robot's nodes and its driver (with its actions
    file, or ``actions_file``, and the subscribers to wait for). One robot: namespace '' and
    the scenario's files; several: ``/robot<k>`` and one dictionary each, the mirrored
    robots' actions written to ``work_dir`` (a folder, or a function that makes one: called
    only when the arguments are valid and a folder is needed), every driver with one
    ``start_at`` (``fleet_start_at`` from ``now()`` and ``start_after``).
    """
    config = share / 'config'
    names = available(config)
    if scenario not in names:
        raise ValueError(f"scenario must be one of {', '.join(names)}, got {scenario!r}")
    s = Scenario.load(config, scenario)
    fleet_ = fleet(s, robots)  # validates robots
    if start_after is not None and not (math.isfinite(start_after) and start_after >= 0):
        raise ValueError(f'start_after must be a number of seconds >= 0, got {start_after!r}')
    params_files = [str(path) for path in s.params_files]
    processes: list[dict[str, Any]] = []
    if record:
        processes.append(_step(RECORDER, '', [], 'recorder', ['-o', bag or f'lab_{scenario}']))
    if len(fleet_) == 1:
        for name in s.nodes:
            processes.append(_step(name, '', list(params_files), 'node'))
        if s.driver:
            overrides = s.driver_overrides(recorded=record, actions_file=actions_file or None)
            processes.append(_step(s.driver, '', [*params_files, overrides], 'driver'))
        return processes
    if s.driver and work_dir is None:
        raise ValueError('several robots that drive need a work_dir for their actions')
    folder: Path | None = None
    for robot in fleet_:
        for name in s.nodes:
            processes.append(_step(name, robot.namespace, [node_parameters(s, robot, name)],
                                   'node'))
        if s.driver:
            assert work_dir is not None and s.actions_file is not None
            own = actions_file or str(s.actions_file)
            if robot.mirrored:
                mirrored = robot.actions(load_actions(own))  # a bad file: no folder made
                if folder is None:
                    folder = work_dir() if callable(work_dir) else work_dir
                own = str(write_actions(folder / f'{scenario}_{robot.name}_actions.yaml',
                                        mirrored,
                                        f'{own}, left and right wheels swapped (mirrored)'))
            overrides = s.driver_overrides(recorded=record, actions_file=own)
            processes.append(_step(s.driver, robot.namespace,
                                   [node_parameters(s, robot, s.driver, overrides)], 'driver'))
    if s.driver:
        start_at = fleet_start_at(now(), len(processes), start_after)
        for step in processes:
            if step['role'] == 'driver':
                step['parameters'][0]['start_at'] = start_at
    return processes


def _launch_processes(context: Any) -> list[Any]:
    from ament_index_python.packages import get_package_share_directory
    from launch.actions import EmitEvent, LogInfo, RegisterEventHandler, TimerAction
    from launch.event_handlers import OnProcessExit, OnShutdown
    from launch.events import Shutdown
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    share = Path(get_package_share_directory(PACKAGE))
    try:
        robots = int(arg('robots'))
    except ValueError:
        raise ValueError(f"robots must be an integer, got {arg('robots')!r}") from None
    made: list[Path] = []

    def work_dir() -> Path:
        made.append(Path(tempfile.mkdtemp(prefix=WORK_PREFIX)))
        return made[-1]

    try:
        start_after = float(arg('start_after')) if arg('start_after') else None
    except ValueError:
        raise ValueError(f"start_after must be a number of seconds, got {arg('start_after')!r}"
                         ) from None
    steps = plan(share, arg('scenario'), arg('record').lower() in ('true', '1', 'yes'),
                 arg('bag'), arg('actions_file'), robots, work_dir, start_after=start_after)
    nodes = [Node(package=PACKAGE, executable=step['executable'],
                  namespace=step['namespace'] or None,
                  parameters=step['parameters'] or None, arguments=step['arguments'],
                  output='screen', emulate_tty=step['emulate_tty'])
             for step in steps]
    actions: list[Any] = list(nodes)
    if made:
        def remove(event: Any, context: Any) -> list[Any] | None:
            left = []
            for path in made:  # ours: the mirrored robots' actions, read at their start
                try:
                    shutil.rmtree(path)
                except OSError as exc:
                    left.append(f'{path}: {exc}')
            return [LogInfo(msg=f'could not remove {"; ".join(left)}')] if left else None

        actions.append(RegisterEventHandler(OnShutdown(on_shutdown=remove)))
    settle = end_after(share, arg('scenario'))
    if settle is None or arg('keep_alive').lower() in ('true', '1', 'yes'):
        return actions
    drivers = [n for n, step in zip(nodes, steps) if step['role'] == 'driver']
    exits: list[str] = []

    def on_exit(event: Any, context: Any) -> list[Any] | None:
        exits.append(f'{event.action.name} exited with status {event.returncode}')
        if len(exits) < len(drivers):
            return None
        reason = f'scenario done: {"; ".join(exits)}, then {settle:g} s of settle'
        return [LogInfo(msg=f'{"; ".join(exits)}: ending in {settle:g} s '
                            '(keep_alive:=true keeps the nodes running)'),
                TimerAction(period=settle, actions=[EmitEvent(event=Shutdown(reason=reason))])]

    actions += [RegisterEventHandler(OnProcessExit(target_action=d, on_exit=on_exit))
                for d in drivers]
    return actions


def generate_launch_description() -> Any:
    """Launch arguments ``scenario``, ``record``, ``bag``, ``actions_file``, ``robots``, ..."""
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
        DeclareLaunchArgument('start_after', default_value='',
                              description='several robots: their drivers start this many s '
                                          'after the launch, on one stamp (default: 3 s + '
                                          '1 s per process)'),
        DeclareLaunchArgument('keep_alive', default_value='false', choices=['true', 'false'],
                              description='keep every node running after the scenario is done '
                                          '(until Ctrl-C); false: end settle s after the '
                                          'drivers'),
        OpaqueFunction(function=_launch_processes),
    ])
