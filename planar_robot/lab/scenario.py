"""Lab scenarios as their config files describe them (no ROS: PyYAML only).

A scenario is ``<config>/<name>.yaml``, a ROS parameters file whose ``lab_scenario`` section
(no node has that name) says what makes the scenario::

    lab_scenario:
      ros__parameters:
        description: what happens      # one line (default: the name)
        order: 2                       # place in lab_demo's run of all scenarios (default 100)
        nodes: [diffdrive_sim]         # executables, started in this order (required)
        topics: [/odom, /tf]           # the recorder subscribes to these before it starts
        driver: drive_script           # started last, once the rest are up ('' or absent: none)
        actions_file: lab_actions.yaml # the driver's actions, relative to <config> (with a driver)
        settle: 0.5                    # s of odometry kept after the driver finishes
        min_clouds: 10                 # or: record until this many clouds are published
        analyses: [locomotion]         # what lab_demo computes (lab.analysis.ANALYSES)
        figure_prefix: survey_         # put before its figures' file names (default '')

A scenario ends when its driver has finished (plus ``settle``) and ``min_clouds`` clouds have
been published; it needs at least one of the two.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import os
from pathlib import Path
from typing import Any

from planar_robot import PACKAGE, params_file
from planar_robot.lab.errors import ScenarioError

__all__ = ['ROBOT_FILE', 'SECTION', 'Scenario', 'available', 'default_config_dir',
           'share_dir']

SECTION = 'lab_scenario'
ROBOT_FILE = 'robot.yaml'
DEFAULT_ORDER = 100
KEYS = ('description', 'order', 'nodes', 'topics', 'driver', 'actions_file', 'settle',
        'min_clouds', 'analyses', 'figure_prefix')
"""The keys of a ``lab_scenario`` section; any other is refused (a typo would be ignored)."""


def share_dir() -> Path:
    """The installed ``share/planar_robot``; ``ScenarioError`` if not installed."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        return Path(get_package_share_directory(PACKAGE))
    except PackageNotFoundError:
        raise ScenarioError(f'{PACKAGE} is not installed: run `make setup` and '
                            '`source setup.bash`') from None


def default_config_dir() -> Path:
    """``share/planar_robot/config`` of the installed package."""
    return share_dir() / 'config'


