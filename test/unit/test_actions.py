"""One loader of actions files (drive_script, plot_bag, lab_demo) and the params-file reader."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest

from planar_robot import actions, kinematics, params_file

ROOT = Path(__file__).resolve().parents[2]
LAB = [[0.1, 0.5, 2.0], [0.5, 0.1, 2.0], [0.2, 0.2, 2.0], [1.0, 0.0, 4.0],
       [0.4, 0.4, 2.0], [0.2, -0.2, 2.0], [0.5, 0.5, 2.0]]
TWO = [[0.1, 0.5, 2.0], [1.0, 0.0, 4.0]]


def _file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / 'actions.yaml'
    path.write_text(text)
    return path


@pytest.mark.parametrize('text', [
    'actions: [[0.1, 0.5, 2.0], [1.0, 0.0, 4.0]]\n',
    'actions:\n  - [0.1, 0.5, 2.0]\n  - [1.0, 0.0, 4.0]\n',
    'actions: [0.1, 0.5, 2.0, 1.0, 0.0, 4.0]\n',
    'drive_script:\n  ros__parameters:\n    actions: [[0.1, 0.5, 2.0], [1.0, 0.0, 4.0]]\n',
    'drive_script:\n  ros__parameters:\n    actions: [0.1, 0.5, 2.0, 1.0, 0.0, 4.0]\n',
    '/drive_script:\n  ros__parameters:\n    actions: [[0.1, 0.5, 2.0], [1.0, 0.0, 4.0]]\n',
    '/**:\n  ros__parameters:\n    actions: [[0.1, 0.5, 2.0], [1.0, 0.0, 4.0]]\n',
    # The one section with actions, whatever the node is called (a renamed drive_script).
    'survey_driver:\n  ros__parameters:\n    actions: [[0.1, 0.5, 2.0], [1.0, 0.0, 4.0]]\n',
], ids=['top-rows', 'top-block-rows', 'top-flat', 'node-rows', 'node-flat', 'slash-node',
        'wildcard', 'other-node'])
def test_every_layout_reads_the_same_rows(tmp_path: Path, text: str) -> None:
    got = actions.load_actions(_file(tmp_path, text))
    assert got.dtype == np.float64
    assert_array_equal(got, TWO)


def test_the_named_node_wins_over_other_sections(tmp_path: Path) -> None:
    path = _file(tmp_path, 'other:\n  ros__parameters:\n    actions: [[9.0, 9.0, 9.0]]\n'
                           'drive_script:\n  ros__parameters:\n    actions: [1.0, 2.0, 3.0]\n')
    assert_array_equal(actions.load_actions(path), [[1.0, 2.0, 3.0]])
    assert_array_equal(actions.load_actions(path, node='other'), [[9.0, 9.0, 9.0]])


def test_the_shipped_lab_actions_are_the_lab_table() -> None:
    got = actions.load_actions(ROOT / 'config' / 'lab_actions.yaml')
    assert_array_equal(got, LAB)


@pytest.mark.parametrize(('text', 'needle'), [
    (None, 'cannot read actions'),
    ('actions: [oops\n', 'cannot read actions'),
    ('- [0.1, 0.5, 2.0]\n', 'cannot read actions: the top level is a list'),
    ('speed: 3\n', "no 'actions' list"),
    ('', "no 'actions' list"),
    ('drive_script:\n  ros__parameters:\n    speed: 3\n', "no 'actions' list"),
    ('actions: []\n', 'actions is empty'),
    ('actions: [0.1, 0.5]\n', 'flat list of such triples, got 2 numbers'),
    ('actions: [[0.1, 0.2]]\n', 'rows of (v_left, v_right, duration), got shape (1, 2)'),
    ('actions: [[0.1, 0.2, 1.0], [0.3]]\n', 'actions must be numbers'),
    ('actions: [[0.1, fast, 1.0]]\n', 'actions must be numbers'),
    ('actions: [[0.1, 0.2, -1.0]]\n', 'action row 0 is invalid'),
    ('actions: [[0.1, 0.2, 1.0], [0.1, .nan, 1.0]]\n', 'action row 1 is invalid'),
    ('actions: [[0.1, 0.2, 1.0]]\ndrive_script:\n  ros__parameters:\n    actions: [1, 2, 3]\n',
     "both at the top level and under 'drive_script: ros__parameters:'"),
    ('a:\n  ros__parameters:\n    actions: [1, 2, 3]\n'
     'b:\n  ros__parameters:\n    actions: [1, 2, 3]\n',
     "under 'a: ros__parameters:', 'b: ros__parameters:', none of them 'drive_script'"),
])
def test_a_bad_file_names_itself_and_the_problem(tmp_path: Path, text: str | None,
                                                 needle: str) -> None:
    path = tmp_path / 'bad.yaml'
    if text is not None:
        path.write_text(text)
    with pytest.raises(actions.ActionsError) as err:
        actions.load_actions(path)
    assert str(err.value).startswith(f'{path}: ')
    assert needle in str(err.value)
    assert isinstance(err.value, ValueError)  # drive_script and plot_bag catch ValueError


def test_written_actions_read_back_bit_for_bit(tmp_path: Path) -> None:
    rng = np.random.default_rng(15)
    rows = np.column_stack([rng.normal(size=(5, 2)), rng.uniform(0.0, 3.0, 5)])
    path = actions.write_actions(tmp_path / 'sub' / 'a.yaml', rows, 'line one\nline two')
    text = path.read_text()
    assert text.startswith('# line one\n# line two\ndrive_script:\n  ros__parameters:\n')
    assert_array_equal(actions.load_actions(path), rows)


def test_write_refuses_bad_rows(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match='action row 0 is invalid'):
        actions.write_actions(tmp_path / 'a.yaml', [[0.1, 0.2, -1.0]])
    assert not (tmp_path / 'a.yaml').exists()


@pytest.mark.parametrize('factor', [0.5, 4.0, 16.0])
def test_speed_up_keeps_every_arc(factor: float) -> None:
    fast = actions.speed_up(LAB, factor)
    lab = np.array(LAB)
    assert_allclose(fast[:, :2], lab[:, :2] * factor, rtol=0, atol=0)
    assert_allclose(fast[:, 2], lab[:, 2] / factor, rtol=0, atol=0)
    pose0 = [0.0, 0.0, np.pi / 4]
    # Same arcs: the same boundary poses, the lab table's end pose.
    assert_allclose(kinematics.simulate(pose0, fast, 0.5).poses,
                    kinematics.simulate(pose0, LAB, 0.5).poses, rtol=0, atol=1e-9)
    assert_allclose(kinematics.simulate(pose0, fast, 0.5).poses[-1],
                    [0.30234, 0.11618, -2.53142], atol=1e-5)


@pytest.mark.parametrize('factor', [0.0, -1.0, float('inf'), float('nan')])
def test_speed_up_refuses_a_bad_factor(factor: float) -> None:
    with pytest.raises(ValueError, match='speed-up factor must be a finite number > 0'):
        actions.speed_up(LAB, factor)


def test_node_params_wildcard_first_then_the_node(tmp_path: Path) -> None:
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters: {a: 1, b: 1}\n'
                    'sim:\n  ros__parameters: {b: 2}\n'
                    '/sim:\n  ros__parameters: {c: 3}\n'
                    'other:\n  ros__parameters: {a: 9}\n'
                    'junk: 5\n')
    assert params_file.node_params(path, 'sim') == {'a': 1, 'b': 2, 'c': 3}
    assert params_file.node_params(path, '/sim') == {'a': 1, 'b': 2, 'c': 3}
    assert params_file.node_params(path, 'nobody') == {'a': 1, 'b': 1}
    assert set(params_file.sections(params_file.read(path))) == {'/**', 'sim', '/sim', 'other'}


@pytest.mark.parametrize(('text', 'needle'), [
    (None, 'cannot read parameters'),
    ('[1, 2]\n', 'the top level is a list, not a mapping of node names'),
    ('a: [\n', 'cannot read parameters'),
])
def test_node_params_names_a_bad_file(tmp_path: Path, text: str | None, needle: str) -> None:
    path = tmp_path / 'p.yaml'
    if text is not None:
        path.write_text(text)
    with pytest.raises(params_file.ParamsFileError, match=needle):
        params_file.node_params(path, 'sim')
