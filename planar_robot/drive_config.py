"""The simulated base's drive configuration: geometry and command limits, validated."""

from __future__ import annotations

from dataclasses import dataclass
import math

from planar_robot._typing import SECOND_NS, FieldError

__all__ = ['MAX_RAMP_STEPS', 'DriveConfig', 'DriveConfigError', 'DriveModelError']

MAX_RAMP_STEPS = 100_000  # most staircase steps of a full-range ramp (-max to +max)


class DriveModelError(ValueError):
    """Base of the drive model's errors."""


class DriveConfigError(DriveModelError, FieldError):
    """An invalid drive configuration; the message names the field."""


@dataclass(frozen=True)
class DriveConfig:
    """Geometry and command handling of the simulated base (SI units: m, s)."""

    wheel_separation: float = 0.5  # distance between the wheels' contact points, m (> 0)
    wheel_radius: float = 0.05  # m (> 0): rim speed to joint speed
    cmd_timeout: float = 0.5  # s after the latest command's stamp that stops the wheels (0: off)
    max_wheel_speed: float = 0.0  # largest wheel rim speed, m/s (0 disables)
    max_wheel_acceleration: float = 0.0  # rim, m/s^2 (0: off; needs max_wheel_speed)
    acceleration_step: float = 0.001  # s (> 0): one step of a limited ramp
    look_ahead: float = 1.0  # how far in the future a command may be stamped, s (>= 0)
    look_back: float = 0.0  # s (>= 0): a command this late is integrated from its stamp

    def __post_init__(self) -> None:
        """Validate every field; raise ``DriveConfigError`` naming the first bad one."""
        for name in ('wheel_separation', 'wheel_radius', 'acceleration_step'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise DriveConfigError(name, f'must be a finite number > 0, got {value}')
        for name in ('cmd_timeout', 'max_wheel_speed', 'max_wheel_acceleration', 'look_ahead',
                     'look_back'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise DriveConfigError(name, f'must be a finite number >= 0, got {value}')
        if self.max_wheel_acceleration > 0.0:
            if self.max_wheel_speed <= 0.0:
                raise DriveConfigError('max_wheel_acceleration',
                                       'an acceleration limit needs max_wheel_speed > 0')
            steps = 2.0 * self.max_wheel_speed / (self.max_wheel_acceleration
                                                  * self.acceleration_step)
            if steps > MAX_RAMP_STEPS:
                raise DriveConfigError(
                    'acceleration_step',
                    f'a full ramp would take {steps:.0f} steps (at most {MAX_RAMP_STEPS}): '
                    'raise acceleration_step or max_wheel_acceleration')

    @property
    def timeout_ns(self) -> int:
        """``cmd_timeout`` in integer nanoseconds (0: disabled)."""
        return round(self.cmd_timeout * SECOND_NS)

    @property
    def step_ns(self) -> int:
        """``acceleration_step`` in integer nanoseconds (at least 1)."""
        return max(1, round(self.acceleration_step * SECOND_NS))
