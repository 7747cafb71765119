"""The pure core imports numpy and the standard library only: no ROS anywhere."""

from __future__ import annotations

import ast
from pathlib import Path
import subprocess
import sys

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / 'planar_robot'
CORE = ['_typing', 'se2', 'frames', 'kinematics', 'scan', 'projection', 'room', 'laser',
        'drive_config', 'drive_model', 'drive_pieces', 'drift', 'params_file', 'actions',
        'occupancy', 'cell_chains', 'robot_model', 'map_io', 'match_field', 'localization',
        'yaml_file']
ALLOWED = {'numpy', 'planar_robot', '__future__'} | set(sys.stdlib_module_names)
FILE_FORMATS = {'yaml_file': {'yaml'}, 'params_file': {'yaml'}, 'actions': {'yaml'},
                'map_io': {'yaml'}}
"""Modules that read a file format: the parser they need, nothing of ROS."""


@pytest.mark.parametrize('module', CORE)
def test_core_imports_only_numpy_and_stdlib(module: str) -> None:
    tree = ast.parse((PACKAGE / f'{module}.py').read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {alias.name.split('.')[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            imported.add(node.module.split('.')[0])
    assert imported, 'the scan found no imports at all: it is broken'
    allowed = ALLOWED | FILE_FORMATS.get(module, set())
    assert imported <= allowed, f'{module} imports {sorted(imported - allowed)}'


def test_core_loads_without_rclpy_in_a_fresh_interpreter() -> None:
    code = ('import sys; ' + '; '.join(f'import planar_robot.{m}' for m in CORE) + '; '
            "bad = [m for m in sys.modules if m.split('.')[0] in "
            "('rclpy', 'rosidl_runtime_py', 'std_msgs', 'geometry_msgs', 'nav_msgs', "
            "'sensor_msgs', 'builtin_interfaces')]; print(bad); sys.exit(1 if bad else 0)")
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
