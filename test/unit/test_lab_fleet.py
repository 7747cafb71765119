"""lab_demo --robots N and lab.launch.py robots:=N: who starts where, who drives what."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.testing import assert_allclose
import pytest

from planar_robot import kinematics, params_file, se2
from planar_robot.actions import load_actions
from planar_robot.lab.fleet import SPACING, fleet, node_parameters, params_document, write_params
from planar_robot.lab.scenario import Scenario
from planar_robot.room import load_room

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / 'config'
LOCOMOTION = Scenario.load(CONFIG, 'locomotion')


def _launch_module() -> Any:
    spec = importlib.util.spec_from_file_location('lab_launch', ROOT / 'launch' / 'lab.launch.py')
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_one_robot_is_the_scenario_as_configured() -> None:
    (robot,) = fleet(LOCOMOTION)
    assert (robot.name, robot.namespace, robot.frame_prefix) == ('', '', '')
    assert list(robot.pose) == [0.0, 0.0, 0.7853981633974483]  # locomotion.yaml, exactly
    assert not robot.mirrored and robot.overrides('diffdrive_sim') == {}
    assert robot.topic('/odom') == '/odom' and robot.label('drive_script') == 'drive_script'


def test_robots_stand_1_m_apart_on_the_start_poses_left() -> None:
    robots = fleet(LOCOMOTION, 3)
    x, y, th = 0.0, 0.0, math.pi / 4
    assert [r.name for r in robots] == ['robot1', 'robot2', 'robot3']
    assert [r.mirrored for r in robots] == [False, True, False]
    for k, r in enumerate(robots):
        assert_allclose(r.pose, [x - k * math.sin(th), y + k * math.cos(th), th], rtol=0,
                        atol=1e-15)
        # In the start pose's frame: k m along +y (its left), no turn.
        local = se2.transform_points(se2.invert(se2.pose_to_matrix(x, y, th)),
                                     np.array([r.pose[:2]]))
        assert_allclose(local, [[0.0, k * SPACING]], rtol=0, atol=1e-15)
    r2 = robots[1]
    assert (r2.namespace, r2.frame_prefix) == ('/robot2', 'robot2/')
    assert r2.topic('/odom') == '/robot2/odom' and r2.topic('/cloud') == '/robot2/cloud'
    assert r2.topic('/tf') == '/tf' and r2.topic('/tf_static') == '/tf_static'
    assert r2.label('drive_script') == 'robot2/drive_script'
    assert r2.overrides('diffdrive_sim') == {'frame_prefix': 'robot2/',
                                             'initial_pose': list(r2.pose)}
    assert r2.overrides('laser_sim') == {'frame_prefix': 'robot2/'}


def test_even_robots_drive_the_actions_mirrored() -> None:
    actions = load_actions(CONFIG / 'lab_actions.yaml')
    r1, r2 = fleet(LOCOMOTION, 2)
    assert_allclose(r1.actions(actions), actions, rtol=0, atol=0)
    assert_allclose(r2.actions(actions), actions[:, [1, 0, 2]], rtol=0, atol=0)
    # The mirror image about the start heading: the same path, reflected, from the origin.
    flat = np.array([0.0, 0.0, 0.0])
    ends = [kinematics.simulate(flat, a, 0.5).poses[-1] for a in (actions, r2.actions(actions))]
    assert_allclose(ends[1], ends[0] * [1.0, -1.0, -1.0], rtol=0, atol=1e-12)


@pytest.mark.parametrize('count', [0, 9, -1, True, 1.5])
def test_robots_out_of_range_are_refused(count: Any) -> None:
    with pytest.raises(ValueError, match=r'robots must be an integer in 1\.\.8, got '):
        fleet(LOCOMOTION, count)


def test_each_robot_gets_its_own_parameters_file(tmp_path: Path) -> None:
    r2 = fleet(LOCOMOTION, 2)[1]
    extra = {'drive_script': {'actions_file': '/a.yaml', 'min_subscribers': 2}}
    doc = params_document(LOCOMOTION, r2, ['diffdrive_sim', 'drive_script'], extra)
    assert list(doc) == ['/robot2/diffdrive_sim', '/robot2/drive_script']
    sim = doc['/robot2/diffdrive_sim']['ros__parameters']
    assert sim['initial_pose'] == list(r2.pose) and sim['frame_prefix'] == 'robot2/'
    assert sim['publish_rate'] == 50.0 and sim['wheel_separation'] == 0.5  # both files
    driver = doc['/robot2/drive_script']['ros__parameters']
    assert driver['actions_file'] == '/a.yaml' and driver['min_subscribers'] == 2
    assert driver['start_delay'] == 0.5 and 'initial_pose' not in driver
    path = write_params(tmp_path / 'p' / 'robot2.yaml', LOCOMOTION, r2,
                        ['diffdrive_sim', 'drive_script'], extra)
    back = params_file.read(path)
    assert back == doc  # every float as written (repr)
    assert path.read_text().startswith('# robot2 in /robot2 at (-0.707 m, 0.707 m, 0.785 rad)')


def test_two_survey_robots_stay_in_the_room() -> None:
    """The README's claim: two robots' routes keep more than 1 m from every wall and box."""
    survey = Scenario.load(CONFIG, 'survey')
    room = load_room(ROOT / 'data' / 'room.yaml')
    actions = load_actions(CONFIG / 'survey_actions.yaml')
    for robot in fleet(survey, 2):
        own = robot.actions(actions)
        t = np.linspace(0.0, own[:, 2].sum(), 4000)
        poses = kinematics.pose_at(np.array(robot.pose), own, 0.5, t)
        laser = se2.pose_to_matrix(poses[:, 0], poses[:, 1], poses[:, 2]) @ se2.pose_to_matrix(
            0.2, 0.0, math.pi)
        assert room.distance(poses[:, :2]).min() > 1.0, robot.name
        assert room.distance(laser[:, :2, 2]).min() > 1.0, robot.name


def test_launch_file_starts_n_namespaced_robots(tmp_path: Path) -> None:
    launch = _launch_module()
    steps = launch.plan(ROOT, 'locomotion', record=True, bag='/tmp/b', robots=2,
                        work_dir=tmp_path)
    assert [(s['executable'], s['namespace']) for s in steps] == [
        ('bag_record', ''), ('diffdrive_sim', '/robot1'), ('drive_script', '/robot1'),
        ('diffdrive_sim', '/robot2'), ('drive_script', '/robot2')]
    r1, r2 = fleet(LOCOMOTION, 2)
    for step, robot in ((steps[1], r1), (steps[3], r2)):
        (params,) = step['parameters']
        assert params['initial_pose'] == list(robot.pose)
        assert params['frame_prefix'] == robot.frame_prefix and params['publish_rate'] == 50.0
    first, second = steps[2]['parameters'][0], steps[4]['parameters'][0]
    assert first['actions_file'] == str(CONFIG / 'lab_actions.yaml')
    assert first['min_subscribers'] == 2 == second['min_subscribers']
    assert Path(second['actions_file']).parent == tmp_path
    assert_allclose(load_actions(second['actions_file']),
                    load_actions(CONFIG / 'lab_actions.yaml')[:, [1, 0, 2]], rtol=0, atol=0)
    with pytest.raises(ValueError, match='need a work_dir'):
        launch.plan(ROOT, 'locomotion', robots=2)
    # A scenario without a driver needs no folder.
    sensing = launch.plan(ROOT, 'sensing', robots=2)
    assert {s['namespace'] for s in sensing} == {'/robot1', '/robot2'}


def test_launch_file_starts_every_robots_driver_on_one_stamp(tmp_path: Path) -> None:
    launch = _launch_module()
    steps = launch.plan(ROOT, 'survey', robots=2, work_dir=tmp_path, now=lambda: 1000.25)
    drivers = [s['parameters'][0] for s in steps if s['role'] == 'driver']
    # 10 processes: 3 + 1 s each after 1000.25 s, up to the next whole second.
    assert len(steps) == 10 and launch.fleet_start_at(1000.25, 10) == 1014.0
    assert [d['start_at'] for d in drivers] == [1014.0, 1014.0]
    later = launch.plan(ROOT, 'survey', robots=2, work_dir=tmp_path, now=lambda: 1000.25,
                        start_after=30.0)
    assert [s['parameters'][0]['start_at'] for s in later if s['role'] == 'driver'] == [
        1031.0, 1031.0]
    with pytest.raises(ValueError, match='start_after must be a number of seconds >= 0'):
        launch.plan(ROOT, 'survey', robots=2, work_dir=tmp_path, start_after=-1.0)
    assert not any('start_at' in s['parameters'][0] for s in steps if s['role'] == 'node')
    alone = launch.plan(ROOT, 'survey', now=lambda: 1000.25)
    assert all('start_at' not in str(p) for s in alone for p in s['parameters'])


@pytest.mark.parametrize(('scenario', 'robots', 'actions_file', 'error'), [
    ('locomotion', 9, '', r'robots must be an integer in 1\.\.8, got 9'),  # before a folder
    ('locomotion', 0, '', r'robots must be an integer in 1\.\.8, got 0'),
    ('locomotion', 2, '/no/such/actions.yaml', r'/no/such/actions\.yaml'),
    ('sensing', 2, '', None),  # nothing drives: nothing to mirror
    ('locomotion', 1, '', None),  # one robot drives the scenario's own actions
])
def test_launch_file_makes_no_folder_it_does_not_need(scenario: str, robots: int,
                                                      actions_file: str,
                                                      error: str | None) -> None:
    launch = _launch_module()

    def work_dir() -> Path:
        raise AssertionError('a folder was made')

    if error is None:
        assert launch.plan(ROOT, scenario, robots=robots, work_dir=work_dir)
    else:
        with pytest.raises(ValueError, match=error):
            launch.plan(ROOT, scenario, robots=robots, actions_file=actions_file,
                        work_dir=work_dir)


def test_each_localizer_starts_where_its_robot_stands() -> None:
    """The localization scenario: robot k's localizer start moves with robot k."""
    scenario = Scenario.load(CONFIG, 'localization')
    given = np.asarray(scenario.node_params('localizer')['initial_pose'])
    start = np.asarray(scenario.node_params('diffdrive_sim')['initial_pose'])
    robots = fleet(scenario, 3)
    for r in robots:
        got = np.asarray(node_parameters(scenario, r, 'localizer')['initial_pose'])
        # the same offset from the robot's own start as the scenario's from its start
        assert_allclose(got - [*r.pose[:2], 0.0], given - [*start[:2], 0.0], rtol=0,
                        atol=1e-12)
    assert node_parameters(scenario, robots[0], 'localizer')['initial_pose'] == list(given)
    alone = fleet(scenario)[0]
    assert node_parameters(scenario, alone, 'localizer')['initial_pose'] == list(given)
