"""The command timeline: exact poses at any stamp, windows, timeout, limits, re-integration."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
from numpy.testing import assert_allclose
import pytest

from planar_robot import drive_pieces
from planar_robot import kinematics as k
from planar_robot.drive_config import DriveConfig, DriveConfigError
from planar_robot.drive_model import (
    DriveModel,
    FutureCommandError,
    NonFiniteCommandError,
    StaleCommandError,
    StampOutOfRangeError,
    command_schedule,
)
from planar_robot.se2 import wrap_angle
from planar_robot.testing.reference import lab_step

LAB_ACTIONS = np.array([
    [0.1, 0.5, 2.0], [0.5, 0.1, 2.0], [0.2, 0.2, 2.0], [1.0, 0.0, 4.0],
    [0.4, 0.4, 2.0], [0.2, -0.2, 2.0], [0.5, 0.5, 2.0],
])
LAB_START = np.array([0.0, 0.0, np.pi / 4])
L = 0.5
R = 0.05
S = 1_000_000_000
T0 = 1_700_000_000 * S  # a realistic ROS time, so int-ns arithmetic matters
# Wide windows: these tests feed whole sequences at once, `now` = the start.
WIDE = DriveConfig(wheel_separation=L, wheel_radius=R, cmd_timeout=0.0, look_ahead=100.0,
                   look_back=100.0)


def pose_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|dx|, |dy|, |wrapped dtheta| of poses (..., 3)."""
    d = np.abs(np.asarray(a) - np.asarray(b))
    d[..., 2] = np.abs(wrap_angle(np.asarray(a)[..., 2] - np.asarray(b)[..., 2]))
    return d


def boundaries_ns(actions: np.ndarray) -> list[int]:
    return [T0 + round(s * S) for s in np.concatenate([[0.0], np.cumsum(actions[:, 2])])]


def feed(model: DriveModel, actions: np.ndarray, period: float | None = None,
         now: int = T0) -> None:
    """Command ``actions`` from T0 (streamed every ``period`` s), then a zero at the end."""
    b = boundaries_ns(actions)
    for (vl, vr, _), start, end in zip(actions, b[:-1], b[1:]):
        stamps = [start] if period is None else range(start, end, round(period * S))
        for stamp in stamps:
            model.command(vl, vr, stamp, now)
    model.command(0.0, 0.0, b[-1], now)


def sample_stamps(rng: np.random.Generator, n: int, total: float) -> list[int]:
    return sorted(T0 + int(x) for x in rng.integers(-S, round((total + 2) * S), n))


def test_no_command_stands_still() -> None:
    model = DriveModel(WIDE, LAB_START, T0)
    for stamp in (T0, T0 + 1, T0 + 10 * S):
        state = model.state_at(stamp)
        assert_allclose(state.pose, LAB_START, rtol=0, atol=0)
        assert state.v == 0.0 and state.w == 0.0
        assert_allclose(state.wheel_angles, [0.0, 0.0], atol=0)


@pytest.mark.parametrize('period', [None, 0.05, 0.013])
def test_lab_sequence_matches_closed_form_at_any_stamp(period: float | None) -> None:
    model = DriveModel(WIDE, LAB_START, T0 - S)
    feed(model, LAB_ACTIONS, period)
    rng = np.random.default_rng(3)
    stamps = sample_stamps(rng, 400, 16.0) + boundaries_ns(LAB_ACTIONS)
    got = np.array([model.state_at(s).pose for s in stamps])
    want = k.pose_at(LAB_START, LAB_ACTIONS, L, [(s - T0) / S for s in stamps])
    assert pose_error(got, want).max() < 1e-12
    final = model.state_at(T0 + 20 * S).pose
    assert_allclose(final, k.simulate(LAB_START, LAB_ACTIONS, L).poses[-1], atol=1e-12)


