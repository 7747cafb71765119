"""Frame links on the ROS standard topics ``/tf`` and ``/tf_static`` (``tf2_msgs/TFMessage``).

tf2_ros' broadcasters and listener over the package's own ``FrameGraph`` (no tf2 library);
topic names absolute, as tf2's, and remappable. A clock jump clears the listener while
``/tf`` messages of the old time line may wait in the reader's queue (tf2_ros' Buffer then
stores them in the cleared buffer): here one whose DDS reception time precedes the last
``clear()`` is dropped, and ``received_before_clear`` lets a node drop its scans the same way.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
import time
from typing import Any

from geometry_msgs.msg import TransformStamped
from rclpy.node import Node
from tf2_msgs.msg import TFMessage

from planar_robot import adapters
from planar_robot.frames import FrameError, FrameGraph
from planar_robot.nodes.common import NO_PUBLISHER_EVENTS, ThrottledWarnings
from planar_robot.qos import TF, TF_STATIC, TF_STATIC_LISTENER
from planar_robot.se2 import NonPlanarRotationError

TF_TOPIC = '/tf'
TF_STATIC_TOPIC = '/tf_static'


class FrameBroadcaster:
    """Publishes dynamic links on ``/tf``."""

    def __init__(self, node: Node) -> None:
        self._pub = node.create_publisher(TFMessage, TF_TOPIC, TF,
                                          event_callbacks=NO_PUBLISHER_EVENTS)

    def send(self, transforms: Iterable[TransformStamped]) -> None:
        """Publish ``transforms`` in one ``TFMessage``."""
        self._pub.publish(adapters.tf_message(transforms))


class StaticFrameBroadcaster:
    """Publishes static links on ``/tf_static``: every link sent so far in one latched message."""

    def __init__(self, node: Node) -> None:
        self._pub = node.create_publisher(TFMessage, TF_STATIC_TOPIC, TF_STATIC)
        self._links: dict[str, TransformStamped] = {}

    def send(self, transforms: Iterable[TransformStamped]) -> None:
        """Add (or replace, by child frame) ``transforms`` and publish all of them."""
        for t in transforms:
            self._links[t.child_frame_id] = t
        self._pub.publish(adapters.tf_message(self._links.values()))


class FrameListener:
    """Feeds ``/tf`` and ``/tf_static`` into ``graph``; ``on_update()`` after each message.

    A link that cannot enter the graph is reported, never fatal: a bad one with a throttled
    warning, a 3D one (a wheel on its axle) once at info level, since the graph is planar. A
    ``/tf`` message received before the last ``clear()`` is dropped (``stale`` counts them).
    """

    def __init__(self, node: Node, graph: FrameGraph, *,
                 on_update: Callable[[], None] | None = None) -> None:
        self.graph = graph
        self._node = node
        self._on_update = on_update
        self._warn = ThrottledWarnings(node.get_logger())
        self._not_planar: set[tuple[str, str]] = set()
        self._cleared_ns = 0
        """System time of the last ``clear()``, ns (the clock of DDS reception times)."""
        self.stale = 0
        """``/tf`` messages dropped as received before a ``clear()``."""
        self._subs = [
            node.create_subscription(TFMessage, TF_TOPIC, self._on_dynamic, TF),
            node.create_subscription(TFMessage, TF_STATIC_TOPIC, lambda m: self._on_tf(m, True),
                                     TF_STATIC_LISTENER),
        ]

    def clear(self) -> None:
        """Forget the dynamic links; keep the static ones (tf2's static cache survives a clear)."""
        self.graph.clear(keep_static=True)
        self._cleared_ns = time.time_ns()

    def received_before_clear(self, info: Mapping[str, Any]) -> bool:
        """Whether a message (rclpy's ``MessageInfo``) was received before the last clear.

        ``received_timestamp`` is on the system clock; an rmw that gives none (0) keeps it.
        """
        return 0 < info['received_timestamp'] < self._cleared_ns

    def _on_dynamic(self, msg: TFMessage, info: Mapping[str, Any]) -> None:
        if self.received_before_clear(info):
            self.stale += 1
            self._node.get_logger().debug(
                f'dropped a /tf message received before the clock jumped ({self.stale} so far)')
            return
        self._on_tf(msg, False)

    def _on_tf(self, msg: TFMessage, static: bool) -> None:
        for link in msg.transforms:
            self._add(link, static)
        if self._on_update is not None:
            self._on_update()

    def _add(self, msg: TransformStamped, static: bool) -> None:
        parent, child = msg.header.frame_id, msg.child_frame_id
        try:
            parent, child, stamp_ns, pose = adapters.transform_to_pose(msg)
        except NonPlanarRotationError as exc:
            if (parent, child) not in self._not_planar:
                self._not_planar.add((parent, child))
                self._node.get_logger().info(
                    f'not using {parent!r} -> {child!r}: {exc} (the frame graph is planar)')
            return
        except ValueError as exc:
            self._warn('bad link', f'ignored link {parent!r} -> {child!r}: {exc}')
            return
        try:
            restarted = self.graph.set_transform(parent, child, stamp_ns, pose, static=static)
        except (FrameError, ValueError) as exc:
            self._warn('bad link', f'ignored link {parent!r} -> {child!r}: {exc}')
            return
        if restarted:
            self._warn('restart', f'time went backwards on {parent!r} -> {child!r}: '
                       'its history restarts')