@dataclass(frozen=True)
class Scenario:
    """One scenario: its files and its ``lab_scenario`` section, checked."""

    name: str
    params_file: Path
    robot_file: Path
    """``<config>/robot.yaml``: parameters every node shares (geometry)."""
    description: str
    nodes: tuple[str, ...]
    topics: tuple[str, ...]
    driver: str
    """'' when nothing drives the robot."""
    actions_file: Path | None
    settle: float
    min_clouds: int
    analyses: tuple[str, ...]
    order: int = DEFAULT_ORDER
    figure_prefix: str = ''

    @classmethod
    def load(cls, config_dir: str | os.PathLike[str], name: str) -> Scenario:
        """Read and check ``<config_dir>/<name>.yaml``; ``ScenarioError`` names file and key."""
        config = Path(config_dir)
        path = config / f'{name}.yaml'
        robot = config / ROBOT_FILE
        for f in (path, robot):
            if not f.is_file():
                raise ScenarioError(f'{f}: no such file (run `make setup`)')
        section = _section(path)
        if section is None:
            raise ScenarioError(f'{path}: no {SECTION}.ros__parameters section: not a scenario')
        return cls._from_section(name, path, robot, section)

    @classmethod
    def _from_section(cls, name: str, path: Path, robot: Path,
                      p: dict[str, Any]) -> Scenario:
        where = f'{path}: {SECTION}.ros__parameters'
        unknown = sorted(set(p) - set(KEYS))
        if unknown:
            raise ScenarioError(f'{where}: unknown key(s) {", ".join(unknown)} '
                                f'(known: {", ".join(KEYS)})')
        nodes = _names(p, 'nodes', where)
        if not nodes:
            raise ScenarioError(f'{where}.nodes: missing or empty (the executables to start)')
        topics = _names(p, 'topics', where)
        bad = [t for t in topics if not t.startswith('/')]
        if bad:
            raise ScenarioError(f'{where}.topics: names must be absolute (/odom), got {bad}')
        driver = p.get('driver') or ''
        if not isinstance(driver, str):
            raise ScenarioError(f"{where}.driver: an executable name or '', got {driver!r}")
        actions_file = None
        if driver:
            given = p.get('actions_file')
            if not isinstance(given, str) or not given:
                raise ScenarioError(f"{where}.actions_file: missing (the driver's actions, "
                                    f'relative to {path.parent})')
            actions_file = path.parent / given
            if not actions_file.is_file():
                raise ScenarioError(f'{where}.actions_file: {actions_file}: no such file')
        elif 'actions_file' in p:
            raise ScenarioError(f'{where}.actions_file: given without a driver')
        settle = _number(p, 'settle', where, 0.0)
        min_clouds = _number(p, 'min_clouds', where, 0, integer=True)
        if not driver and not min_clouds:
            raise ScenarioError(f'{where}: nothing says when it ends: set a driver or '
                                'min_clouds')
        prefix = p.get('figure_prefix', '')
        if not isinstance(prefix, str) or not all(c.isalnum() or c in '_-' for c in prefix):
            raise ScenarioError(f'{where}.figure_prefix: letters, digits, _ and - only, '
                                f'got {prefix!r}')
        return cls(name=name, params_file=path, robot_file=robot,
                   description=str(p.get('description') or name), nodes=nodes,
                   topics=topics, driver=driver, actions_file=actions_file,
                   settle=float(settle), min_clouds=int(min_clouds),
                   analyses=_names(p, 'analyses', where),
                   order=int(_number(p, 'order', where, DEFAULT_ORDER, integer=True)),
                   figure_prefix=prefix)

    @property
    def params_files(self) -> tuple[Path, Path]:
        """Every node's parameter files, in order: ``robot.yaml``, then the scenario's."""
        return (self.robot_file, self.params_file)

    def node_params(self, node: str) -> dict[str, Any]:
        """Parameters of ``node`` from robot.yaml then this file (later entries win)."""
        params: dict[str, Any] = {}
        for path in self.params_files:
            params.update(params_file.node_params(path, node))
        return params

    def ros_args(self) -> list[str]:
        """``--ros-args --params-file robot.yaml --params-file <name>.yaml``."""
        out = ['--ros-args']
        for path in self.params_files:
            out += ['--params-file', str(path)]
        return out

    def driver_overrides(self, recorded: bool,
                         actions_file: str | os.PathLike[str] | None = None) -> dict[str, Any]:
        """The driver's parameters on top of the files: its actions, whom to wait for.

        It waits for the simulator and, ``recorded``, the recorder (the bag has every command).
        """
        if not self.driver:
            raise ScenarioError(f'{self.params_file}: scenario {self.name!r} has no driver')
        return {'actions_file': str(actions_file or self.actions_file),
                'min_subscribers': 2 if recorded else 1}


def _section(path: Path) -> dict[str, Any] | None:
    """The ``lab_scenario`` parameters of ``path``; ``ScenarioError`` if it cannot be read."""
    try:
        return params_file.sections(params_file.read(path)).get(SECTION)
    except params_file.ParamsFileError as exc:
        raise ScenarioError(str(exc)) from None


def _names(p: dict[str, Any], key: str, where: str) -> tuple[str, ...]:
    value = p.get(key) or []
    if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
        raise ScenarioError(f'{where}.{key}: a list of names, got {value!r}')
    return tuple(value)


def _number(p: dict[str, Any], key: str, where: str, default: float,
            integer: bool = False) -> float:
    value = p.get(key, default)
    kinds = (int,) if integer else (int, float)
    if isinstance(value, bool) or not isinstance(value, kinds) or not math.isfinite(value) \
            or value < 0:
        kind = 'an integer' if integer else 'a number'
        raise ScenarioError(f'{where}.{key}: {kind} >= 0, got {value!r}')
    return value


def available(config_dir: str | os.PathLike[str]) -> tuple[str, ...]:
    """The scenarios in ``config_dir``, by ``order`` then name; ``ScenarioError``: none, bad."""
    config = Path(config_dir)
    found: list[tuple[int, str]] = []
    for path in sorted(config.glob('*.yaml')):
        if _section(path) is not None:
            found.append((Scenario.load(config, path.stem).order, path.stem))
    if not found:
        raise ScenarioError(f'{config}: no scenario files (none has a {SECTION} section)')
    return tuple(name for _, name in sorted(found))
