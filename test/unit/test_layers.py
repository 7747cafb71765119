"""The package's layers point down only, and every module says its one concern first."""

from __future__ import annotations

import ast
from pathlib import Path
import subprocess
import sys

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / 'planar_robot'
CORE, ROS, NODES, TOOLS = range(4)
LAYER_OF = {
    **dict.fromkeys(['_typing', 'se2', 'frames', 'kinematics', 'scan', 'projection', 'room',
                     'laser', 'cell_chains', 'drive_config', 'drive_model', 'drive_pieces',
                     'drift', 'robot_model', 'params_file', 'actions', 'occupancy', 'map_io',
                     'match_field', 'localization', 'sim_time', 'yaml_file', 'scan_chain'],
                    CORE),
    **dict.fromkeys(['adapters', 'msgfields', 'qos', 'graph', 'msgtypes', 'subscriptions',
                     'live', 'live_assets', 'live_logs', 'live_nodelay', 'shutdown'], ROS),
    'nodes': NODES,
    **dict.fromkeys(['bag', 'lab', 'testing', 'processes', 'domains', 'entry'], TOOLS),
}
"""Each top-level module or subpackage of ``planar_robot`` -> its layer (DESIGN.md)."""
NAMES = ('pure core', 'ROS layer', 'nodes', 'tools')
APART = {('bag', 'nodes'), ('nodes', 'bag')}
"""Tools that never import each other although the layers would allow it (DESIGN.md)."""
OFFLINE = ['planar_robot.lab.analysis', 'planar_robot.lab.bagdata', 'planar_robot.sim_time']
"""Offline analysis: numbers and figures from a bag, without rclpy."""
ROS_MODULES = ('rclpy', 'rosidl_runtime_py', 'std_msgs', 'geometry_msgs', 'nav_msgs',
               'sensor_msgs', 'builtin_interfaces')


def modules() -> list[Path]:
    """Every module of the package."""
    return sorted(PACKAGE.rglob('*.py'))


def unit(path: Path) -> str:
    """The top-level module or subpackage ``path`` belongs to (``nodes``, ``se2``)."""
    return path.relative_to(PACKAGE).parts[0].removesuffix('.py')


def package_imports(path: Path) -> set[str]:
    """The ``planar_robot`` units ``path`` imports (top level or inside functions)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
            if node.module == 'planar_robot':
                names = [f'planar_robot.{alias.name}' for alias in node.names]
        found |= {n.split('.')[1] for n in names
                  if n.startswith('planar_robot.') and n.count('.') >= 1}
    return found


def test_every_module_has_a_layer() -> None:
    units = {unit(p) for p in modules()} - {'__init__'}
    assert units - LAYER_OF.keys() == set(), 'a new module needs its layer in LAYER_OF'


@pytest.mark.parametrize('path', modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_point_down(path: Path) -> None:
    own = unit(path)
    if own not in LAYER_OF:  # __init__, or a new module (test_every_module_has_a_layer fails)
        return
    bad = [f'{other} ({NAMES[LAYER_OF[other]]})' for other in sorted(package_imports(path))
           if other in LAYER_OF and (LAYER_OF[other] > LAYER_OF[own] or (own, other) in APART)]
    assert bad == [], f'{own} ({NAMES[LAYER_OF[own]]}) imports {bad}'


def test_the_scan_finds_imports() -> None:
    assert package_imports(PACKAGE / 'nodes' / 'diffdrive_sim.py') >= {'nodes', 'qos'}


@pytest.mark.parametrize('module', OFFLINE)
def test_offline_analysis_loads_no_rclpy(module: str) -> None:
    code = (f'import sys, {module}; '
            f"bad = sorted({{m for m in sys.modules if m.split('.')[0] in {ROS_MODULES!r}}}); "
            'print(bad); sys.exit(1 if bad else 0)')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr


def docstring_problems(path: Path) -> list[str]:
    """Two bare strings in a row (a docstring that lost its place), or a module without one."""
    tree = ast.parse(path.read_text())
    problems = [] if ast.get_docstring(tree) else ['no module docstring']
    for node in ast.walk(tree):
        body = getattr(node, 'body', None)
        if not isinstance(body, list):
            continue
        for first, second in zip(body, body[1:]):
            if all(isinstance(s, ast.Expr) and isinstance(s.value, ast.Constant)
                   and isinstance(s.value.value, str) for s in (first, second)):
                problems.append(f'line {second.lineno}: a second bare string in a row')
    return problems


@pytest.mark.parametrize('path', modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_docstrings_are_in_place(path: Path) -> None:
    if path.name == '__init__.py' and not path.read_text().strip():
        return
    assert docstring_problems(path) == []


def test_the_docstring_check_finds_two_strings_in_a_row(tmp_path: Path) -> None:
    bad = tmp_path / 'bad.py'
    bad.write_text('"""Module."""\n\nA = 1\n"""A."""\n"""B."""\n')
    assert docstring_problems(bad) == ['line 5: a second bare string in a row']
