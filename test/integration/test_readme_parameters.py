"""README's parameter tables against what each node declares: names, defaults, ranges, read-only.

Every node executable (``setup.py``'s console scripts that are ROS nodes with parameters) has
a table in README.md between ``<!-- parameters: NAME -->`` and ``<!-- parameters: end -->``::

    | parameter | default | range | read-only | |
    |---|---|---|---|---|
    | `wheel_radius` | `0.05` | `>= 0` | yes | wheel radius (m) |

- default: the first `...` of the cell, as YAML writes it (`0.5`, `361`, `true`, `odom`,
  `''`, `[0.0, 0.0, pi]`, `['cmd_vel']`); numbers may be expressions of `pi` and of the
  node's other numeric defaults (`1 / (scan_rate * beams)`); `<share>` is the installed
  ``share/planar_robot``. Compared exactly, type included (`0` is an integer, `0.0` a double);
- range: `A..B`, `>= A` (no upper bound) or empty (none declared);
- read-only: `yes` or `no`; the last cell is free text.

The node runs as a process (as a user starts it) and the test asks it through its parameter
services, as ``ros2 param describe`` does. rclpy's own parameters (``use_sim_time``,
``start_type_description_service``) are not in the tables. The launch file's arguments are
checked the same way against ``launch/lab.launch.py`` (read with ``ast``: no launch import).
"""

from __future__ import annotations

import ast
from collections.abc import Callable
from dataclasses import dataclass
import math
import operator
from pathlib import Path
import re
import sys
from typing import Any

import pytest
from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters
from rclpy.parameter import parameter_value_to_python

from planar_robot.lab.scenario import available, share_dir
from planar_robot.testing.fixtures import NOT_NODES, wait_for

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / 'README.md').read_text(encoding='utf-8')
STARTUP = 30.0
"""Seconds for a node to start and serve its parameters (start and discovery, loaded CI)."""
RCLPY_OWN = frozenset({'use_sim_time', 'start_type_description_service'})
NO_PARAMETERS = frozenset({'bag_record', 'bag_play'})
"""Node executables without ROS parameters (their options are command-line flags)."""
OVERRIDES: dict[str, dict[str, Any]] = {'foxglove_server': {'port': 0}}
"""Set when the test starts the node (no fixed port in a test): their defaults are not
compared, their ranges and read-only flags are."""
NO_UPPER = sys.float_info.max
"""``common.declare``'s upper bound when none is given."""
TABLE = re.compile(r'<!-- parameters: (\w+) -->\n(.*?)\n<!-- parameters: end -->', re.S)
CODE = re.compile(r'`([^`]*)`')


@dataclass(frozen=True)
class Row:
    """One parameter as the README gives it."""

    name: str
    default: str
    """The default cell's code span, as written."""
    range: str
    read_only: bool


def table_rows(block: str) -> list[list[str]]:
    """The body rows of a Markdown table, as stripped cells (header and rule left out)."""
    lines = [line.strip() for line in block.strip().splitlines()]
    assert len(lines) >= 2 and set(lines[1]) <= set('|-: '), f'not a table:\n{block}'
    return [[cell.strip() for cell in line.strip('|').split('|')] for line in lines[2:]]


def code(cell: str) -> str:
    """The first `...` span of a cell ('' when there is none)."""
    found = CODE.search(cell)
    return found.group(1) if found else ''


def readme_parameters() -> dict[str, list[Row]]:
    """Each node's table in README.md, by node name."""
    tables: dict[str, list[Row]] = {}
    for node, block in TABLE.findall(README):
        assert node not in tables, f'two tables for {node}'
        rows = []
        for cells in table_rows(block):
            assert len(cells) == 5, f'{node}: a row has 5 cells: {cells}'
            assert cells[3] in ('yes', 'no'), f'{node}: read-only is yes or no: {cells}'
            rows.append(Row(code(cells[0]), code(cells[1]), code(cells[2]), cells[3] == 'yes'))
        names = [row.name for row in rows]
        assert len(set(names)) == len(names), f'{node}: a parameter twice in {names}'
        tables[node] = rows
    return tables


def node_executables() -> list[str]:
    """The console scripts that are ROS nodes with parameters."""
    scripts = re.findall(r"'(\w+) = planar_robot\.entry:\w+'", (ROOT / 'setup.py').read_text())
    assert scripts, 'no console_scripts in setup.py'
    return [s for s in scripts if s not in NOT_NODES | NO_PARAMETERS]


_OPERATORS: dict[type, Callable[..., Any]] = {
    ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
    ast.Div: operator.truediv, ast.Pow: operator.pow, ast.USub: operator.neg}


def _evaluate(node: ast.AST, names: dict[str, Any]) -> Any:
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float, str)):
        return node.value
    if isinstance(node, ast.List):
        return [_evaluate(item, names) for item in node.elts]
    if isinstance(node, ast.Name) and node.id in names:
        return names[node.id]
    if isinstance(node, ast.UnaryOp) and type(node.op) in _OPERATORS:
        return _OPERATORS[type(node.op)](_evaluate(node.operand, names))
    if isinstance(node, ast.BinOp) and type(node.op) in _OPERATORS:
        return _OPERATORS[type(node.op)](_evaluate(node.left, names),
                                         _evaluate(node.right, names))
    raise ValueError(ast.dump(node))


