"""What every node shares: parameter declaration with descriptors, the Jazzy ``main()``, spin."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
import contextlib
import importlib.util
import math
from pathlib import Path
import sys
import time
from typing import Any, NamedTuple, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
import rclpy
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from planar_robot import PACKAGE
from planar_robot.shutdown import STOP

EXIT_CONFIG = 2
"""Exit status of a node refused to start for a bad configuration."""


NO_PUBLISHER_EVENTS = PublisherEventCallbacks(use_default_callbacks=False)
NO_SUBSCRIPTION_EVENTS = SubscriptionEventCallbacks(use_default_callbacks=False)
"""``event_callbacks`` for a hot-path endpoint: none of rclpy's default QoS event handlers.

Each is a waitable in every wait set (docs/reliability.md, "The 1 kHz stall"); the other end
still warns of an incompatible endpoint.
"""


class ConfigError(ValueError):
    """A configuration a node refuses to start with; the message names the parameter."""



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
    """Warnings at most once per ``THROTTLE`` s of each kind, counting the ones held back.

    Kinds are input and problem (``wheel_cmd:StaleCommandError``); wall time, so a paused /clock
    cannot mute them. ``warn=False`` logs at info level, throttled apart.
    """

    def __init__(self, logger: Any) -> None:
        self._logger = logger
        self._last: dict[tuple[str, bool], float] = {}
        self._held: dict[tuple[str, bool], int] = {}

    def __call__(self, kind: str, text: str, *, warn: bool = True) -> None:
        """Log ``text`` unless one of ``kind`` was logged within the period."""
        now = time.monotonic()
        key = (kind, warn)
        if now - self._last.get(key, -math.inf) < THROTTLE:
            self._held[key] = self._held.get(key, 0) + 1
            return
        self._last[key] = now
        held = self._held.pop(key, 0)
        text += f' ({held} more like it since the last one)' if held else ''
        # two calls: rclpy's logger refuses two severities from one line of code
        if warn:
            self._logger.warning(text)
        else:
            self._logger.info(text)


def declare(node: Node, name: str, default: Any, description: str,
            read_only: bool = False, min_value: float | None = None,
            max_value: float | None = None, integer: bool = False) -> Any:
    """Declare ``name`` with a descriptor (a range if bounds are given); its value.

    ``ConfigError`` names the parameter if an override violates its range or type.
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


class Param(NamedTuple):
    """One row of a node's parameter table: ``declare``'s arguments."""

    name: str
    default: Any
    description: str
    read_only: bool = False
    min_value: float | None = None
    max_value: float | None = None
    integer: bool = False


def declare_all(node: Node, table: Iterable[Param]) -> dict[str, Any]:
    """``declare`` every row of ``table``; the values by name."""
    return {p.name: declare(node, *p) for p in table}


def declare_frame_prefix(node: Node) -> str:
    """Declare ``frame_prefix`` (read-only, as robot_state_publisher's) and return it, checked."""
    prefix = declare(node, 'frame_prefix', '',
                     "put before every frame id this node publishes or looks up, e.g. "
                     "'robot1/' ('' = none)", read_only=True)
    require(not prefix.startswith('/') and not any(c.isspace() for c in prefix),
            'frame_prefix', f'a tf2 frame id has no leading / nor spaces, got {prefix!r}')
    return prefix


def require(condition: bool, name: str, message: str) -> None:
    """Raise ``ConfigError`` for parameter ``name`` unless ``condition``."""
    if not condition:
        raise ConfigError(f'parameter {name!r}: {message}')


SPIN_PERIOD = 0.05
"""Seconds a spin loop blocks at most: how soon a signal or a finished node is noticed."""

N = TypeVar('N', bound=Node)


def executor_kind(kind: str, warn: Callable[[str], Any] | None = None) -> str:
    """``kind`` (``'events'``, ``'single'``), or ``'single'`` where rclpy has no EventsExecutor."""
    if kind not in ('events', 'single'):
        raise ValueError(f'executor {kind!r} is neither events nor single')
    if kind == 'events' and importlib.util.find_spec('rclpy.experimental.events_executor') \
            is None:
        if warn is not None:
            warn('this rclpy has no EventsExecutor (rclpy.experimental); spinning the '
                 'SingleThreadedExecutor')
        return 'single'
    return kind


def make_executor(kind: str, node: Node) -> Executor:
    """An executor of ``kind`` (``executor_kind``) in the node's context."""
    if kind == 'events':
        from rclpy.experimental.events_executor import EventsExecutor
        return EventsExecutor(context=node.context)
    return SingleThreadedExecutor(context=node.context)


def spin(node: Node, *, executor: Executor | None = None,
         done: Callable[[], int | None] | None = None) -> int:
    """Spin ``node`` until a signal, shutdown, or ``done()`` gives a status (0 after a signal)."""
    if executor is None:
        executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        while not STOP.requested and node.context.ok():
            status = None if done is None else done()
            if status is not None:
                return status
            executor.spin_once(timeout_sec=SPIN_PERIOD)
    except ExternalShutdownException:
        pass
    finally:
        executor.shutdown()
    return 0


def spin_on(node: Node, kind: str, done: Callable[[], int | None] | None = None) -> int:
    """``spin`` on ``executor_kind(kind)``.

    ``spin_once`` in a loop: this rclpy's ``EventsExecutor.spin()`` never runs the timers.
    """
    kind = executor_kind(kind, warn=node.get_logger().warning)
    return spin(node, executor=make_executor(kind, node), done=done)


def run(make_node: Callable[[], N], args: Sequence[str] | None = None,
        spin: Callable[[N], int] = spin) -> int:
    """Init, build the node, ``spin`` it, finish it, tear down; its status (0 after a signal).

    The stop is ``planar_robot.shutdown``'s; a node's ``finish()`` runs once after spinning (also
    after an error), before the teardown. A ``ValueError`` while building the node, or a command
    line rcl refuses, prints ``error: ...`` and returns ``EXIT_CONFIG``.
    """
    STOP.install()
    try:
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except RuntimeError as exc:  # rclpy's RCLError
            print(f'error: bad ROS arguments: {exc}', file=sys.stderr, flush=True)
            return EXIT_CONFIG
        node: N | None = None
        status = 0
        try:
            node = make_node()
            with STOP.holding() if hasattr(node, 'finish') else contextlib.nullcontext():
                try:
                    status = spin(node)
                except (KeyboardInterrupt, ExternalShutdownException):
                    status = 0
                finally:
                    if hasattr(node, 'finish'):
                        node.finish()
        except ValueError as exc:
            if node is not None:
                raise
            print(f'error: {exc}', file=sys.stderr, flush=True)
            status = EXIT_CONFIG
        finally:
            with STOP.teardown(status):
                if node is not None:
                    node.destroy_node()
                rclpy.try_shutdown()
        STOP.exit(status)  # not after an exception: its traceback and exit 1 follow
        return status
    finally:
        STOP.done()
