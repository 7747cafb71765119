"""Actions files: timed wheel-speed actions as YAML (numpy + PyYAML, no ROS).

An action is a row ``(v_left m/s, v_right m/s, duration s)``. A file gives ``actions`` at the
top level or in a node's ``ros__parameters``, as rows or one flat list of triples::

    actions: [[0.1, 0.5, 2.0], [0.5, 0.1, 2.0]]          # top level, rows

    drive_script:                                        # a node's section, flat triples
      ros__parameters:
        actions: [0.1, 0.5, 2.0, 0.5, 0.1, 2.0]
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike
import yaml

from planar_robot import params_file
from planar_robot._typing import Array
from planar_robot.kinematics import check_actions

__all__ = ['ActionsError', 'load_actions', 'parse_actions', 'speed_up', 'write_actions']

DEFAULT_NODE = 'drive_script'


class ActionsError(ValueError):
    """An actions file that cannot be used; the message names the file and the problem."""


def parse_actions(value: object) -> Array:
    """``(K, 3)`` actions from rows of 3 or a flat list of 3K numbers; else ``ValueError``."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'actions must be numbers, rows of (v_left, v_right, duration): '
                         f'{exc}') from None
    if a.size == 0:
        raise ValueError('actions is empty: give at least one (v_left, v_right, duration) row')
    if a.ndim == 1:
        if a.size % 3:
            raise ValueError('actions must be rows of (v_left, v_right, duration) or a flat '
                             f'list of such triples, got {a.size} numbers')
        a = a.reshape(-1, 3)
    return check_actions(a)


def load_actions(path: str | os.PathLike[str], node: str = DEFAULT_NODE) -> Array:
    """The ``(K, 3)`` actions of a YAML file; ``ActionsError`` names the file.

    Looked for at the top level, then in ``node``'s parameters, then in the one section that
    has them; two places at once, or none, is an error.
    """
    try:
        doc = params_file.read(path, 'actions')
    except params_file.ParamsFileError as exc:
        raise ActionsError(str(exc)) from None
    found = {name: p['actions'] for name, p in params_file.sections(doc).items()
             if 'actions' in p}
    if 'actions' in doc:
        if found:
            raise ActionsError(f"{path}: 'actions' both at the top level and under "
                               f"{_names(found)}: keep one")
        value = doc['actions']
    elif 'actions' in params_file.node_params(doc, node):
        value = params_file.node_params(doc, node)['actions']
    elif len(found) == 1:
        value = next(iter(found.values()))
    elif found:
        raise ActionsError(f"{path}: 'actions' under {_names(found)}, none of them "
                           f"{node!r}: keep one")
    else:
        raise ActionsError(f"{path}: no 'actions' list (top level or under "
                           "'<node>: ros__parameters:')")
    try:
        return parse_actions(value)
    except ValueError as exc:
        raise ActionsError(f'{path}: {exc}') from None


def _names(found: dict[str, object]) -> str:
    return ', '.join(f"'{name}: ros__parameters:'" for name in found)


def write_actions(path: str | os.PathLike[str], actions: ArrayLike, note: str = '',
                  node: str = DEFAULT_NODE) -> Path:
    """Write ``(K, 3)`` actions as ``<node>: ros__parameters:`` rows, ``note`` as a comment."""
    rows = [[float(v) for v in row] for row in check_actions(actions)]
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    head = ''.join(f'# {line}\n' for line in note.splitlines())
    out.write_text(head + yaml.safe_dump({node: {'ros__parameters': {'actions': rows}}},
                                         default_flow_style=None), encoding='utf-8')
    return out


def speed_up(actions: ArrayLike, factor: float) -> Array:
    """``(K, 3)`` actions ``factor`` times faster for ``1 / factor`` of the time: the same path."""
    if not (np.isfinite(factor) and factor > 0.0):
        raise ValueError(f'speed-up factor must be a finite number > 0, got {factor}')
    out = np.array(check_actions(actions), dtype=np.float64)
    out[:, :2] *= factor
    out[:, 2] /= factor
    return out