def value(text: str, numbers: dict[str, Any], share: Path) -> Any:
    """A default or bound as the README writes it (see the module docstring)."""
    names = {'pi': math.pi, 'true': True, 'false': False, **numbers}
    try:
        return _evaluate(ast.parse(text, mode='eval').body, names)
    except (SyntaxError, ValueError):
        return text.replace('<share>', str(share))  # a string: odom, <share>/data/room.yaml


def declared_range(descriptor: ParameterDescriptor) -> tuple[Any, Any] | None:
    """(from, to) of the descriptor's range, None without one."""
    ranges = [*descriptor.floating_point_range, *descriptor.integer_range]
    return (ranges[0].from_value, ranges[0].to_value) if ranges else None


def readme_range(text: str, numbers: dict[str, Any], share: Path) -> tuple[Any, Any] | None:
    if not text:
        return None
    if text.startswith('>='):
        return (value(text[2:].strip(), numbers, share), NO_UPPER)
    lo, sep, hi = text.partition('..')
    assert sep, f'a range is A..B or >= A, got {text!r}'
    return (value(lo, numbers, share), value(hi, numbers, share))


def call(node: Any, spin: Any, srv: type, name: str, request: Any) -> Any:
    client = node.create_client(srv, name)
    wait_for(client.service_is_ready, STARTUP, spin=spin)
    future = client.call_async(request)
    wait_for(future.done, 10.0, spin=spin)
    return future.result()


def test_every_node_has_a_table_and_every_table_a_node() -> None:
    assert sorted(readme_parameters()) == sorted(node_executables())


@pytest.mark.parametrize('executable', node_executables())
def test_readme_table_is_what_the_node_declares(executable: str, spawn: Any, node: Any,
                                                spin: Any) -> None:
    rows = {row.name: row for row in readme_parameters().get(executable, [])}
    overrides = OVERRIDES.get(executable, {})
    spawn(executable, params=overrides or None)
    names = sorted(set(call(node, spin, ListParameters, f'/{executable}/list_parameters',
                            ListParameters.Request()).result.names) - RCLPY_OWN)
    descriptors = call(node, spin, DescribeParameters, f'/{executable}/describe_parameters',
                       DescribeParameters.Request(names=names)).descriptors
    values = call(node, spin, GetParameters, f'/{executable}/get_parameters',
                  GetParameters.Request(names=names)).values
    declared = {n: parameter_value_to_python(v) for n, v in zip(names, values)}
    assert sorted(rows) == names, f'README rows of {executable} != its parameters'
    share = share_dir()
    numbers = {n: v for n, v in declared.items()
               if isinstance(v, (int, float)) and not isinstance(v, bool)}
    for name, descriptor in zip(names, descriptors):
        row, actual = rows[name], declared[name]
        if name not in overrides:
            written = value(row.default, numbers, share)
            assert (type(written), written) == (type(actual), actual), (
                f'{executable} {name}: README default `{row.default}`, declared {actual!r}')
        assert readme_range(row.range, numbers, share) == declared_range(descriptor), (
            f'{executable} {name}: README range `{row.range}`')
        assert row.read_only == descriptor.read_only, f'{executable} {name}: read-only'


def launch_arguments() -> dict[str, str]:
    """``DeclareLaunchArgument(name, default_value=...)`` of launch/lab.launch.py."""
    tree = ast.parse((ROOT / 'launch' / 'lab.launch.py').read_text())
    found = {}
    for call_ in ast.walk(tree):
        if isinstance(call_, ast.Call) and getattr(call_.func, 'id', '') == \
                'DeclareLaunchArgument':
            name = ast.literal_eval(call_.args[0])
            default = next(k.value for k in call_.keywords if k.arg == 'default_value')
            found[name] = ast.literal_eval(default) if isinstance(default, ast.Constant) \
                else ast.unparse(default)
    return found


def test_readme_launch_arguments_are_the_launch_files() -> None:
    begin, end = '<!-- launch-arguments: begin -->', '<!-- launch-arguments: end -->'
    assert begin in README and end in README, 'README has no launch-arguments table'
    block = README.split(begin)[1].split(end)[0]
    rows = {code(cells[0]): code(cells[1]) for cells in table_rows(block)}
    declared = launch_arguments()
    names = available(ROOT / 'config')
    assert declared['scenario'] == 'names[0]'  # the first scenario in order
    declared['scenario'] = names[0]
    assert rows == {name: default or "''" for name, default in declared.items()}
    scenario_text = next(cells[2] for cells in table_rows(block)
                         if code(cells[0]) == 'scenario')
    assert scenario_text.startswith(', '.join(names[:-1]) + f' or {names[-1]}:'), names
