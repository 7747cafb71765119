"""pytest fixtures and helpers for integration tests over real DDS.

Every test gets a ROS domain id of its own, claimed with a lock file so concurrent test runs
on one machine never share one, and ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
import signal
import sys
import time
from typing import Any

import pytest

from planar_robot.processes import (  # noqa: F401 (re-exported for tests)
    DOMAIN_IDS,
    LOCK_DIR,
    Process,
    claim_domain_id,
    domain_env,
    executable,
)


def wait_for(predicate: Callable[[], Any], timeout: float = 10.0, period: float = 0.01,
             spin: Callable[[float], None] | None = None) -> Any:
    """Poll ``predicate`` until it returns a truthy value or ``timeout`` s pass; return it.

    ``spin(period)`` (e.g. an executor's ``spin_once``) is called between polls.
    Raises ``TimeoutError`` on timeout.
    """
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f'condition not met within {timeout} s')
        if spin is not None:
            spin(period)
        else:
            time.sleep(period)


@pytest.fixture
def domain_id() -> Iterator[int]:
    with claim_domain_id() as did:
        yield did


@pytest.fixture
def ros_env(domain_id: int) -> dict[str, str]:
    """Environment for child processes: this test's domain, loopback discovery."""
    return domain_env(domain_id)


@pytest.fixture
def ros_context(domain_id: int) -> Iterator[Any]:
    """A private rclpy ``Context`` on this test's domain, shut down afterwards."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        yield ctx
    finally:
        ctx.try_shutdown()


@pytest.fixture
def node(ros_context: Any, request: pytest.FixtureRequest) -> Iterator[Any]:
    """A test node in the private context."""
    import rclpy

    name = 'test_' + ''.join(c if c.isalnum() else '_' for c in request.node.name)[:50]
    n = rclpy.create_node(name, context=ros_context)
    try:
        yield n
    finally:
        n.destroy_node()


@pytest.fixture
def spin(node: Any, ros_context: Any) -> Iterator[Callable[[float], None]]:
    """``spin(period)``: one ``spin_once`` of the test node (for ``wait_for(..., spin=spin)``)."""
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    yield lambda period: executor.spin_once(timeout_sec=period)
    executor.shutdown()


def collect(node: Any, msg_type: type, topic: str, qos: Any) -> list[Any]:
    """Subscribe ``node`` to ``topic``; return the list the messages are appended to."""
    received: list[Any] = []
    node.create_subscription(msg_type, topic, received.append, qos)
    return received


def now_ns(node: Any) -> int:
    """The node clock's time in nanoseconds."""
    return node.get_clock().now().nanoseconds


def start_sim(spawn: Callable[..., Process], node: Any, spin: Callable[[float], None],
              pose: tuple[float, float, float], *params: str,
              timeout: float = 15.0) -> tuple[Process, list[Any]]:
    """Start ``diffdrive_sim`` at ``pose`` (plus ``-p`` params); wait for its first odom.

    Returns the process and the list the test node's odom messages are appended to.
    """
    from nav_msgs.msg import Odometry

    from planar_robot.qos import STATE

    odoms = collect(node, Odometry, 'odom', STATE)
    args = ['--ros-args', '-p', f'initial_pose:=[{pose[0]}, {pose[1]}, {pose[2]}]']
    for p in params:
        args += ['-p', p]
    proc = spawn('diffdrive_sim', *args)
    wait_for(lambda: odoms, timeout, spin=spin)
    return proc, odoms


@pytest.fixture
def spawn(ros_env: dict[str, str], tmp_path: Path) -> Iterator[Callable[..., Process]]:
    """Start package executables (``spawn('diffdrive_sim', '--ros-args', ...)``); stopped after."""
    started: list[Process] = []

    def _spawn(name: str, *args: str, env: dict[str, str] | None = None) -> Process:
        proc = Process(name, list(args), {**ros_env, **(env or {})}, tmp_path / 'logs')
        started.append(proc)
        return proc

    yield _spawn
    for proc in reversed(started):
        proc.stop()
        if proc.popen.returncode not in (0, -signal.SIGINT, None):
            sys.stderr.write(f'--- {proc.name} exited {proc.popen.returncode}:\n{proc.output}\n')


def frame_publishers(node: Any) -> tuple[Any, Any]:
    """Publishers of ``/tf`` and ``/tf_static`` (TFMessage, tf2's QoS) on ``node``."""
    from tf2_msgs.msg import TFMessage

    from planar_robot.nodes.tf import TF_STATIC_TOPIC, TF_TOPIC
    from planar_robot.qos import TF, TF_STATIC

    return (node.create_publisher(TFMessage, TF_TOPIC, TF),
            node.create_publisher(TFMessage, TF_STATIC_TOPIC, TF_STATIC))


def tf_of(*transforms: Any) -> Any:
    """A ``TFMessage`` holding ``transforms`` (``TransformStamped``)."""
    from planar_robot import adapters

    return adapters.tf_message(transforms)


def collect_links(node: Any, static: bool = False) -> list[Any]:
    """Subscribe ``node`` to ``/tf`` (or ``/tf_static``); the list every link is appended to."""
    from tf2_msgs.msg import TFMessage

    from planar_robot.nodes.tf import TF_STATIC_TOPIC, TF_TOPIC
    from planar_robot.qos import TF, TF_STATIC_LISTENER

    links: list[Any] = []
    node.create_subscription(TFMessage, TF_STATIC_TOPIC if static else TF_TOPIC,
                             lambda m: links.extend(m.transforms),
                             TF_STATIC_LISTENER if static else TF)
    return links
