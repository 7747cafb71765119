"""Scenario files: what lab_demo and launch/lab.launch.py read, and a third scenario added."""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path
import shutil
from typing import Any

import numpy as np
import pytest
import yaml

from planar_robot.actions import load_actions
from planar_robot.lab import analysis, report
from planar_robot.lab.errors import ScenarioError
from planar_robot.lab.lockstep import clock_rate
from planar_robot.lab.scenario import Scenario, available
from planar_robot.room import load_room

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / 'config'
SURVEY = """lab_scenario:
  ros__parameters:
    description: the robot drives a route through the room, the live laser scans
    order: 3
    topics: [/odom, /tf, /tf_static, /scan, /cloud, /map]
    nodes: [diffdrive_sim, laser_sim, scan_to_world, scan_to_map]
    driver: drive_script
    actions_file: survey_actions.yaml
    settle: 0.5
    analyses: [locomotion]
diffdrive_sim:
  ros__parameters:
    initial_pose: [1.0, 2.0, 0.0]
"""


def _section(name: str) -> dict[str, Any]:
    doc = yaml.safe_load((CONFIG / f'{name}.yaml').read_text())
    return doc['lab_scenario']['ros__parameters']


def _launch_module() -> Any:
    path = ROOT / 'launch' / 'lab.launch.py'
    spec = importlib.util.spec_from_file_location('lab_launch', path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # launch/launch_ros are imported only when launching
    return module


def _config_with_survey(tmp_path: Path) -> Path:
    config = tmp_path / 'share' / 'config'
    shutil.copytree(CONFIG, config)
    (config / 'survey.yaml').write_text(SURVEY)
    (config / 'survey_actions.yaml').write_text('actions: [[0.3, 0.3, 2.0], [0.2, -0.2, 1.0]]\n')
    return config


SHIPPED = ['sensing', 'locomotion', 'survey', 'localization']


def test_the_shipped_scenarios_in_their_order() -> None:
    assert available(CONFIG) == tuple(SHIPPED)


@pytest.mark.parametrize('name', SHIPPED)
def test_a_scenario_is_its_lab_scenario_section(name: str) -> None:
    raw = _section(name)
    s = Scenario.load(CONFIG, name)
    assert s.name == name and s.description == raw['description']
    assert s.nodes == tuple(raw['nodes']) and s.topics == tuple(raw['topics'])
    assert s.driver == raw['driver'] and s.analyses == tuple(raw['analyses'])
    assert s.min_clouds == raw.get('min_clouds', 0) and s.settle == raw.get('settle', 0.0)
    assert s.params_files == (CONFIG / 'robot.yaml', CONFIG / f'{name}.yaml')
    assert s.actions_file == (CONFIG / raw['actions_file'] if raw['driver'] else None)
    assert s.figure_prefix == raw.get('figure_prefix', '')
    assert s.ros_args() == ['--ros-args', '--params-file', str(CONFIG / 'robot.yaml'),
                            '--params-file', str(CONFIG / f'{name}.yaml')]
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.nodes = ()  # type: ignore[misc]
    analysis.check(s)


def test_node_params_robot_file_then_the_scenario() -> None:
    s = Scenario.load(CONFIG, 'locomotion')
    params = s.node_params('diffdrive_sim')
    assert params['wheel_separation'] == 0.5  # robot.yaml's /**
    assert params['initial_pose'] == [0.0, 0.0, 0.7853981633974483]  # locomotion.yaml
    assert s.node_params('drive_script')['wheel_radius'] == 0.05
    assert s.driver_overrides(recorded=True) == {
        'actions_file': str(CONFIG / 'lab_actions.yaml'), 'min_subscribers': 2}
    assert s.driver_overrides(recorded=False, actions_file='/x.yaml') == {
        'actions_file': '/x.yaml', 'min_subscribers': 1}
    with pytest.raises(ScenarioError, match="scenario 'sensing' has no driver"):
        Scenario.load(CONFIG, 'sensing').driver_overrides(recorded=True)


@pytest.mark.parametrize('name', SHIPPED)
def test_launch_file_runs_what_the_config_says(name: str) -> None:
    launch, raw = _launch_module(), _section(name)
    steps = launch.plan(ROOT, name, record=True, bag='/tmp/b')
    # The recorder without a pseudo-terminal: its progress is plain lines, not one line
    # rewritten in place (launch would gather every rewrite into one line of its log).
    assert steps[0] == {'executable': 'bag_record', 'namespace': '', 'parameters': [],
                        'arguments': ['-o', '/tmp/b'], 'role': 'recorder',
                        'emulate_tty': False}
    assert {step['namespace'] for step in steps} == {''}
    assert all(step['emulate_tty'] for step in steps[1:])
    assert [step['role'] for step in steps[1:]] == (
        ['node'] * len(raw['nodes']) + (['driver'] if raw['driver'] else []))
    assert launch.end_after(ROOT, name) == (raw['settle'] if raw['driver'] else None)
    names = [s['executable'] for s in steps[1:]]
    assert names == raw['nodes'] + ([raw['driver']] if raw['driver'] else [])
    files = [str(CONFIG / 'robot.yaml'), str(CONFIG / f'{name}.yaml')]
    for step in steps[1:]:
        assert step['parameters'][:2] == files and step['arguments'] == []
    assert [len(s['parameters']) for s in steps[1:]] == (
        [2] * len(raw['nodes']) + ([3] if raw['driver'] else []))
    if raw['driver']:
        actions = str(CONFIG / raw['actions_file'])
        assert steps[-1]['parameters'][2] == {'actions_file': actions, 'min_subscribers': 2}
        alone = launch.plan(ROOT, name)
        assert alone[0]['executable'] == raw['nodes'][0]
        assert alone[-1]['parameters'][2] == {'actions_file': actions, 'min_subscribers': 1}
        mine = launch.plan(ROOT, name, actions_file='/my/actions.yaml')
        assert mine[-1]['parameters'][2]['actions_file'] == '/my/actions.yaml'
    with pytest.raises(ValueError, match="scenario must be one of sensing, locomotion, survey, "
                                         "localization, got 'x'"):
        launch.plan(ROOT, 'x')


def test_a_third_scenario_is_a_config_file(tmp_path: Path) -> None:
    config = _config_with_survey(tmp_path)
    assert available(config) == ('sensing', 'locomotion', 'survey', 'localization')
    survey = Scenario.load(config, 'survey')
    assert survey.nodes == ('diffdrive_sim', 'laser_sim', 'scan_to_world', 'scan_to_map')
    assert survey.actions_file == config / 'survey_actions.yaml'
    assert survey.node_params('diffdrive_sim')['initial_pose'] == [1.0, 2.0, 0.0]
    analysis.check(survey)
    steps = _launch_module().plan(config.parent, 'survey', record=True)
    assert [s['executable'] for s in steps] == [
        'bag_record', 'diffdrive_sim', 'laser_sim', 'scan_to_world', 'scan_to_map',
        'drive_script']
    assert steps[0]['arguments'] == ['-o', 'lab_survey']
    assert steps[-1]['parameters'][2] == {
        'actions_file': str(config / 'survey_actions.yaml'), 'min_subscribers': 2}


def test_an_analysis_the_demo_does_not_know_is_refused(tmp_path: Path) -> None:
    config = _config_with_survey(tmp_path)
    path = config / 'survey.yaml'
    path.write_text(SURVEY.replace('analyses: [locomotion]', 'analyses: [locomotion, nope]'))
    with pytest.raises(ScenarioError, match=r"analyses: unknown 'nope' \(known: localization, "
                                            r'locomotion, map, sensing, survey\)'):
        analysis.check(Scenario.load(config, 'survey'))
    path.write_text(SURVEY.replace('driver: drive_script', "driver: ''")
                    .replace('    actions_file: survey_actions.yaml\n', '')
                    .replace('    settle: 0.5\n', '    min_clouds: 5\n'))
    with pytest.raises(ScenarioError, match="'locomotion' needs a driver"):
        analysis.check(Scenario.load(config, 'survey'))


@pytest.mark.parametrize(('change', 'needle'), [
    (('min_clouds: 10', 'min_cloud: 10'), 'unknown key(s) min_cloud'),
    (('nodes: [diffdrive_sim, scan_replayer, scan_to_world]', 'nodes: []'),
     'nodes: missing or empty'),
    (('nodes: [diffdrive_sim, scan_replayer, scan_to_world]', 'nodes: diffdrive_sim'),
     "nodes: a list of names, got 'diffdrive_sim'"),
    (('topics: [/odom,', 'topics: [odom,'), "names must be absolute (/odom), got ['odom']"),
    (("driver: ''", 'driver: drive_script'), 'actions_file: missing'),
    (("driver: ''", 'driver: 5'), "driver: an executable name or '', got 5"),
    (("driver: ''", "driver: ''\n    actions_file: lab_actions.yaml"),
     'actions_file: given without a driver'),
    (("driver: ''", 'driver: drive_script\n    actions_file: nope.yaml'),
     'nope.yaml: no such file'),
    (('min_clouds: 10', 'min_clouds: 0'), 'nothing says when it ends'),
    (('min_clouds: 10', 'min_clouds: 2.5'), 'min_clouds: an integer >= 0, got 2.5'),
    (('min_clouds: 10', 'min_clouds: true'), 'min_clouds: an integer >= 0, got True'),
    (('min_clouds: 10', 'min_clouds: 10\n    settle: -1.0'), 'settle: a number >= 0, got -1.0'),
    (('min_clouds: 10', 'min_clouds: 10\n    settle: .nan'), 'settle: a number >= 0, got nan'),
    (('min_clouds: 10', 'min_clouds: 10\n    figure_prefix: a/b'),
     "figure_prefix: letters, digits, _ and - only, got 'a/b'"),
    (('lab_scenario:', 'lab_scenari:'), 'no lab_scenario.ros__parameters section'),
    (('lab_scenario:', 'lab_scenario: [\n'), 'cannot read parameters'),
])
def test_a_bad_scenario_file_names_itself_and_the_key(tmp_path: Path,
                                                      change: tuple[str, str],
                                                      needle: str) -> None:
    config = tmp_path / 'config'
    shutil.copytree(CONFIG, config)
    path = config / 'sensing.yaml'
    text = path.read_text()
    assert change[0] in text
    path.write_text(text.replace(change[0], change[1], 1))
    with pytest.raises(ScenarioError) as err:
        Scenario.load(config, 'sensing')
    assert str(err.value).startswith(str(path))
    assert needle in str(err.value)


def test_missing_files_are_named(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match='sensing.yaml: no such file'):
        Scenario.load(tmp_path, 'sensing')
    (tmp_path / 'sensing.yaml').write_text((CONFIG / 'sensing.yaml').read_text())
    with pytest.raises(ScenarioError, match='robot.yaml: no such file'):
        Scenario.load(tmp_path, 'sensing')
    with pytest.raises(ScenarioError, match='no scenario files'):
        available(tmp_path / 'empty')


def test_report_renders_known_analyses_and_keeps_the_rest_in_json(tmp_path: Path) -> None:
    pose = {'measured': [1.0, 2.0, 0.5], 'closed_form': [1.0, 2.0, 0.5],
            'error': {'dx': 0.0, 'dy': 0.0, 'distance': 1.5e-15, 'dtheta': -2.5e-15}}
    entry = {'description': 'x', 'bag': str(tmp_path / 'bags' / 'x'), 'domain_id': 7,
             'wall_s': 1.0, 'real_time_factor': 20.0, 'sim_s': 3.5, 'drive_wall_s': None,
             'logs': str(tmp_path / 'logs' / 'x'), 'duration_s': 2.0,
             'counts': {'/odom': 3}, 'types': {'/odom': 'nav_msgs/msg/Odometry'},
             'analyses': ['sensing', 'future'], 'robot_pose': pose, 'laser_pose': pose,
             'beams': 3, 'valid_beams': 2, 'cloud': None, 'figures': {}}
    doc = {'created': 'now', 'run_dir': str(tmp_path), 'scenarios': {'x': entry}}
    md = report.render_markdown(doc, tmp_path)
    assert '| robot base_link | (1.000000 m, 2.000000 m, 0.500000 rad) |' in md
    assert '1.500e-15 m | -2.500e-15 rad |' in md
    assert 'Cloud' not in md and '- bag: `bags/x` (3 messages, 2.00 s; ROS_DOMAIN_ID 7;' in md
    assert '- clock: `sim_clock` at real_time_factor 20: 3.50 s of sim time in 1.00 s of wall' \
        ' time\n' in md
    assert report.summary(doc) == [
        f'x: 3.50 s of sim time in 1.00 s of wall time (real_time_factor 20); '
        f'bag {tmp_path / "bags" / "x"}']
    json_path, md_path = report.write(doc, tmp_path)
    assert md_path.read_text() == md and '"future"' in json_path.read_text()


def test_the_survey_is_laser_sim_in_the_room_and_refused_without_it(tmp_path: Path) -> None:
    survey = Scenario.load(CONFIG, 'survey')
    assert survey.nodes == ('diffdrive_sim', 'laser_sim', 'scan_to_world', 'scan_to_map')
    assert survey.analyses == ('locomotion', 'survey', 'map')
    assert survey.figure_prefix == 'survey_' and '/map' in survey.topics
    laser = survey.node_params('laser_sim')
    assert laser['range_noise_stddev'] == 0.0 and laser['dropout_probability'] == 0.0
    assert 'room_file' not in laser  # the installed data/room.yaml
    config = tmp_path / 'config'
    shutil.copytree(CONFIG, config)
    path = config / 'survey.yaml'
    path.write_text(path.read_text().replace(
        'nodes: [diffdrive_sim, laser_sim, scan_to_world, scan_to_map]',
        'nodes: [diffdrive_sim, scan_to_world, scan_to_map]'))
    with pytest.raises(ScenarioError, match="'survey' needs laser_sim among the nodes"):
        analysis.check(Scenario.load(config, 'survey'))


def _arc(pose: np.ndarray, vl: float, vr: float, t: np.ndarray, sep: float) -> np.ndarray:
    """The lab's differential-drive step (R = v / w form; straight when w = 0) at times t."""
    x, y, th = pose
    v, w = (vr + vl) / 2, (vr - vl) / sep
    if w == 0.0:
        return np.stack([x + v * np.cos(th) * t, y + v * np.sin(th) * t, th + 0 * t], axis=-1)
    r = v / w
    return np.stack([x - r * np.sin(th) + r * np.sin(th + w * t),
                     y + r * np.cos(th) - r * np.cos(th + w * t), th + w * t], axis=-1)


def test_the_survey_route_stays_inside_the_room_clear_of_every_wall_and_box() -> None:
    survey = Scenario.load(CONFIG, 'survey')
    sim = survey.node_params('diffdrive_sim')
    mount = survey.node_params('laser_sim')['mount']
    actions = load_actions(survey.actions_file)
    kinds = {('spin' if vl == -vr else 'reverse' if vl + vr < 0 else 'arc' if vl != vr
              else 'straight') for vl, vr, _ in actions}
    assert kinds == {'straight', 'arc', 'spin', 'reverse'}
    room = load_room(ROOT / 'data' / 'room.yaml')
    pose = np.asarray(sim['initial_pose'], dtype=float)
    poses = []
    for vl, vr, dt in actions:
        step = _arc(pose, vl, vr, np.linspace(0.0, dt, 200), sim['wheel_separation'])
        poses.append(step)
        pose = step[-1]
    path = np.concatenate(poses)
    laser = path[:, :2] + mount[0] * np.stack([np.cos(path[:, 2]), np.sin(path[:, 2])], -1)
    assert room.distance(path[:, :2]).min() > 1.0  # the robot (and its 0.2 m mount) clear
    assert room.distance(laser).min() > 1.0
    # Inside: from every position, rays in four directions hit the room (closed around it).
    origins = np.repeat(path[::10, :2], 4, axis=0)
    ways = np.tile([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]], (len(path[::10]), 1))
    assert np.all(np.isfinite(room.caster.cast(origins, ways)))


@pytest.mark.parametrize(('factor', 'rate'), [
    (1.0, 100.0),     # each message 0.01 s of sim time, not 0.004 s
    (0.5, 50.0),
    (2.5, 250.0),     # from here on the cap: each message factor / 250 s
    (10.0, 250.0),
    (1000.0, 250.0),
    (0.0, 250.0),     # as fast as the gates allow: the cap
    (0.001, 1.0),     # sim_clock's max_rate is >= 1
])
def test_the_demo_clock_sends_at_most_250_messages_a_second_each_at_least_10_ms(
        factor: float, rate: float) -> None:
    assert clock_rate(factor) == rate
