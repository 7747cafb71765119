"""config/foxglove_layout.json: a Foxglove layout whose panels show the lab's topics."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ament_index_python.packages import get_package_share_directory

from planar_robot.msgtypes import typestore

ROOT = Path(__file__).resolve().parents[2]
LAYOUT = json.loads((ROOT / 'config' / 'foxglove_layout.json').read_text())


def panels(node: Any) -> list[str]:
    """Panel ids in a layout tree (a mosaic of first/second splits)."""
    if isinstance(node, str):
        return [node]
    return panels(node['first']) + panels(node['second'])


def field_type(msgtype: str, path: list[str]) -> str:
    """The type at ``path`` (field names) inside ``msgtype``, from rosbags' Jazzy typestore."""
    store = typestore()
    current: Any = msgtype
    for name in path:
        _, detail = dict(store.fielddefs[current][1])[name]  # KeyError: no such field
        current = detail  # a nested type name, or (base type, size)
    return current[0] if isinstance(current, tuple) else current


def test_every_panel_in_the_layout_is_configured() -> None:
    placed = panels(LAYOUT['layout'])
    assert sorted(placed) == sorted(LAYOUT['configById'])
    assert {p.split('!')[0] for p in placed} == {'3D', 'Plot', 'RosOut', 'Teleop'}


def test_the_3d_panel_is_fixed_in_odom_with_cloud_and_scan() -> None:
    three_d = next(v for k, v in LAYOUT['configById'].items() if k.startswith('3D!'))
    assert three_d['followTf'] == 'odom'
    assert three_d['followMode'] == 'follow-none'
    assert all(three_d['topics'][t]['visible'] for t in ('/cloud', '/scan'))
    assert all(three_d['transforms'][f'frame:{f}']['visible']
               for f in ('odom', 'base_link', 'laser'))


def test_the_3d_panel_draws_the_robot_model_diffdrive_sim_publishes() -> None:
    three_d = next(v for k, v in LAYOUT['configById'].items() if k.startswith('3D!'))
    # Foxglove's 3D panel reads a URDF from /robot_description (std_msgs/String), hidden
    # unless the layout shows it; diffdrive_sim publishes it there when not namespaced
    # (test/integration/test_robot_model_topics.py reads it back).
    assert three_d['topics']['/robot_description'] == {'visible': True, 'displayMode': 'visual'}


def test_the_plot_paths_are_odometry_fields() -> None:
    plot = next(v for k, v in LAYOUT['configById'].items() if k.startswith('Plot!'))
    values = [p['value'] for p in plot['paths']]
    assert values == ['/odom.pose.pose.position.x', '/odom.pose.pose.position.y']
    for value in values:
        topic, *path = value.split('.')
        assert topic == '/odom'
        assert field_type('nav_msgs/msg/Odometry', path) == 'float64'


def test_the_log_panel_shows_rosout() -> None:
    log = next(v for k, v in LAYOUT['configById'].items() if k.startswith('RosOut!'))
    assert log['topicToRender'] == '/rosout'


def test_the_teleop_panel_drives_the_sim_within_its_command_timeout() -> None:
    """Plain Twist on /cmd_vel (the sim with cmd_vel_stamped:=false), often enough.

    A held button must not be stopped by the sim's cmd_timeout between two messages.
    """
    from planar_robot.nodes.diffdrive_params import PARAMETERS
    from planar_robot.nodes.foxglove_server import CLIENT_TOPICS

    teleop = next(v for k, v in LAYOUT['configById'].items() if k.startswith('Teleop!'))
    assert teleop['topic'] == '/cmd_vel' and teleop['topic'][1:] in CLIENT_TOPICS
    cmd_timeout = next(p.default for p in PARAMETERS if p.name == 'cmd_timeout')
    assert 1.0 / teleop['publishRate'] < cmd_timeout
    fields = {teleop[b]['field'] for b in ('upButton', 'downButton', 'leftButton', 'rightButton')}
    assert fields == {'linear-x', 'angular-z'}  # what a differential drive can do


def test_the_layout_is_installed() -> None:
    share = Path(get_package_share_directory('planar_robot'))
    assert json.loads((share / 'config' / 'foxglove_layout.json').read_text()) == LAYOUT
