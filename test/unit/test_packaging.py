"""The install layout `ros2 run` and `ros2 launch` rely on (ament index, lib/, share/)."""

from __future__ import annotations

import ast
from pathlib import Path
import xml.etree.ElementTree as ET

from ament_index_python.packages import get_package_prefix, get_package_share_directory
import pytest

ROOT = Path(__file__).resolve().parents[2]


def console_scripts() -> list[str]:
    tree = ast.parse((ROOT / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values):
                if isinstance(key, ast.Constant) and key.value == 'console_scripts':
                    return [ast.literal_eval(e).split('=')[0].strip() for e in value.elts]
    raise AssertionError('no console_scripts in setup.py')


def test_ament_marker_and_prefix() -> None:
    prefix = Path(get_package_prefix('planar_robot'))
    assert (prefix / 'share/ament_index/resource_index/packages/planar_robot').is_file()
    # The pip ROS is found through the same index (AMENT_PREFIX_PATH covers the venv).
    assert Path(get_package_prefix('rclpy')).is_dir()


@pytest.mark.parametrize('name', console_scripts())
def test_executable_where_ros2_run_looks(name: str) -> None:
    exe = Path(get_package_prefix('planar_robot')) / 'lib' / 'planar_robot' / name
    assert exe.is_file(), f'{exe} missing: run `make setup`'
    assert exe.stat().st_mode & 0o111


def test_share_files_installed() -> None:
    share = Path(get_package_share_directory('planar_robot'))
    assert (share / 'package.xml').is_file()
    for folder in ('config', 'data', 'launch'):
        for f in (ROOT / folder).glob('*'):
            if f.suffix in ('.yaml', '.dat', '.py'):
                assert (share / folder / f.name).is_file(), f'{folder}/{f.name} not installed'


def test_package_xml_declares_runtime_deps() -> None:
    root = ET.parse(ROOT / 'package.xml').getroot()
    assert root.get('format') == '3'
    deps = {e.text for e in root.iter('exec_depend')}
    assert {'rclpy', 'std_msgs', 'geometry_msgs', 'nav_msgs', 'sensor_msgs', 'std_srvs',
            'python3-numpy'} <= deps
    assert root.find('export/build_type').text == 'ament_python'
