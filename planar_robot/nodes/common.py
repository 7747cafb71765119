"""What every node shares: parameter declaration with descriptors, and the Jazzy ``main()``."""

from __future__ import annotations

from collections.abc import Callable, Sequence
import math
from pathlib import Path
import sys
import time
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
import rclpy
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

EXIT_CONFIG = 2
"""Exit status of a node refused to start for a bad configuration."""


class ConfigError(ValueError):
    """A configuration a node refuses to start with; the message names the parameter."""


PACKAGE = 'planar_robot'


def installed_file(relative: str) -> str:
    """``share/planar_robot/<relative>`` of the installed package, or '' if not installed."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        return str(Path(get_package_share_directory(PACKAGE)) / relative)
    except PackageNotFoundError:
        return ''


THROTTLE = 2.0
"""Seconds between two warnings of one kind."""


class ThrottledWarnings:
    """Warnings at most once per ``period`` s of each kind, counting the ones held back.

    Kinds are input and problem (``wheel_cmd:StaleCommandError``), so a flood of one kind
    does not hide another. Wall time (monotonic): a paused /clock cannot mute them.
    """

    def __init__(self, logger: Any, period: float = THROTTLE) -> None:
        self._logger = logger
        self._period = period
        self._last: dict[str, float] = {}
        self._held: dict[str, int] = {}

    def __call__(self, kind: str, text: str) -> None:
        """Log ``text`` as a warning unless one of ``kind`` was logged within the period."""
        now = time.monotonic()
        if now - self._last.get(kind, -math.inf) < self._period:
            self._held[kind] = self._held.get(kind, 0) + 1
            return
        self._last[kind] = now
        held = self._held.pop(kind, 0)
        self._logger.warning(text + (f' ({held} more like it since the last one)' if held
                                     else ''))


def declare(node: Node, name: str, default: Any, description: str, *,
            read_only: bool = False, min_value: float | None = None,
            max_value: float | None = None, integer: bool = False) -> Any:
    """Declare ``name`` with a descriptor (and a range when bounds are given); return its value.

    An override that violates the range or type raises ``ConfigError`` naming the parameter.
    """
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if min_value is not None or max_value is not None:
        lo = -sys.float_info.max if min_value is None else min_value
        hi = sys.float_info.max if max_value is None else max_value
        if integer:
            descriptor.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
        else:
            descriptor.floating_point_range = [
                FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    try:
        value = node.declare_parameter(name, default, descriptor).value
    except (InvalidParameterValueException, InvalidParameterTypeException,
            ParameterException) as exc:
        raise ConfigError(f'parameter {name!r}: {exc}') from None
    if value is None and default is not None:  # `-p name:=[]` overrides with NOT_SET
        raise ConfigError(f'parameter {name!r}: no value (an empty list has no type); '
                          f'expected one like {default!r}')
    return value


def require(condition: bool, name: str, message: str) -> None:
    """Raise ``ConfigError`` for parameter ``name`` unless ``condition``."""
    if not condition:
        raise ConfigError(f'parameter {name!r}: {message}')


def run(make_node: Callable[[], Node], args: Sequence[str] | None = None,
        spin: Callable[[Node], None] = rclpy.spin) -> int:
    """Init, build the node, spin until Ctrl-C or shutdown; return the exit status.

    A ``ConfigError`` (or a ``ValueError`` from the core) while building the node prints
    ``error: ...`` and returns ``EXIT_CONFIG``; so does a command line rcl refuses (a bad
    ``-p`` rule, a missing or malformed ``--params-file``).
    """
    try:
        rclpy.init(args=args)
    except RuntimeError as exc:  # rclpy's RCLError
        print(f'error: bad ROS arguments: {exc}', file=sys.stderr, flush=True)
        return EXIT_CONFIG
    node: Node | None = None
    try:
        node = make_node()
        spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:
        if node is not None:
            raise
        print(f'error: {exc}', file=sys.stderr, flush=True)
        return EXIT_CONFIG
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
