"""``common.executor_kind`` / ``make_executor``: the executor a node spins, as it chose in code."""

from __future__ import annotations

import importlib
import importlib.util
from typing import Any

import pytest
from rclpy.executors import SingleThreadedExecutor

from planar_robot.nodes.common import executor_kind, make_executor

HAS_EVENTS = importlib.util.find_spec('rclpy.experimental.events_executor') is not None
CHOICES = {'diffdrive_sim': 'single', 'foxglove_server': 'events', 'drive_script': 'events',
           'sim_clock': 'events'}
"""Each node's executor (README, "diffdrive_sim"; the modules say why)."""


@pytest.mark.parametrize(('name', 'kind'), CHOICES.items())
def test_each_node_chooses_its_executor_in_code(name: str, kind: str) -> None:
    assert importlib.import_module(f'planar_robot.nodes.{name}').EXECUTOR == kind


@pytest.mark.parametrize('kind', ['single', 'events'])
def test_the_kind_chosen_is_spun(kind: str) -> None:
    warnings: list[str] = []
    got = executor_kind(kind, warn=warnings.append)
    if kind == 'events' and not HAS_EVENTS:
        assert (got, len(warnings)) == ('single', 1)
        assert 'no EventsExecutor' in warnings[0]
    else:
        assert (got, warnings) == (kind, [])


def test_without_an_events_executor_the_single_one_is_spun_and_said(
        monkeypatch: pytest.MonkeyPatch) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, 'find_spec', lambda name, *a: None
                        if name == 'rclpy.experimental.events_executor' else real(name, *a))
    warnings: list[str] = []
    assert executor_kind('events', warn=warnings.append) == 'single'
    assert warnings == ['this rclpy has no EventsExecutor (rclpy.experimental); spinning the '
                        'SingleThreadedExecutor']


def test_an_unknown_kind_is_refused() -> None:
    with pytest.raises(ValueError, match="executor 'threads' is neither events nor single"):
        executor_kind('threads')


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
