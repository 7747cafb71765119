"""A small rclpy node in a scenario's domain: graph queries, odometry stamps, cloud count.

A private ``Context`` without signal handlers (the demo handles Ctrl-C). With several robots'
namespaces, ``last_odom_ns``, ``clouds`` and ``wheel_cmds`` are the laggard's.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
import time
from types import TracebackType
from typing import Any

from planar_robot._typing import stamp_to_ns
from planar_robot.sim_time import SimTimeline, header_stamp_ns

__all__ = ['Monitor']

NODE_NAME = 'lab_demo_monitor'
CLOCK_NODE = 'sim_clock'


class Monitor:
    """The demo's eyes on a scenario's graph; a context manager (``open`` / ``close``)."""

    def __init__(self, domain_id: int, namespaces: Sequence[str] = ('',),
                 sim_time: bool = False) -> None:
        """``sim_time``: the node runs on ``/clock``, like the scenario's."""
        self.domain_id = domain_id
        self.sim_time = sim_time
        self.namespaces = tuple(namespaces)
        self._cmds = dict.fromkeys(self.namespaces, 0)
        self._cmd_stamps: list[int] = []
        """The first and the last wheel command stamps (any robot), ns."""
        self._clock = SimTimeline()
        """/clock as this node received it (wall -> sim), for the drive's wall time."""
        self._clouds = dict.fromkeys(self.namespaces, 0)
        self._odom_ns: dict[str, int | None] = dict.fromkeys(self.namespaces, None)
        self._context: Any = None
        self._node: Any = None
        self._executor: Any = None

    def open(self) -> Monitor:
        """Start the node and its subscriptions; ``self``."""
        from nav_msgs.msg import Odometry
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState, PointCloud2
        from std_srvs.srv import SetBool

        from planar_robot.bag.recorder import CLOCK_READER
        from planar_robot.qos import COMMAND, SENSOR, STATE

        self._context = Context()
        rclpy.init(context=self._context, domain_id=self.domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        try:
            self._node = rclpy.create_node(
                NODE_NAME, context=self._context, enable_rosout=False,
                start_parameter_services=False,
                parameter_overrides=[Parameter('use_sim_time', value=self.sim_time)])
            self._executor = SingleThreadedExecutor(context=self._context)
            self._executor.add_node(self._node)
            for ns in self.namespaces:
                self._node.create_subscription(Odometry, _topic(ns, 'odom'),
                                               partial(self._on_odom, ns), STATE)
                self._node.create_subscription(PointCloud2, _topic(ns, 'cloud'),
                                               partial(self._on_cloud, ns), SENSOR, raw=True)
                self._node.create_subscription(JointState, _topic(ns, 'wheel_cmd'),
                                               partial(self._on_cmd, ns), COMMAND, raw=True)
            self._pause = self._node.create_client(SetBool, f'{CLOCK_NODE}/set_paused')
            if self.sim_time:
                self._node.create_subscription(Clock, '/clock', self._on_clock, CLOCK_READER,
                                               raw=True)
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        """Destroy the node and shut its context down (safe to call twice)."""
        if self._executor is not None:
            self._executor.shutdown(timeout_sec=0)
            self._executor = None
        if self._node is not None:
            self._node.destroy_node()
            self._node = None
        if self._context is not None:
            self._context.try_shutdown()
            self._context = None

    def __enter__(self) -> Monitor:
        """``open()``."""
        return self.open()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        """``close()``."""
        self.close()

    def _check_open(self) -> Any:
        if self._node is None:
            raise RuntimeError('Monitor is not open: use it in a with block')
        return self._node

    def _on_odom(self, ns: str, msg: Any) -> None:
        self._odom_ns[ns] = stamp_to_ns(msg.header.stamp)

    def _on_cloud(self, ns: str, raw: bytes) -> None:
        self._clouds[ns] += 1

    def _on_cmd(self, ns: str, raw: bytes) -> None:
        self._cmds[ns] += 1
        stamp = header_stamp_ns(raw)
        first, last = self._cmd_stamps or (stamp, stamp)
        self._cmd_stamps = [min(first, stamp), max(last, stamp)]

    def _on_clock(self, raw: bytes, info: dict[str, Any]) -> None:
        self._clock.add(info.get('received_timestamp') or time.time_ns(), header_stamp_ns(raw))

    @property
    def wheel_cmds(self) -> int:
        """Wheel commands received since ``open``."""
        return min(self._cmds.values())

    @property
    def drive_wall_s(self) -> float | None:
        """Wall s the clock took from the first to the last wheel command's stamp (None before)."""
        if not self._cmd_stamps:
            return None
        first, last = (self._clock.wall_at(s) for s in self._cmd_stamps)
        return None if first is None or last is None else (last - first) / 1e9

    def clock_ready(self) -> bool:
        """Whether ``sim_clock``'s pause service is up."""
        self._check_open()
        return bool(self._pause.service_is_ready())

    def set_paused(self, paused: bool, timeout: float = 10.0) -> str:
        """Pause or resume ``sim_clock``; its answer (``running at 0.000000000 s``)."""
        from std_srvs.srv import SetBool

        self._check_open()
        future = self._pause.call_async(SetBool.Request(data=paused))
        deadline = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > deadline:
                raise TimeoutError(f'{CLOCK_NODE}/set_paused did not answer within {timeout} s')
            self._executor.spin_once(timeout_sec=0.05)
        return str(future.result().message)

    @property
    def clouds(self) -> int:
        """Clouds received since ``open``."""
        return min(self._clouds.values())

    @property
    def last_odom_ns(self) -> int | None:
        """Stamp of the latest odometry received, ns (None until each robot sent one)."""
        stamps = [s for s in self._odom_ns.values() if s is not None]
        return min(stamps) if len(stamps) == len(self._odom_ns) else None

    def now_ns(self) -> int:
        """The node clock's now, ns."""
        return int(self._check_open().get_clock().now().nanoseconds)

    def subscribed_topics(self, node_name: str, topics: Sequence[str]) -> set[str]:
        """Which of ``topics`` (absolute names) ``node_name`` is subscribed to now."""
        info = self._check_open().get_subscriptions_info_by_topic
        return {t for t in topics if any(i.node_name == node_name for i in info(t))}

    def spin(self, seconds: float) -> None:
        """Process callbacks for up to ``seconds``."""
        self._check_open()
        self._executor.spin_once(timeout_sec=seconds)


def _topic(namespace: str, name: str) -> str:
    """``name`` relative (the node's namespace: ``/``) or under ``namespace``."""
    return f'{namespace.rstrip("/")}/{name}' if namespace else name
