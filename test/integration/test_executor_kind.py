"""``common.executor_kind`` / ``make_executor``: the executor a node spins, by environment."""

from __future__ import annotations

import importlib.util
from typing import Any

import pytest
from rclpy.executors import SingleThreadedExecutor

from planar_robot.nodes.common import EXECUTOR_VARIABLE, executor_kind, make_executor

HAS_EVENTS = importlib.util.find_spec('rclpy.experimental.events_executor') is not None


@pytest.mark.parametrize(('value', 'default', 'kind'), [
    (None, 'single', 'single'), (None, 'events', 'events'), ('single', 'events', 'single'),
    ('events', 'single', 'events')])
def test_the_variable_picks_the_kind(monkeypatch: pytest.MonkeyPatch, value: str | None,
                                     default: str, kind: str) -> None:
    if value is None:
        monkeypatch.delenv(EXECUTOR_VARIABLE, raising=False)
    else:
        monkeypatch.setenv(EXECUTOR_VARIABLE, value)
    warnings: list[str] = []
    got = executor_kind(default, warn=warnings.append)
    if kind == 'events' and not HAS_EVENTS:
        assert (got, len(warnings)) == ('single', 1)
        assert 'no EventsExecutor' in warnings[0]
    else:
        assert (got, warnings) == (kind, [])


@pytest.mark.parametrize('default', ['single', 'events'])
def test_an_unknown_value_is_named_and_the_default_spun(monkeypatch: pytest.MonkeyPatch,
                                                        default: str) -> None:
    monkeypatch.setenv(EXECUTOR_VARIABLE, 'threads')
    warnings: list[str] = []
    got = executor_kind(default, warn=warnings.append)
    want = 'single' if default == 'events' and not HAS_EVENTS else default
    assert got == want
    assert warnings[0] == (f"{EXECUTOR_VARIABLE}='threads' is neither events nor single; "
                           f'spinning the default ({default})')


@pytest.mark.skipif(not HAS_EVENTS, reason='this rclpy has no rclpy.experimental.EventsExecutor')
def test_make_executor_builds_the_kind_in_the_node_context(node: Any) -> None:
    from rclpy.impl.implementation_singleton import rclpy_implementation
    events = make_executor('events', node)
    single = make_executor('single', node)
    try:
        assert isinstance(events, rclpy_implementation.EventsExecutor)
        assert isinstance(single, SingleThreadedExecutor)
        assert single.context is node.context
    finally:
        events.shutdown()
        single.shutdown()
