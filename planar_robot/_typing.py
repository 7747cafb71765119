"""Types and constants shared by the whole package (numpy only, no ROS)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ['SECOND_NS', 'TIME_MAX_NS', 'Array', 'FieldError', 'IntArray', 'sec_nanosec',
           'seconds', 'stamp_to_ns']

Array = NDArray[np.float64]  # a float64 array; docstrings give its shape, frame and unit
IntArray = NDArray[np.int64]  # an int64 array (stamps in nanoseconds)
SECOND_NS = 1_000_000_000  # nanoseconds in a second: ROS time is integer nanoseconds
TIME_MAX_NS = 2**63 - 1  # the latest int64 ns (rosbag2's time_point::max)


class FieldError(ValueError):
    """A configuration with a bad field: the message is ``'<field>: <detail>'``."""

    def __init__(self, field: str, detail: str) -> None:
        super().__init__(f'{field}: {detail}')
        self.field = field
        self.detail = detail


def stamp_to_ns(stamp: object) -> int:
    """A ``builtin_interfaces/Time`` (rclpy or rosbags message: ``sec``, ``nanosec``) as ns."""
    return int(stamp.sec) * SECOND_NS + int(stamp.nanosec)  # type: ignore[attr-defined]


def sec_nanosec(ns: int) -> tuple[int, int]:
    """Integer nanoseconds as ``builtin_interfaces/Time``'s ``(sec, nanosec)``."""
    return divmod(int(ns), SECOND_NS)


def seconds(ns: int) -> str:
    """Integer nanoseconds as exact decimal seconds, ``'12.000000345'`` (no float rounding)."""
    sign = '-' if ns < 0 else ''
    whole, frac = divmod(abs(int(ns)), SECOND_NS)
    return f'{sign}{whole}.{frac:09d}'