def test_twist_and_wheel_speeds_are_the_active_command() -> None:
    model = DriveModel(WIDE, LAB_START, T0 - S)
    feed(model, LAB_ACTIONS)
    b = boundaries_ns(LAB_ACTIONS)
    for (vl, vr, _), start in zip(LAB_ACTIONS, b):
        state = model.state_at(start + S // 2)
        assert_allclose(state.wheel_speeds, [vl, vr], atol=0)
        v, w = k.wheels_to_body(vl, vr, L)
        assert state.v == pytest.approx(float(v), abs=1e-15)
        assert state.w == pytest.approx(float(w), abs=1e-15)
    assert_allclose(model.state_at(b[-1]).wheel_speeds, [0.0, 0.0], atol=0)


def test_wheel_angles_integrate_rim_speed_over_radius() -> None:
    model = DriveModel(WIDE, LAB_START, T0 - S)
    feed(model, LAB_ACTIONS, 0.05)
    travelled = (LAB_ACTIONS[:, :2] * LAB_ACTIONS[:, 2:]).sum(axis=0)
    assert_allclose(model.state_at(T0 + 30 * S).wheel_angles, travelled / R, atol=1e-12)
    # Half way through the first action.
    assert_allclose(model.state_at(T0 + S).wheel_angles, LAB_ACTIONS[0, :2] * 1.0 / R,
                    atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_result_does_not_depend_on_arrival_order(seed: int) -> None:
    rng = np.random.default_rng(seed)
    cfg = DriveConfig(wheel_separation=L, wheel_radius=R, cmd_timeout=0.3, look_ahead=100.0,
                      look_back=100.0, max_wheel_speed=0.8, max_wheel_acceleration=2.0,
                      acceleration_step=0.01)
    n = 12
    stamps = sorted(set(T0 + int(x) for x in rng.integers(1, 5 * S, n)))
    speeds = rng.uniform(-1.0, 1.0, (len(stamps), 2))
    in_order = DriveModel(cfg, LAB_START, T0)
    for stamp, (vl, vr) in zip(stamps, speeds):
        in_order.command(vl, vr, stamp, T0)
    shuffled = DriveModel(cfg, LAB_START, T0)
    for i in rng.permutation(len(stamps)):
        shuffled.command(*speeds[i], stamps[i], T0)
    for stamp in sample_stamps(rng, 60, 5.0):
        if stamp < T0:
            continue
        a, b = in_order.state_at(stamp), shuffled.state_at(stamp)
        assert pose_error(a.pose, b.pose).max() < 1e-12
        assert_allclose(a.wheel_speeds, b.wheel_speeds, atol=1e-15)
        assert_allclose(a.wheel_angles, b.wheel_angles, atol=1e-10)


def test_late_command_is_integrated_from_its_stamp() -> None:
    cfg = DriveConfig(wheel_separation=L, wheel_radius=R, cmd_timeout=0.0, look_back=0.25)
    model = DriveModel(cfg, LAB_START, T0)
    model.command(0.3, 0.3, T0 + S, T0 + S)
    seen = model.state_at(T0 + S + 100_000_000)  # published before the late one arrived
    # Stamped 0.05 s after the first, it arrives 0.1 s after its stamp.
    model.command(0.1, 0.5, T0 + S + 50_000_000, T0 + S + 150_000_000)
    actions = [[0.0, 0.0, 1.0], [0.3, 0.3, 0.05], [0.1, 0.5, 10.0]]
    for dt in (0.0, 0.01, 0.05, 0.07, 0.1, 0.5, 3.0):
        stamp = T0 + S + round(dt * S)
        want = k.pose_at(LAB_START, actions, L, 1.0 + dt)
        assert pose_error(model.state_at(stamp).pose, want).max() < 1e-12
    assert pose_error(seen.pose, model.state_at(seen.stamp_ns).pose).max() > 1e-4


def test_late_command_applies_on_arrival_by_default_and_changes_no_given_state() -> None:
    """look_back 0 (the default): causal; the late command takes effect when it arrives."""
    model = DriveModel(DriveConfig(wheel_separation=L, wheel_radius=R), LAB_START, T0)
    model.command(0.3, 0.3, T0 + S, T0 + S)
    given = [model.state_at(T0 + S + d) for d in (0, 50_000_000, 100_000_000, 150_000_000)]
    # Stamped 0.05 s after the first, it arrives 0.1 s after its stamp.
    cmd = model.command(0.1, 0.5, T0 + S + 50_000_000, T0 + S + 150_000_000)
    assert (cmd.stamp_ns, cmd.late_ns) == (T0 + S + 150_000_000, 100_000_000)
    for state in given:  # what was given for stamps up to the arrival stands
        assert_allclose(model.state_at(state.stamp_ns).pose, state.pose, rtol=0, atol=0)
    actions = [[0.0, 0.0, 1.0], [0.3, 0.3, 0.15], [0.1, 0.5, 0.3]]
    for dt in (0.15, 0.2, 0.45):
        want = k.pose_at(LAB_START, actions, L, 1.0 + dt)
        assert pose_error(model.state_at(T0 + S + round(dt * S)).pose, want).max() < 1e-12
    assert model.command(0.2, 0.2, T0 + 2 * S, T0 + 2 * S).late_ns == 0


def test_late_command_older_than_cmd_timeout_or_the_start_is_stale() -> None:
    model = DriveModel(DriveConfig(wheel_separation=L, wheel_radius=R, cmd_timeout=0.5),
                       LAB_START, T0)
    model.command(0.3, 0.3, T0 + S, T0 + S)
    before = model.state_at(T0 + 3 * S).pose
    with pytest.raises(StaleCommandError, match='cmd_timeout'):  # it would have expired
        model.command(1.0, 0.0, T0 + 2 * S - S // 2, T0 + 2 * S)
    model.command(0.2, 0.2, T0 + 2 * S - S // 2 + 1, T0 + 2 * S)  # 1 ns younger: applied
    untimed = DriveModel(DriveConfig(wheel_separation=L, wheel_radius=R, cmd_timeout=0.0),
                         LAB_START, T0)
    with pytest.raises(StaleCommandError, match="before the timeline's start"):
        untimed.command(1.0, 1.0, T0 - 1, T0 + S)  # 1970 is not late, it is garbage
    assert untimed.pending == 0
    assert pose_error(before, model.state_at(T0 + 3 * S).pose).max() > 0.0
    assert model.pending == 2


def test_command_older_than_look_back_is_rejected_and_changes_nothing() -> None:
    cfg = DriveConfig(wheel_separation=L, wheel_radius=R, look_back=0.25)
    model = DriveModel(cfg, LAB_START, T0)
    model.command(0.3, 0.3, T0 + S, T0 + S)
    before = model.state_at(T0 + S + S // 10).pose
    with pytest.raises(StaleCommandError, match='look_back'):
        model.command(1.0, 0.0, T0 + S - 260_000_000, T0 + S)
    # Just inside the window is fine.
    model.command(0.2, 0.2, T0 + S - 240_000_000, T0 + S)
    with pytest.raises(StaleCommandError):  # before the model's start
        DriveModel(cfg, LAB_START, T0).command(0.1, 0.1, T0 - 1, T0)
    assert model.pending == 2
    assert pose_error(before, model.state_at(T0 + S + S // 10).pose).max() > 0.0


def test_command_beyond_look_ahead_is_rejected() -> None:
    cfg = DriveConfig(wheel_separation=L, wheel_radius=R, look_ahead=1.0)
    model = DriveModel(cfg, LAB_START, T0)
    with pytest.raises(FutureCommandError, match='look_ahead'):
        model.command(0.3, 0.3, T0 + S + 1, T0)
    model.command(0.3, 0.3, T0 + S, T0)
    assert model.pending == 1


def test_future_command_waits_for_its_stamp() -> None:
    model = DriveModel(DriveConfig(wheel_separation=L, wheel_radius=R), LAB_START, T0)
    model.command(0.4, 0.4, T0 + S // 2, T0)
    assert_allclose(model.state_at(T0 + S // 2).pose, LAB_START, atol=0)
    want = k.pose_at(LAB_START, [[0, 0, 0.5], [0.4, 0.4, 0.2]], L, 0.7)
    assert pose_error(model.state_at(T0 + 700_000_000).pose, want).max() < 1e-12


@pytest.mark.parametrize('bad', [np.nan, np.inf, -np.inf])
def test_non_finite_command_is_rejected(bad: float) -> None:
    model = DriveModel(DriveConfig(wheel_separation=L, wheel_radius=R), LAB_START, T0)
    model.command(0.2, 0.3, T0 + 1, T0 + 1)
    before = model.state_at(T0 + S // 4)
    with pytest.raises(NonFiniteCommandError):
        model.command(bad, 0.1, T0 + 2, T0 + 2)
    with pytest.raises(NonFiniteCommandError):
        model.command_wheel('right', bad, T0 + 3)
    after = model.state_at(T0 + S // 4)
    assert_allclose(after.pose, before.pose, atol=0)
    assert np.all(np.isfinite(after.pose))
    assert model.pending == 1


def test_zero_stamp_means_now() -> None:
    model = DriveModel(DriveConfig(wheel_separation=L, wheel_radius=R), LAB_START, T0)
    cmd = model.command(0.2, 0.2, 0, T0 + S)
    assert cmd.stamp_ns == T0 + S
    assert_allclose(model.state_at(T0 + S).pose, LAB_START, atol=0)
    assert model.state_at(T0 + S).v == pytest.approx(0.2)


@pytest.mark.parametrize('timeout', [0.5, 0.2])
def test_silence_longer_than_cmd_timeout_stops_the_wheels(timeout: float) -> None:
    cfg = DriveConfig(wheel_separation=L, wheel_radius=R, cmd_timeout=timeout)
    model = DriveModel(cfg, LAB_START, T0)
    model.command(0.1, 0.3, T0 + S, T0 + S)
    model.command(0.1, 0.3, T0 + S + S // 10, T0 + S + S // 10)  # one refresh
    stop = 1.1 + timeout
    want = k.pose_at(LAB_START, [[0, 0, 1.0], [0.1, 0.3, stop - 1.0]], L, stop)
    for t in (stop, stop + 0.001, stop + 5.0):
        state = model.state_at(T0 + round(t * S))
        assert pose_error(state.pose, want).max() < 1e-12
        assert_allclose(state.wheel_speeds, [0.0, 0.0], atol=0)
    assert model.target_at(T0 + round((stop + 1) * S)) == (0.0, 0.0)
    assert model.state_at(T0 + round((stop - 0.001) * S)).v == pytest.approx(0.2)


def test_cmd_timeout_zero_holds_forever() -> None:
    model = DriveModel(WIDE, LAB_START, T0)
    model.command(0.2, 0.2, T0 + 1, T0)
    assert model.state_at(T0 + 3600 * S).v == pytest.approx(0.2)


def test_speed_limit_scales_both_wheels() -> None:
    cfg = DriveConfig(wheel_separation=L, wheel_radius=R, max_wheel_speed=0.5)
    model = DriveModel(cfg, LAB_START, T0)
    cmd = model.command(1.0, 0.5, T0 + 1, T0)
    assert cmd.limited
    assert (cmd.v_left, cmd.v_right) == (0.5, 0.25)
    assert_allclose(model.state_at(T0 + S // 10).wheel_speeds, [0.5, 0.25], atol=0)
    assert not model.command(0.5, -0.5, T0 + 2, T0).limited


def test_acceleration_limit_is_a_staircase_of_exact_pieces() -> None:
    step, accel = 0.01, 2.0
    cfg = DriveConfig(wheel_separation=L, wheel_radius=R, cmd_timeout=0.0, max_wheel_speed=1.0,
                      max_wheel_acceleration=accel, acceleration_step=step)
    model = DriveModel(cfg, LAB_START, T0)
    model.command(0.1, 0.25, T0 + S, T0)
    # Left reaches 0.1 in 5 steps of 0.02 m/s, right 0.25 in 13 (the last one partial),
    # each step starting at the command's stamp (the first one is taken at once).
    rows = [[0.0, 0.0, 1.0]]
    for i in range(1, 13):
        rows.append([min(0.02 * i, 0.1), 0.02 * i, step])
    rows.append([0.1, 0.25, 10.0])
    for t in (1.0, 1.005, 1.05, 1.1, 1.125, 1.13, 1.2, 2.0, 5.0):
        stamp = T0 + round(t * S)
        want = k.pose_at(LAB_START, rows, L, t)
        assert pose_error(model.state_at(stamp).pose, want).max() < 1e-12
    assert_allclose(model.state_at(T0 + S + 5_000_000).wheel_speeds, [0.02, 0.02], atol=1e-15)
    assert_allclose(model.state_at(T0 + S + 115_000_000).wheel_speeds, [0.1, 0.24], atol=1e-15)
    assert_allclose(model.state_at(T0 + S + 120_000_000).wheel_speeds, [0.1, 0.25], atol=0)


def test_forget_keeps_the_window_and_drops_older_history() -> None:
    cfg = DriveConfig(wheel_separation=L, wheel_radius=R, cmd_timeout=0.0, look_back=0.25,
                      look_ahead=100.0)
    full = DriveModel(cfg, LAB_START, T0 - S)
    feed(full, LAB_ACTIONS, 0.05, now=T0)
    pruned = DriveModel(cfg, LAB_START, T0 - S)
    feed(pruned, LAB_ACTIONS, 0.05, now=T0)
    now = T0 + 7 * S
    pruned.forget(now)
    assert pruned.start_ns <= now - S // 4
    assert pruned.start_ns > now - S // 4 - 50_000_001
    assert pruned.pending < full.pending
    for stamp in range(now - S // 4, T0 + 17 * S, 37_000_000):
        assert pose_error(pruned.state_at(stamp).pose, full.state_at(stamp).pose).max() < 1e-12
    with pytest.raises(StampOutOfRangeError):
        pruned.state_at(pruned.start_ns - 1)


def test_reset_returns_to_the_pose_and_drops_commands() -> None:
    model = DriveModel(DriveConfig(wheel_separation=L, wheel_radius=R), LAB_START, T0)
    model.command(0.3, 0.1, T0 + 1, T0 + 1)
    model.command(0.3, 0.1, T0 + S, T0 + 1)
    pose = np.array([1.0, -2.0, 0.5])
    model.reset(pose, T0 + S // 2)
    assert model.pending == 0
    state = model.state_at(T0 + 2 * S)
    assert_allclose(state.pose, pose, atol=0)
    assert_allclose(state.wheel_angles, [0.0, 0.0], atol=0)
    assert state.v == 0.0


def test_reconfigure_applies_from_now_and_keeps_future_commands() -> None:
    cfg = DriveConfig(wheel_separation=L, wheel_radius=R, cmd_timeout=0.5)
    model = DriveModel(cfg, LAB_START, T0 - S)
    model.command(0.2, 0.2, T0, T0)
    model.command(0.4, 0.1, T0 + S // 4, T0)  # in the future when reconfigured
    now = T0 + S // 10
    before = model.state_at(now).pose
    model.reconfigure(DriveConfig(wheel_separation=L, wheel_radius=R, cmd_timeout=2.0), now)
    assert model.start_ns == now
    assert_allclose(model.state_at(now).pose, before, atol=1e-15)
    # The future command is kept, and the new timeout holds it past the old 0.5 s.
    t = 1.5
    want = k.pose_at(LAB_START, [[0.2, 0.2, 0.25], [0.4, 0.1, 5.0]], L, t)
    assert pose_error(model.state_at(T0 + round(t * S)).pose, want).max() < 1e-12
    with pytest.raises(StaleCommandError):
        model.command(0.0, 0.0, now - 1, now)


def test_reconfigure_with_a_speed_limit_limits_the_held_command() -> None:
    model = DriveModel(WIDE, LAB_START, T0)
    model.command(1.0, 1.0, T0 + 1, T0)
    limited = DriveConfig(wheel_separation=L, wheel_radius=R, cmd_timeout=0.0,
                          max_wheel_speed=0.5)
    model.reconfigure(limited, T0 + S)
    assert_allclose(model.state_at(T0 + 2 * S).wheel_speeds, [0.5, 0.5], atol=0)


def test_command_wheel_keeps_the_other_wheel() -> None:
    model = DriveModel(DriveConfig(wheel_separation=L, wheel_radius=R), LAB_START, T0)
    model.command_wheel('left', 0.2, T0 + 10)
    model.command_wheel('right', 0.4, T0 + 20)
    assert model.target_at(T0 + 30) == (0.2, 0.4)
    want = k.pose_at(LAB_START, [[0, 0, 1e-8], [0.2, 0.0, 1e-8], [0.2, 0.4, 10.0]], L, 0.3)
    assert pose_error(model.state_at(T0 + 300_000_000).pose, want).max() < 1e-12
    with pytest.raises(ValueError, match='side'):
        model.command_wheel('middle', 0.1, T0 + 40)


def test_ties_at_one_stamp_take_the_latest_arrival() -> None:
    model = DriveModel(DriveConfig(wheel_separation=L, wheel_radius=R), LAB_START, T0)
    model.command(0.5, 0.5, T0 + 1, T0)
    model.command(0.1, 0.2, T0 + 1, T0)
    assert model.target_at(T0 + 2) == (0.1, 0.2)


@pytest.mark.parametrize(('field', 'value'), [
    ('wheel_separation', 0.0), ('wheel_separation', -0.5), ('wheel_radius', 0.0),
    ('wheel_radius', np.nan), ('cmd_timeout', -1.0), ('max_wheel_speed', np.inf),
    ('look_back', -0.1), ('look_ahead', np.nan), ('acceleration_step', 0.0),
])
def test_bad_config_names_the_field(field: str, value: float) -> None:
    with pytest.raises(DriveConfigError, match=field) as info:
        DriveConfig(**{field: value})
    assert info.value.field == field
    assert isinstance(info.value, ValueError)


def test_acceleration_limit_needs_a_finite_ramp() -> None:
    with pytest.raises(DriveConfigError, match='max_wheel_speed'):
        DriveConfig(max_wheel_acceleration=1.0)
    with pytest.raises(DriveConfigError, match='acceleration_step'):
        DriveConfig(max_wheel_speed=100.0, max_wheel_acceleration=0.01, acceleration_step=1e-3)


def test_command_schedule_streams_each_action_from_its_boundary() -> None:
    actions = np.array([[0.1, 0.5, 0.12], [0.0, 0.0, 0.0], [0.3, -0.3, 0.1]])
    stamps, speeds = command_schedule(actions, T0, 50_000_000)
    assert stamps.tolist() == [T0, T0 + 50_000_000, T0 + 100_000_000,
                               T0 + 120_000_000, T0 + 170_000_000, T0 + 220_000_000]
    assert_allclose(speeds, [[0.1, 0.5]] * 3 + [[0.3, -0.3]] * 2 + [[0.0, 0.0]], atol=0)


def test_command_schedule_drives_the_lab_exactly() -> None:
    stamps, speeds = command_schedule(LAB_ACTIONS, T0, 50_000_000)
    assert len(stamps) == 16 * 20 + 1
    assert set(boundaries_ns(LAB_ACTIONS)) <= set(stamps.tolist())
    model = DriveModel(DriveConfig(wheel_separation=L, wheel_radius=R), LAB_START, T0 - S)
    for stamp, (vl, vr) in zip(stamps, speeds):  # each sent 0.2 s ahead of its stamp
        model.command(vl, vr, int(stamp), int(stamp) - 200_000_000)
    probe = sample_stamps(np.random.default_rng(5), 300, 16.0)
    got = np.array([model.state_at(s).pose for s in probe])
    want = k.pose_at(LAB_START, LAB_ACTIONS, L, [(s - T0) / S for s in probe])
    assert pose_error(got, want).max() < 1e-12


@pytest.mark.parametrize('period', [0, -5])
def test_command_schedule_needs_a_positive_period(period: int) -> None:
    with pytest.raises(ValueError, match='period_ns'):
        command_schedule(LAB_ACTIONS, T0, period)


def test_continue_from_the_last_state_after_a_clock_jump_keeps_moving() -> None:
    """A held 1 m/s for 3.98 s, then the clock jumps 100 s back: on from (3.98, 0, 0)."""
    cfg = DriveConfig(wheel_separation=L, wheel_radius=R, cmd_timeout=0.0)
    model = DriveModel(cfg, [0.0, 0.0, 0.0], T0)
    model.command(1.0, 1.0, T0, T0)
    for stamp in range(T0, T0 + 3_980_000_001, 20_000_000):  # published every 20 ms
        last = model.state_at(stamp)
        model.forget(stamp)
    model.command(0.0, 0.0, T0 + 4 * S, last.stamp_ns)  # pending in the old time: dropped
    assert_allclose(last.pose, [3.98, 0.0, 0.0], rtol=0, atol=1e-12)
    jumped = T0 - 100 * S
    model.continue_from(last, jumped)
    after = model.state_at(jumped)
    assert_allclose(after.pose, last.pose, rtol=0, atol=1e-9)
    assert_allclose(after.wheel_angles, last.wheel_angles, rtol=0, atol=1e-9)
    assert_allclose(after.wheel_speeds, [1.0, 1.0], atol=0)
    assert model.pending == 0 and model.start_ns == jumped
    for dt in (0.001, 0.5, 2.0):  # still driving at 1 m/s, wheels turning on
        state = model.state_at(jumped + round(dt * S))
        assert_allclose(state.pose, lab_step(*last.pose, 1.0, 1.0, dt, L), rtol=0, atol=1e-9)
        assert_allclose(state.wheel_angles, last.wheel_angles + dt / R, rtol=0, atol=1e-9)
    with pytest.raises(StaleCommandError):  # stamped in the old time, before the jump
        model.command(0.0, 0.0, jumped - 1, jumped + 1)


def test_continue_from_keeps_what_is_left_of_the_cmd_timeout() -> None:
    cfg = DriveConfig(wheel_separation=L, wheel_radius=R, cmd_timeout=0.5)
    model = DriveModel(cfg, LAB_START, T0)
    model.command(0.2, 0.4, T0 + S, T0 + S)
    last = model.state_at(T0 + S + 300_000_000)  # 0.2 s of the timeout left
    jumped = T0 - 10 * S
    model.continue_from(last, jumped)
    stop = jumped + 200_000_000
    assert_allclose(model.state_at(stop - 1).wheel_speeds, [0.2, 0.4], atol=0)
    assert_allclose(model.state_at(stop).wheel_speeds, [0.0, 0.0], atol=0)
    want = lab_step(*last.pose, 0.2, 0.4, 0.2, L)
    assert_allclose(model.state_at(stop + S).pose, want, rtol=0, atol=1e-9)


def test_speed_changes_are_the_stamps_between_arcs() -> None:
    cfg = DriveConfig(wheel_separation=L, wheel_radius=R, cmd_timeout=0.5, look_ahead=5.0)
    model = DriveModel(cfg, LAB_START, T0)
    for stamp in range(T0 + S, T0 + S + 300_000_000, 50_000_000):  # a steady 20 Hz stream
        model.command(0.2, 0.4, stamp, T0)
    model.command(0.1, 0.1, T0 + S + 312_345_678, T0)  # a change between the stream's stamps
    # ... then silence: the timeout stops the wheels 0.5 s after the last command.
    stop = T0 + S + 812_345_678
    assert model.speed_changes(T0, T0 + 2 * S) == [T0 + S, T0 + S + 312_345_678, stop]
    assert model.speed_changes(T0 + S, stop) == [T0 + S + 312_345_678]  # open interval
    assert model.speed_changes(T0 + S, stop + 1) == [T0 + S + 312_345_678, stop]
    # Between two changes the motion is one arc: the state there is one step from the first.
    a, b = T0 + S + 312_345_678, stop
    mid = model.state_at((a + b) // 2).pose
    want = lab_step(*model.state_at(a).pose, 0.1, 0.1, ((a + b) // 2 - a) / S, L)
    assert_allclose(mid, want, rtol=0, atol=1e-12)


def test_speed_changes_include_each_step_of_a_ramp() -> None:
    cfg = DriveConfig(wheel_separation=L, wheel_radius=R, cmd_timeout=0.0, max_wheel_speed=1.0,
                      max_wheel_acceleration=2.0, acceleration_step=0.01)
    model = DriveModel(cfg, LAB_START, T0)
    model.command(0.1, 0.1, T0 + S, T0)  # 5 steps of 0.02 m/s, 10 ms apart
    assert model.speed_changes(T0, T0 + 2 * S) == [T0 + S + i * 10_000_000 for i in range(5)]


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_few_pieces_integrate_to_the_same_bits_as_the_vectorized_pass(seed: int) -> None:
    """``integrate_few`` (Python floats, a command in a stream) is ``integrate``, bit for bit.

    Pieces of any length, straight (the series branch of sinc), still, signed zeros, and
    headings that wrap.
    """
    rng = np.random.default_rng(seed)
    wheels = float(rng.uniform(0.01, 3.0)), float(rng.uniform(0.01, 0.5))  # separation, radius
    m = int(rng.integers(1, 9))
    starts = [T0 + int(x) for x in np.cumsum(rng.integers(0, 2 * S, m))]
    speeds = rng.uniform(-2.0, 2.0, (m, 2))
    kind = seed % 3
    if kind == 1:  # nearly straight: |w t / 2| below SERIES_BELOW
        speeds[:, 1] = speeds[:, 0] + rng.uniform(-1e-6, 1e-6, m)
    elif kind == 2:
        speeds = rng.choice([0.0, -0.0, 0.3, -0.3], (m, 2))
    pose = np.array([rng.uniform(-1e3, 1e3), rng.choice([-0.0, rng.uniform(-5.0, 5.0)]),
                     rng.choice([np.pi, -np.pi + 1e-12, rng.uniform(-np.pi, np.pi)])])
    angles = np.array([rng.choice([-0.0, rng.uniform(-1e4, 1e4)]), rng.uniform(-10.0, 10.0)])
    poses, turns = drive_pieces.integrate(pose, angles, starts, speeds.copy(), *wheels)
    few_poses, few_turns = drive_pieces.integrate_few(
        pose, angles, starts, [(float(a), float(b)) for a, b in speeds], *wheels)
    assert np.array(few_poses).tobytes() == poses.tobytes()
    assert np.array(few_turns).tobytes() == turns.tobytes()
