"""pytest fixtures and helpers for integration tests over real DDS.

Every test gets a ROS domain id of its own, claimed with a lock file so concurrent test runs
on one machine never share one, and ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
import contextlib
import fcntl
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import tempfile
import time
from typing import IO, Any

import pytest

DOMAIN_IDS = range(1, 101)
LOCK_DIR = Path(tempfile.gettempdir()) / 'planar_robot_domains'


@contextlib.contextmanager
def claim_domain_id() -> Iterator[int]:
    """Hold an exclusive lock on a free ROS domain id (1..100) for the block's duration."""
    LOCK_DIR.mkdir(exist_ok=True)
    ids = list(DOMAIN_IDS)
    random.shuffle(ids)
    for did in ids:
        fh = open(LOCK_DIR / f'{did}.lock', 'w')  # noqa: SIM115 (held for the block)
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            continue
        try:
            yield did
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
            fh.close()
        return
    raise RuntimeError('no free ROS domain id in 1..100')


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


def executable(name: str) -> str:
    """Path of a package executable resolved as ``ros2 run planar_robot NAME`` resolves it."""
    from ament_index_python.packages import get_package_prefix

    path = Path(get_package_prefix('planar_robot')) / 'lib' / 'planar_robot' / name
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'{path} is not an executable: run `make setup`')
    return str(path)


class Process:
    """A package executable running in the test's domain; output captured to a file."""

    def __init__(self, name: str, args: list[str], env: dict[str, str], log_dir: Path) -> None:
        self.name = name
        self.log_path = log_dir / f'{name}-{time.monotonic_ns()}.log'
        self._log: IO[str] = open(self.log_path, 'w')  # noqa: SIM115 (closed in stop)
        self.popen = subprocess.Popen([executable(name), *args], env=env, stdout=self._log,
                                      stderr=subprocess.STDOUT, text=True,
                                      start_new_session=True)

    @property
    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text()

    def wait(self, timeout: float) -> int:
        return self.popen.wait(timeout=timeout)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        """Send ``sig`` (default SIGINT, as Ctrl-C) and wait; kill after ``timeout`` s."""
        if self.popen.poll() is None:
            self.popen.send_signal(sig)
            try:
                self.popen.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait()
        self._log.close()
        return self.popen.returncode


@pytest.fixture
def domain_id() -> Iterator[int]:
    with claim_domain_id() as did:
        yield did


@pytest.fixture
def ros_env(domain_id: int) -> dict[str, str]:
    """Environment for child processes: this test's domain, loopback discovery."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    return env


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


@pytest.fixture
def spawn(ros_env: dict[str, str], tmp_path: Path) -> Iterator[Callable[..., Process]]:
    """Start package executables (``spawn('diffdrive_sim', '--ros-args', ...)``); stopped after."""
    started: list[Process] = []

    def _spawn(name: str, *args: str, env: dict[str, str] | None = None) -> Process:
        proc = Process(name, list(args), {**ros_env, **(env or {})}, tmp_path)
        started.append(proc)
        return proc

    yield _spawn
    for proc in reversed(started):
        proc.stop()
        if proc.popen.returncode not in (0, -signal.SIGINT, None):
            sys.stderr.write(f'--- {proc.name} exited {proc.popen.returncode}:\n{proc.output}\n')
