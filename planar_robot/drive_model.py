"""The differential-drive command timeline behind ``diffdrive_sim`` (numpy only, no ROS).

Stamped wheel speeds hold until the next command, so the pose at any stamp is an exact chain
of ICC arcs. A command stamped ahead (up to ``look_ahead``) waits for its stamp; a late one
applies on arrival (a state given never changes) unless ``look_back`` re-integrates from its
stamp; one before the timeline's start or ``cmd_timeout`` late is refused. The result is a
function of the set of commands, not of their arrival order (ties: the later arrival wins).
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right, insort
import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planar_robot._typing import SECOND_NS, Array
from planar_robot.drive_config import DriveConfig, DriveModelError
from planar_robot.drive_pieces import (
    AT_REST,
    Event,
    Hold,
    Speeds,
    integrate,
    integrate_few,
    limit,
    schedule,
)
from planar_robot.kinematics import check_actions, diffdrive, wheels_to_body
from planar_robot.se2 import check_pose, wrap_angle

__all__ = [
    'Command', 'CommandError', 'DriveModel', 'DriveState', 'FutureCommandError', 'MAX_SPEED',
    'NonFiniteCommandError', 'StaleCommandError', 'StampOutOfRangeError', 'TooFastCommandError',
    'command_schedule',
]

MAX_SPEED = 299_792_458.0  # m/s, the speed of light: faster wheels would overflow the ICC arc


class CommandError(DriveModelError):
    """A command the timeline refused; the state is unchanged."""


class NonFiniteCommandError(CommandError):
    """A command with a NaN or infinite wheel speed."""


class TooFastCommandError(CommandError):
    """A command with a wheel speed beyond ``MAX_SPEED`` (its integration would overflow)."""


class StaleCommandError(CommandError):
    """A command stamped before the look-back window (or before the kept history)."""


class FutureCommandError(CommandError):
    """A command stamped beyond the look-ahead window."""


class StampOutOfRangeError(DriveModelError):
    """A query for a stamp older than the oldest kept state."""


class DriveState(NamedTuple):
    """The base at ``stamp_ns``: pose, wheel angles and speeds, body ``v`` m/s and ``w`` rad/s.

    (3,) pose in odom (m, m, rad in (-pi, pi]); (2,) [left, right] wheel angles (rad, not
    wrapped) and rim speeds (m/s).
    """

    stamp_ns: int
    pose: Array
    wheel_angles: Array
    wheel_speeds: Array
    v: float
    w: float


class Command(NamedTuple):
    """A command as accepted: its stamp (0 became ``now``) and rim speeds after the limit.

    ``late_ns``: how long after its stamp it applied; ``asked``: the speeds before the limit.
    """

    stamp_ns: int
    v_left: float
    v_right: float
    limited: bool
    late_ns: int = 0
    asked: tuple[float, float] = (0.0, 0.0)


class _Segment(NamedTuple):
    """A piece of constant wheel speeds from ``start_ns``: the state there and what it holds.

    ``restart``: it starts at a command or timeout stamp (or the origin), so the schedule
    can be regenerated from here.
    """

    start_ns: int
    pose: Array
    wheel_angles: Array
    hold: Hold
    restart: bool


def _start(segment: _Segment) -> int:
    return segment.start_ns


class DriveModel:
    """The command timeline of one base from ``pose0`` (m, m, rad) at ``stamp_ns``, at rest."""

    def __init__(self, config: DriveConfig, pose0: ArrayLike, stamp_ns: int,
                 wheel_angles: ArrayLike = (0.0, 0.0)) -> None:
        self._config = config
        self._seq = 0
        self.reset(pose0, stamp_ns, wheel_angles)

    @property
    def config(self) -> DriveConfig:
        """The configuration in effect."""
        return self._config

    @property
    def start_ns(self) -> int:
        """The oldest stamp the timeline can answer for."""
        return self._segments[0].start_ns

    @property
    def pending(self) -> int:
        """Number of commands kept (within the look-back window or in the future)."""
        return len(self._events)

    def state_at(self, stamp_ns: int) -> DriveState:
        """The base at ``stamp_ns`` (>= ``start_ns``): the exact arc within its piece."""
        stamp_ns = int(stamp_ns)
        seg = self._segments[self._find(stamp_ns)]
        dt = (stamp_ns - seg.start_ns) / SECOND_NS
        vl, vr = seg.hold.speeds
        pose = diffdrive(seg.pose, vl, vr, dt, self._config.wheel_separation)
        speeds = np.array(seg.hold.speeds)
        angles = seg.wheel_angles + speeds * (dt / self._config.wheel_radius)
        v, w = wheels_to_body(vl, vr, self._config.wheel_separation)
        return DriveState(stamp_ns, pose, angles, speeds, float(v), float(w))

    def target_at(self, stamp_ns: int) -> Speeds:
        """Commanded (limited) rim speeds in effect at ``stamp_ns``, m/s (0 after a timeout)."""
        return self._segments[self._find(int(stamp_ns))].hold.target

    def speed_changes(self, after_ns: int, before_ns: int) -> list[int]:
        """Stamps (ns) in ``(after_ns, before_ns)`` where the wheel speeds change, increasing."""
        k = 0 if after_ns < self.start_ns else self._find(int(after_ns)) + 1
        previous = self._segments[k - 1].hold.speeds if k else self._origin.speeds
        changes = []
        for seg in self._segments[k:]:
            if seg.start_ns >= before_ns:
                break
            if seg.hold.speeds != previous:
                changes.append(seg.start_ns)
            previous = seg.hold.speeds
        return changes

    def command(self, v_left: float, v_right: float, stamp_ns: int, now_ns: int) -> Command:
        """Apply rim speeds (m/s) from ``stamp_ns`` on (0: ``now_ns``).

        Raises a ``CommandError`` subclass (state unchanged) for a non-finite speed, one
        beyond ``MAX_SPEED``, or a stamp outside the windows around ``now_ns``.
        """
        vl, vr = float(v_left), float(v_right)
        if not (math.isfinite(vl) and math.isfinite(vr)):
            raise NonFiniteCommandError(f'wheel speeds must be finite, got ({vl}, {vr}) m/s')
        if max(abs(vl), abs(vr)) > MAX_SPEED:
            raise TooFastCommandError(f'wheel speeds ({vl:g}, {vr:g}) m/s exceed the speed of '
                                      f'light ({MAX_SPEED:g} m/s)')
        now_ns = int(now_ns)
        stamp_ns = now_ns if int(stamp_ns) == 0 else int(stamp_ns)
        cfg = self._config
        if stamp_ns > now_ns + round(cfg.look_ahead * SECOND_NS):
            raise FutureCommandError(
                f'command stamped {(stamp_ns - now_ns) / SECOND_NS:.6f} s ahead: beyond '
                f'look_ahead ({cfg.look_ahead} s)')
        age = (now_ns - stamp_ns) / SECOND_NS
        look_back_ns = round(cfg.look_back * SECOND_NS)
        if look_back_ns:  # opt-in: integrated from its stamp
            if stamp_ns < now_ns - look_back_ns or stamp_ns < self.start_ns:
                raise StaleCommandError(f'command stamped {age:.6f} s ago: older than look_back '
                                        f'({cfg.look_back} s) or the kept history')
            at_ns = stamp_ns
        else:  # causal: a late one applies on arrival
            at_ns = max(stamp_ns, now_ns)
            if stamp_ns < self._origin_ns or at_ns < self.start_ns:
                raise StaleCommandError(
                    f"command stamped {age:.6f} s ago: before the timeline's start "
                    f'{(now_ns - self._origin_ns) / SECOND_NS:.6f} s ago (the start, a reset, '
                    'a reconfiguration or a clock jump)')
            if cfg.timeout_ns and now_ns - stamp_ns >= cfg.timeout_ns:
                raise StaleCommandError(f'command stamped {age:.6f} s ago: older than '
                                        f'cmd_timeout ({cfg.cmd_timeout} s), it has expired')
        limited_l, limited_r = self._limit((vl, vr))
        self._seq += 1
        insort(self._events, (at_ns, self._seq, vl, vr))
        self._regenerate(self._find(at_ns, restart=True))
        return Command(at_ns, limited_l, limited_r, (limited_l, limited_r) != (vl, vr),
                       at_ns - stamp_ns, (vl, vr))

    def command_wheel(self, side: str, speed: float, now_ns: int) -> Command:
        """Set one wheel's rim speed (m/s) at ``now_ns``; the other keeps its current target."""
        if side not in ('left', 'right'):
            raise ValueError(f"side must be 'left' or 'right', got {side!r}")
        vl, vr = self.target_at(max(int(now_ns), self.start_ns))
        vl, vr = (speed, vr) if side == 'left' else (vl, speed)
        return self.command(vl, vr, now_ns, now_ns)

    def forget(self, now_ns: int) -> None:
        """Drop history older than the look-back window before ``now_ns`` (keeps memory flat)."""
        cutoff = int(now_ns) - round(self._config.look_back * SECOND_NS)
        if cutoff < self.start_ns:
            return
        r = self._find(cutoff, restart=True)
        if r == 0:
            return
        self._origin = self._segments[r - 1].hold
        del self._events[:bisect_left(self._events, (self._segments[r].start_ns,))]
        del self._segments[:r]

    def reset(self, pose: ArrayLike, stamp_ns: int, wheel_angles: ArrayLike = (0.0, 0.0)) -> None:
        """Start over at ``pose`` at ``stamp_ns`` with the wheels at rest; drop all commands."""
        p = check_pose(pose, 'pose')
        if p.shape != (3,):
            raise ValueError(f'pose must be one pose [x, y, theta], got shape {p.shape}')
        a = np.asarray(wheel_angles, dtype=np.float64)
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise ValueError(f'wheel_angles must be 2 finite angles, got {a.tolist()}')
        self._events: list[Event] = []
        self._origin = AT_REST  # the hold entering the first segment
        self._origin_ns = int(stamp_ns)  # the timeline's start (forget keeps it)
        pose0 = np.array([p[0], p[1], float(wrap_angle(p[2]))])
        self._segments = [_Segment(int(stamp_ns), pose0, a.copy(), AT_REST, True)]

    def reconfigure(self, config: DriveConfig, now_ns: int) -> None:
        """Use ``config`` from ``now_ns`` on, the oldest kept state; later commands are kept."""
        now_ns = max(int(now_ns), self.start_ns)
        state = self.state_at(now_ns)
        entering = self._hold_entering(now_ns)
        self._config = config
        self._origin = Hold(entering.speeds, self._limit(entering.target), entering.last_cmd_ns)
        del self._events[:bisect_left(self._events, (now_ns,))]
        self._origin_ns = now_ns
        self._segments = [_Segment(now_ns, state.pose, state.wheel_angles, self._origin, True)]
        self._regenerate(0)

    def continue_from(self, state: DriveState, stamp_ns: int) -> None:
        """Go on at ``stamp_ns`` from ``state`` as if no time had passed; drop pending commands.

        For a clock jump: the command in effect and what is left of its ``cmd_timeout`` move
        with the clock; commands stamped before ``stamp_ns`` are refused from now on.
        """
        stamp_ns = int(stamp_ns)
        hold = self._segments[self._find(max(int(state.stamp_ns), self.start_ns))].hold
        shift = stamp_ns - int(state.stamp_ns)
        self._origin = Hold((float(state.wheel_speeds[0]), float(state.wheel_speeds[1])),
                             hold.target,
                             None if hold.last_cmd_ns is None else hold.last_cmd_ns + shift)
        self._origin_ns = stamp_ns
        self._events = []
        self._segments = [_Segment(stamp_ns, np.array(state.pose, dtype=np.float64),
                                   np.array(state.wheel_angles, dtype=np.float64),
                                   self._origin, True)]
        self._regenerate(0)

    def _find(self, stamp_ns: int, restart: bool = False) -> int:
        """Index of the segment holding ``stamp_ns`` (``restart``: the last restart point)."""
        if stamp_ns < self._segments[0].start_ns:
            raise StampOutOfRangeError(
                f'stamp {stamp_ns} ns is {(self.start_ns - stamp_ns) / SECOND_NS:.6f} s '
                'before the oldest kept state')
        k = bisect_right(self._segments, stamp_ns, key=_start) - 1
        while restart and not self._segments[k].restart:
            k -= 1
        return k

    def _limit(self, speeds: Speeds) -> Speeds:
        return limit(speeds, self._config.max_wheel_speed)

    def _hold_entering(self, stamp_ns: int) -> Hold:
        """The hold just before ``stamp_ns`` (before the commands stamped there)."""
        k = self._find(stamp_ns)
        if self._segments[k].start_ns < stamp_ns:
            return self._segments[k].hold
        return self._segments[k - 1].hold if k else self._origin

    def _regenerate(self, r: int) -> None:
        """Rebuild every segment from restart segment ``r`` on."""
        seg = self._segments[r]
        entering = self._segments[r - 1].hold if r else self._origin
        events = self._events[bisect_left(self._events, (seg.start_ns,)):]
        cfg = self._config
        starts, holds, restarts = schedule(
            seg.start_ns, entering, events, timeout_ns=cfg.timeout_ns, step_ns=cfg.step_ns,
            dv=cfg.max_wheel_acceleration * cfg.acceleration_step,
            max_wheel_speed=cfg.max_wheel_speed)
        if len(starts) <= FEW_PIECES:  # a command in a stream: numpy's call overhead dominates
            poses, angles = integrate_few(seg.pose, seg.wheel_angles, starts,
                                          [h.speeds for h in holds], cfg.wheel_separation,
                                          cfg.wheel_radius)
        else:
            speeds = np.array([h.speeds for h in holds], dtype=np.float64).reshape(-1, 2)
            poses, angles = integrate(seg.pose, seg.wheel_angles, starts, speeds,
                                      cfg.wheel_separation, cfg.wheel_radius)
        self._segments[r:] = [_Segment(t, pose, ang, hold, rs) for t, pose, ang, hold, rs
                              in zip(starts, poses, angles, holds, restarts)]

FEW_PIECES = 8  # up to this many pieces a regeneration integrates on Python floats (integrate_few)


def command_schedule(actions: ArrayLike, t0_ns: int, period_ns: int,
                     ) -> tuple[NDArray[np.int64], Array]:
    """``(N,)`` stamps (ns) and ``(N, 2)`` rim speeds (m/s) that drive ``actions``.

    Each action is sent at its start and every ``period_ns`` in it; a zero command ends them.
    """
    a = check_actions(actions)
    if not period_ns > 0:
        raise ValueError(f'period_ns must be > 0, got {period_ns}')
    durations = [round(float(d) * SECOND_NS) for d in a[:, 2]]
    bounds = np.concatenate([[0], np.cumsum(durations, dtype=np.int64)]) + int(t0_ns)
    stamps, speeds = [], []
    for (vl, vr, _), start, end in zip(a, bounds[:-1], bounds[1:]):
        if end > start:
            block = np.arange(start, end, int(period_ns), dtype=np.int64)
            stamps.append(block)
            speeds.append(np.tile([vl, vr], (len(block), 1)))
    stamps.append(bounds[-1:])
    speeds.append(np.zeros((1, 2)))
    return np.concatenate(stamps), np.concatenate(speeds)
