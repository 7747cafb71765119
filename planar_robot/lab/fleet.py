"""Several robots in one scenario (``lab_demo --robots N``): who starts where, who drives what.

No ROS (numpy, PyYAML). The rule is the README's. Each robot gets a parameters file of its
own (``params_document``): a namespaced node does not get the scenario file's ``<node>:``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from planar_robot._typing import Array
from planar_robot.lab.scenario import Scenario

__all__ = ['GLOBAL_TOPICS', 'MAX_ROBOTS', 'SIMULATOR', 'SPACING', 'Robot', 'fleet',
           'node_parameters', 'params_document', 'write_params']

SPACING = 1.0
"""m between two neighbours' start positions, along the start pose's left."""
MAX_ROBOTS = 8
GLOBAL_TOPICS = ('/tf', '/tf_static')
"""Topics every robot shares (tf2's): not namespaced."""
SIMULATOR = 'diffdrive_sim'
"""The node whose ``initial_pose`` is the robot's start pose."""


@dataclass(frozen=True)
class Robot:
    """One robot of a scenario's run."""

    index: int
    """1-based."""
    count: int
    """Robots in the run; 1: the scenario as configured (no namespace, no frame prefix)."""
    pose: tuple[float, float, float]
    """Start pose ``(x m, y m, theta rad)`` in its own (prefixed) odom frame."""
    mirrored: bool

    @property
    def name(self) -> str:
        """``robot<k>``, or '' when alone."""
        return f'robot{self.index}' if self.count > 1 else ''

    @property
    def namespace(self) -> str:
        """``/robot<k>``, or '' when alone."""
        return f'/{self.name}' if self.name else ''

    @property
    def frame_prefix(self) -> str:
        """``robot<k>/``, or '' when alone."""
        return f'{self.name}/' if self.name else ''

    def topic(self, topic: str) -> str:
        """The robot's name for an absolute scenario topic (``/odom`` -> ``/robot1/odom``)."""
        return topic if topic in GLOBAL_TOPICS else f'{self.namespace}{topic}'

    def label(self, executable: str) -> str:
        """How the run calls this robot's ``executable`` (``robot1/diffdrive_sim``)."""
        return f'{self.name}/{executable}' if self.name else executable

    def actions(self, actions: Array) -> Array:
        """``(K, 3)`` actions this robot drives: the scenario's, mirrored or not."""
        out = np.array(actions, dtype=np.float64)
        if self.mirrored:
            out[:, [0, 1]] = out[:, [1, 0]]
        return out

    def overrides(self, node: str) -> dict[str, Any]:
        """Parameters this robot gives ``node`` on top of the scenario's (none when alone)."""
        if not self.name:
            return {}
        out: dict[str, Any] = {'frame_prefix': self.frame_prefix}
        if node == SIMULATOR:
            out['initial_pose'] = list(self.pose)
        return out

    def describe(self, drives: bool = True) -> str:
        """One line: name, namespace, start pose and, if ``drives``, which actions."""
        x, y, th = self.pose
        actions = '' if not drives else ', the actions' + (' mirrored' if self.mirrored else '')
        return (f'{self.name or "robot"} in {self.namespace or "/"} at ({x:.3f} m, {y:.3f} m, '
                f'{th:.3f} rad){actions}')


def start_pose(scenario: Scenario) -> Array:
    """The scenario's start pose: its simulator's ``initial_pose`` (default the origin)."""
    return np.asarray(scenario.node_params(SIMULATOR).get('initial_pose', [0.0, 0.0, 0.0]),
                      dtype=np.float64)


def fleet(scenario: Scenario, count: int = 1) -> tuple[Robot, ...]:
    """The ``count`` robots of ``scenario`` (``ValueError`` unless 1 <= count <= MAX_ROBOTS)."""
    if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= MAX_ROBOTS:
        raise ValueError(f'robots must be an integer in 1..{MAX_ROBOTS}, got {count!r}')
    x, y, theta = (float(v) for v in start_pose(scenario))
    robots = []
    for k in range(1, count + 1):
        left = (k - 1) * SPACING  # along (-sin theta, cos theta); robot 1 exactly at the pose
        robots.append(Robot(k, count, (x - left * math.sin(theta), y + left * math.cos(theta),
                                       theta), mirrored=k % 2 == 0))
    return tuple(robots)


LOCALIZER = 'localizer'


def node_parameters(scenario: Scenario, robot: Robot, node: str,
                    extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Every parameter ``node`` of ``robot`` gets: the scenario's, the robot's, ``extra``.

    A localizer's ``initial_pose`` (in the shared ``map``) moves by the robot's offset.
    """
    params = {**scenario.node_params(node), **robot.overrides(node), **(extra or {})}
    if node == LOCALIZER and robot.name and 'initial_pose' in params:
        shift = np.asarray(robot.pose) - start_pose(scenario)
        pose = np.asarray(params['initial_pose'], dtype=np.float64)
        params['initial_pose'] = [float(pose[0] + shift[0]), float(pose[1] + shift[1]),
                                  float(pose[2])]
    return params


def params_document(scenario: Scenario, robot: Robot, nodes: Iterable[str],
                    extra: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, Any]:
    """A ROS parameters document for ``robot``'s ``nodes`` (``extra`` by node), by full name."""
    extra = extra or {}
    return {f'{robot.namespace}/{node}': {'ros__parameters': node_parameters(
        scenario, robot, node, extra.get(node))} for node in nodes}


def write_params(path: str | os.PathLike[str], scenario: Scenario, robot: Robot,
                 nodes: Iterable[str],
                 extra: Mapping[str, Mapping[str, Any]] | None = None) -> Path:
    """Write ``params_document`` to ``path`` (``--params-file``); the path."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    head = (f'# {robot.describe(bool(scenario.driver))}: the parameters of scenario '
            f'{scenario.name!r} ({scenario.robot_file.name}, {scenario.params_file.name}) for '
            f'{robot.namespace}\n')
    out.write_text(head + yaml.safe_dump(params_document(scenario, robot, nodes, extra),
                                         default_flow_style=None, sort_keys=False),
                   encoding='utf-8')
    return out
