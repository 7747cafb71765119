"""Console entry points: a missing Python dependency is one line, not a traceback.

Each tool is imported when it runs, so a missing package is named with the command that
installs it (README, "In a ROS 2 Jazzy workspace").
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import functools
import importlib
import os
import sys

from planar_robot import PACKAGE

__all__ = ['BLAS_THREADS', 'EXIT_MISSING', 'GENERATOR', 'MISSING_HINT', 'run_main',
           'split_ros_args']

BLAS_THREADS = {'OPENBLAS_NUM_THREADS': '1'}
"""Set before numpy is imported unless set: a thread pool only slows the start (small arrays)."""

GENERATOR = 'rosidl_generator_py.generate_py_impl'
"""The message code generator, which ``rosidl_generator_py``'s ``__init__`` imports unless it
cannot; a tool never generates code. A workaround: it goes with ``_import_without_generator``
once the import is lazy (docs/performance.md)."""

EXIT_MISSING = 2
"""Exit status of a tool that cannot start: a Python package it needs is missing."""

PIP = 'pip install -r {requirements}'
ROSDEP = 'rosdep install --from-paths src --ignore-src -y'
MISSING_HINT = {
    'mcap': ('mcap', PIP), 'rosbags': ('rosbags', PIP), 'zstandard': ('zstandard', PIP),
    'lz4': ('lz4', PIP), 'ruamel': ('ruamel.yaml', PIP), 'foxglove': ('foxglove-sdk', PIP),
    'numpy': ('numpy', ROSDEP), 'yaml': ('PyYAML', ROSDEP),
    'matplotlib': ('matplotlib', ROSDEP), 'PIL': ('Pillow', ROSDEP),
    'tf2_msgs': ('tf2_msgs', f'{ROSDEP} (pip world: make setup builds it)'),
}
"""Top-level import name -> (package, the command that installs it)."""


def run_main(module: str, prog: str, function: str = 'main') -> int:
    """Import ``module`` (after ``BLAS_THREADS``, without ``GENERATOR``); ``module.function()``."""
    for name, value in BLAS_THREADS.items():
        os.environ.setdefault(name, value)
    _import_without_generator()
    try:
        main: Callable[[], int | None] = getattr(importlib.import_module(module), function)
    except ModuleNotFoundError as exc:
        top = (exc.name or '').split('.')[0]
        if top not in MISSING_HINT:
            raise
        package, command = MISSING_HINT[top]
        command = command.format(requirements=_requirements_file())
        print(f"{prog}: error: the Python package '{package}' is not installed "
              f'(needed by {module}); install it with: {command}', file=sys.stderr)
        return EXIT_MISSING
    return int(main() or 0)


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """A CLI's own arguments and its ``--ros-args ...`` tail (without loading rclpy)."""
    argv = list(argv)
    if '--ros-args' not in argv:
        return argv, []
    i = argv.index('--ros-args')
    return argv[:i], argv[i:]


def _import_without_generator() -> None:
    """Import ``rosidl_generator_py`` with its ``GENERATOR`` blocked, then lift the block."""
    if 'rosidl_generator_py' in sys.modules or GENERATOR in sys.modules:
        return
    sys.modules[GENERATOR] = None  # type: ignore[assignment]  # an import of it: ImportError
    try:
        importlib.import_module('rosidl_generator_py')
    except ImportError:
        pass
    finally:
        del sys.modules[GENERATOR]


def _requirements_file() -> str:
    """The installed ``requirements-workspace.txt`` (its source-tree name if not installed)."""
    try:
        from ament_index_python.packages import get_package_share_directory

        return f'{get_package_share_directory(PACKAGE)}/requirements-workspace.txt'
    except (ImportError, LookupError):
        return 'requirements-workspace.txt'


def _tool(module: str, prog: str) -> Callable[[], int]:
    return functools.partial(run_main, module, prog)


diffdrive_sim = _tool('planar_robot.nodes.diffdrive_sim', 'diffdrive_sim')
drive_script = _tool('planar_robot.nodes.drive_script', 'drive_script')
scan_replayer = _tool('planar_robot.nodes.scan_replayer', 'scan_replayer')
laser_sim = _tool('planar_robot.nodes.laser_sim', 'laser_sim')
sim_clock = _tool('planar_robot.nodes.sim_clock', 'sim_clock')
scan_to_world = _tool('planar_robot.nodes.scan_to_world', 'scan_to_world')
scan_to_map = _tool('planar_robot.nodes.scan_to_map', 'scan_to_map')
localizer = _tool('planar_robot.nodes.localizer', 'localizer')
foxglove_server = _tool('planar_robot.nodes.foxglove_server', 'foxglove_server')
bag_record = _tool('planar_robot.bag.record_cli', 'bag_record')
bag_play = _tool('planar_robot.bag.play_cli', 'bag_play')
bag_info = _tool('planar_robot.bag.info_cli', 'bag_info')
bag_repair = _tool('planar_robot.bag.repair_cli', 'bag_repair')
plot_bag = _tool('planar_robot.lab.plot_bag', 'plot_bag')
lab_demo = _tool('planar_robot.lab.demo', 'lab_demo')
