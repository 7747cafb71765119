"""The sim clock's arithmetic: pacing by wall time, the step grid, gates, wall -> sim."""

from __future__ import annotations

import struct

import pytest

from planar_robot.sim_time import (
    ClockPacer,
    GateSpecError,
    SimTimeline,
    gates_limit,
    header_stamp_ns,
    parse_gate,
)

MS = 1_000_000
S = 1_000_000_000


def test_pacer_runs_factor_times_wall_time_on_the_step_grid() -> None:
    pacer = ClockPacer(start_ns=5 * S, step_ns=MS, factor=20.0)
    assert pacer.advance(wall_ns=100 * S) == 5 * S  # the start first
    # 1.23456 ms of wall time at 20x: 24.6912 ms of sim time, floored to whole 1 ms steps
    assert pacer.advance(wall_ns=100 * S + 1_234_560) == 5 * S + 24 * MS
    assert pacer.advance(wall_ns=101 * S) == 25 * S


def test_pacer_never_goes_back_and_stops_at_its_end() -> None:
    pacer = ClockPacer(start_ns=0, step_ns=10 * MS, factor=1.0, duration_ns=S)
    pacer.advance(0)
    assert pacer.advance(S // 2) == S // 2
    assert pacer.advance(S // 4) == S // 2  # a wall time from the past: no step back
    assert not pacer.finished
    assert pacer.advance(5 * S) == S
    assert pacer.finished


def test_a_held_clock_does_not_race_to_make_up_the_lost_time() -> None:
    pacer = ClockPacer(start_ns=0, step_ns=MS, factor=10.0)
    pacer.advance(0)
    assert pacer.advance(S, limit_ns=2 * S) == 2 * S  # gated at 2 s (10 s would be due)
    assert pacer.advance(2 * S, limit_ns=2 * S) == 2 * S  # still held 1 s later
    # Released: 10x from where it stood when last held, not a jump to 20 s.
    assert pacer.advance(2 * S + 100 * MS) == 3 * S
    pacer.hold()  # paused 50 s
    assert pacer.advance(52 * S) == 3 * S
    assert pacer.advance(52 * S + 10 * MS) == 3 * S + 100 * MS


def test_factor_zero_steps_as_fast_as_the_gate_allows() -> None:
    pacer = ClockPacer(start_ns=0, step_ns=MS, factor=0.0)
    assert [pacer.advance(0) for _ in range(3)] == [MS, 2 * MS, 3 * MS]  # no gate: a step
    assert pacer.advance(0, limit_ns=3 * MS) == 3 * MS  # held
    assert pacer.advance(0, limit_ns=500 * MS + 1) == 500 * MS  # to the gate (on the grid)


@pytest.mark.parametrize('kwargs', [dict(step_ns=0, factor=1.0), dict(step_ns=1, factor=-1.0),
                                    dict(step_ns=1, factor=float('nan')),
                                    dict(step_ns=1, factor=1.0, duration_ns=-1)])
def test_pacer_refuses_bad_settings(kwargs: dict) -> None:
    with pytest.raises(ValueError, match='step|real_time_factor|duration'):
        ClockPacer(start_ns=0, **kwargs)


def test_gates_hold_ahead_or_behind_the_newest_stamp_while_published() -> None:
    ahead, behind = parse_gate('odom:0.05'), parse_gate('/robot1/wheel_cmd:-0.25')
    assert (ahead.topic, ahead.lead_ns, behind.topic, behind.lead_ns) == (
        'odom', 50 * MS, '/robot1/wheel_cmd', -250 * MS)
    assert parse_gate('odom').lead_ns == 0
    assert ahead.limit(active=False, now_ns=7 * S) is None  # no publisher: no hold
    # Publishers but no message yet: held where the clock stood (plus a positive lead).
    assert ahead.limit(active=True, now_ns=7 * S) == 7 * S + 50 * MS
    assert ahead.limit(active=True, now_ns=8 * S) == 7 * S + 50 * MS
    assert behind.limit(active=True, now_ns=7 * S) == 7 * S
    ahead.saw(9 * S)
    ahead.saw(8 * S)  # an older stamp does not lower the newest
    behind.saw(10 * S)
    assert ahead.limit(True, 0) == 9 * S + 50 * MS
    assert behind.limit(True, 0) == 10 * S - 250 * MS


def test_a_stalled_gate_is_passed_over_while_an_advancing_one_keeps_holding() -> None:
    """gate_timeout 3 s: a silent /cloud stops holding the clock; a slow /odom never does."""
    odom, cloud = parse_gate('odom:0.3'), parse_gate('cloud:0.45')
    gates, active = [odom, cloud], [True, True]
    odom.saw(0)
    # t = 0: odom (newest 0) limits the clock to 0.3 s, cloud (no message yet) to 0 + 0.45 s.
    assert gates_limit(gates, active, 0, wall_s=0.0, timeout_s=3.0) == (300 * MS, [])
    odom.saw(200 * MS)
    assert gates_limit(gates, active, 300 * MS, wall_s=1.0, timeout_s=3.0) == (450 * MS, [])
    # The clock stands at cloud's limit: held still from wall 2 s on; odom advances, slowly.
    for wall, odom_ns in ((2.0, 300 * MS), (3.5, 400 * MS), (4.9, 500 * MS)):
        odom.saw(odom_ns)
        assert gates_limit(gates, active, 450 * MS, wall, 3.0) == (450 * MS, [])
    # 3 s held still, cloud silent all along: passed over (reported once); odom still holds.
    assert gates_limit(gates, active, 450 * MS, wall_s=5.0, timeout_s=3.0) == (800 * MS, [cloud])
    # Now odom holds the clock still, but each new odom message restarts its count.
    for k in range(10):
        odom.saw((600 + 10 * k) * MS)
        assert gates_limit(gates, active, (900 + 10 * k) * MS, 10.0 + 2.9 * k, 3.0) == (
            (900 + 10 * k) * MS, [])
    # Cloud's next message re-arms it: it holds again from its stamp.
    cloud.saw(650 * MS)
    assert gates_limit(gates, active, 990 * MS, 37.0, 3.0) == (990 * MS, [])
    assert not cloud.passed
    # Without a timeout nothing is ever passed over.
    assert gates_limit(gates, active, 990 * MS, 1e6, 0.0) == (990 * MS, [])
    # A gate whose publishers left: no limit, and its pass is forgotten.
    cloud.passed = True
    assert gates_limit(gates, [True, False], 990 * MS, 1e6, 3.0) == (990 * MS, [])
    assert not cloud.passed
    # And odom, once it stops advancing, is passed over like any other.
    assert gates_limit(gates, [True, False], 990 * MS, 1e6 + 3.0, 3.0) == (None, [odom])


@pytest.mark.parametrize('spec', ['', ':0.1', 'odom:fast', 'odom:inf', 'my topic:1',
                                  'odom:4000'])
def test_bad_gate_specs_are_refused_with_the_spec(spec: str) -> None:
    with pytest.raises(GateSpecError, match='expected topic|not a number|finite'):
        parse_gate(spec)


@pytest.mark.parametrize('endianness,flag', [('<', 1), ('>', 0)])
def test_header_stamp_of_a_serialized_message(endianness: str, flag: int) -> None:
    raw = bytes([0, flag, 0, 0]) + struct.pack(endianness + 'iI', 1234, 567_890_123) + b'odom'
    assert header_stamp_ns(raw) == 1234 * S + 567_890_123
    with pytest.raises(ValueError, match='too short'):
        header_stamp_ns(raw[:11])


def test_timeline_maps_wall_to_the_clock_shown_then() -> None:
    line = SimTimeline()
    assert line.sim_at(5) is None
    for wall, sim in ((100, 0), (200, 20 * MS), (300, 40 * MS), (250, 99)):  # last: stale
        line.add(wall, sim)
    assert len(line) == 3
    assert [line.sim_at(w) for w in (99, 100, 199, 200, 299, 10**12)] == [
        None, 0, 0, 20 * MS, 20 * MS, 40 * MS]
    line.forget(250)
    assert len(line) == 2 and line.sim_at(250) == 20 * MS
