"""pytest fixtures and helpers for integration tests over real DDS.

Every test that uses them gets a ROS domain id of its own (``planar_robot.domains``) and,
for its duration only, loopback and quick discovery in ``os.environ`` (``dds_env``).
Registered by ``planar_robot.testing.plugin``; the README lists them.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
import dataclasses
from pathlib import Path
import signal
import sys
import time
from typing import Any

import pytest

from planar_robot.domains import DOMAIN_IDS, LOCK_DIR, claim_domain_id  # noqa: F401 (re-exported)
from planar_robot.processes import (  # noqa: F401 (re-exported for tests)
    Process,
    dds_env,
    domain_env,
    executable,
    ros_args,
)

NOT_NODES = frozenset({'bag_info', 'bag_repair', 'plot_bag', 'lab_demo'})
"""Executables that are not ROS nodes: ``spawn`` never gives them ``use_sim_time``."""
SIM_CLOCK_NODE = '/sim_clock'


@dataclasses.dataclass
class TestRun:
    """What one test started: its processes and its clock."""

    __test__ = False  # not a test class

    processes: list[Process] = dataclasses.field(default_factory=list)
    sim_clock: SimClock | None = None


RUN = pytest.StashKey[TestRun]()
"""``item.stash[RUN]``: the test's ``TestRun`` (set by ``spawn``)."""


def wait_for(predicate: Callable[[], Any], timeout: float = 10.0, period: float = 0.01,
             spin: Callable[[float], None] | None = None) -> Any:
    """Poll ``predicate`` (``spin(period)`` between) until truthy; ``TimeoutError`` after."""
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


def process_alive(pid: int) -> bool:
    """Whether process ``pid`` exists and has not exited (a zombie has: Linux ``/proc``)."""
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False
    return stat.rpartition(')')[2].split()[0] != 'Z'


@pytest.fixture
def domain_id(monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    """A free ROS domain id for this test; DDS on loopback (and quick) in this process meanwhile.

    Fast DDS reads its profile file once per process, at its first participant.
    """
    with claim_domain_id() as did:
        monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        for name, value in dds_env().items():
            monkeypatch.setenv(name, value)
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
    return node.get_clock().now().nanoseconds


def start_sim(spawn: Callable[..., Process], node: Any, spin: Callable[[float], None],
              pose: tuple[float, float, float], *params: str,
              timeout: float = 15.0, **spawn_kwargs: Any) -> tuple[Process, list[Any]]:
    """``diffdrive_sim`` at ``pose``, once its first odom came: the process and the odom list."""
    from nav_msgs.msg import Odometry

    from planar_robot.qos import STATE

    odoms = collect(node, Odometry, 'odom', STATE)
    args = ['--ros-args', '-p', f'initial_pose:=[{pose[0]}, {pose[1]}, {pose[2]}]']
    for p in params:
        args += ['-p', p]
    proc = spawn('diffdrive_sim', *args, **spawn_kwargs)
    wait_for(lambda: odoms, timeout, spin=spin)
    return proc, odoms


@pytest.fixture
def spawn(ros_env: dict[str, str], tmp_path: Path,
          request: pytest.FixtureRequest) -> Iterator[Callable[..., Process]]:
    """Start package executables as ``ros2 run planar_robot NAME ARGS`` would (README).

    ``use_sim_time=None`` follows the test: true once it started a ``sim_clock``. At teardown
    each gets SIGINT; a bad exit status is printed to stderr with the log's end.
    """
    run = TestRun()
    request.node.stash[RUN] = run

    def _spawn(name: str, *args: str, params: Mapping[str, Any] | None = None,
               remaps: Mapping[str, str] | None = None, namespace: str | None = None,
               node_name: str | None = None, use_sim_time: bool | None = None,
               env: dict[str, str] | None = None) -> Process:
        if use_sim_time is None and run.sim_clock is not None and name not in NOT_NODES:
            use_sim_time = True
        if use_sim_time is not None:
            params = {'use_sim_time': use_sim_time, **(params or {})}
        argv = [*args, *ros_args(params, remaps, namespace, node_name)]
        proc = Process(name, argv, {**ros_env, **(env or {})}, tmp_path / 'logs')
        run.processes.append(proc)
        return proc

    yield _spawn
    for proc in reversed(run.processes):
        proc.stop()
        if proc.popen.returncode not in (0, -signal.SIGINT, None):
            sys.stderr.write(f'--- {proc.name} exited {proc.popen.returncode} '
                             f'(log: {proc.log_path}):\n{proc.tail()}\n')


class SimClock:
    """A running ``sim_clock`` node and its controls, through the test node (on sim time)."""

    def __init__(self, process: Process, node: Any, spin: Callable[[float], None],
                 start: float, gates: list[str]) -> None:
        from std_srvs.srv import SetBool

        self.process = process
        self.start = start
        self.gate_topics = ['/' + g.rpartition(':')[0].lstrip('/') for g in gates if g]
        self._node = node
        self._spin = spin
        self._set_paused = node.create_client(SetBool, f'{SIM_CLOCK_NODE}/set_paused')

    def _check_running(self) -> None:
        status = self.process.exited()
        if status is not None:
            raise RuntimeError(f'sim_clock exited with status {status}:\n{self.process.tail()}')

    def now_ns(self) -> int:
        return self._node.get_clock().now().nanoseconds

    def now(self) -> float:
        """The sim time the test node has seen last, s."""
        return self.now_ns() / 1e9

    def wait_ready(self, running: bool, timeout: float) -> None:
        """Wait until ``~/set_paused`` is there and, if ``running``, sim time has started."""

        def ready() -> bool:
            self._check_running()
            if not self._set_paused.service_is_ready():
                return False
            return not running or self.now_ns() > round(self.start * 1e9)

        wait_for(ready, timeout, spin=self._spin)

    def wait_until(self, t: float, timeout: float = 30.0) -> float:
        """Spin the test node until sim time reaches ``t`` s (``timeout`` in wall seconds)."""
        target = round(t * 1e9)

        def reached() -> bool:
            self._check_running()
            return self.now_ns() >= target

        wait_for(reached, timeout, period=0.001, spin=self._spin)
        return self.now()

    def sleep(self, seconds: float, timeout: float = 30.0) -> float:
        """Spin the test node for ``seconds`` of sim time; the sim time then."""
        return self.wait_until(self.now() + seconds, timeout)

    def set_paused(self, paused: bool, timeout: float = 10.0) -> None:
        """Pause or resume the clock (``~/set_paused``); raises if the node refuses."""
        from std_srvs.srv import SetBool

        future = self._set_paused.call_async(SetBool.Request(data=paused))
        wait_for(future.done, timeout, spin=self._spin)
        response = future.result()
        if not response.success:
            raise RuntimeError(f'sim_clock refused set_paused({paused}): {response.message}')

    def gates_armed(self) -> bool:
        """Whether ``sim_clock`` subscribes to each ``keep_up_with`` topic that has publishers."""
        name = SIM_CLOCK_NODE.lstrip('/')
        return all(not self._node.count_publishers(topic) or any(
            (i.node_name, i.node_namespace) == (name, '/')
            for i in self._node.get_subscriptions_info_by_topic(topic))
            for topic in self.gate_topics)

    def pause(self) -> None:
        self.set_paused(True)

    def resume(self, timeout: float = 10.0) -> None:
        """Run the clock once each gate whose topic has a publisher holds it (``gates_armed``)."""
        wait_for(self.gates_armed, timeout, spin=self._spin)
        self.set_paused(False)


@pytest.fixture
def sim_clock(spawn: Callable[..., Process], node: Any, spin: Callable[[float], None],
              request: pytest.FixtureRequest) -> Callable[..., SimClock]:
    """``sim_clock(factor=1.0, step=0.001, start=0.0, duration=0.0, paused=False, **more)``.

    Starts ``sim_clock`` (README), puts the test node on sim time; returns once its service
    is up and (unless ``paused``) sim time passed ``start``. One clock per test.
    """
    from rclpy.parameter import Parameter

    run = request.node.stash[RUN]

    def _start(factor: float = 1.0, *, step: float = 0.001, start: float = 0.0,
               duration: float = 0.0, paused: bool = False, timeout: float = 15.0,
               **more: Any) -> SimClock:
        if run.sim_clock is not None:
            raise RuntimeError('this test has a sim_clock already (one /clock per domain)')
        params = {'real_time_factor': float(factor), 'step': float(step),
                  'start': float(start), 'duration': float(duration), 'paused': paused, **more}
        proc = spawn('sim_clock', params=params, use_sim_time=False,
                     node_name=SIM_CLOCK_NODE.lstrip('/'), namespace='/')
        node.set_parameters([Parameter('use_sim_time', Parameter.Type.BOOL, True)])
        clock = SimClock(proc, node, spin, float(start), list(more.get('keep_up_with', [])))
        run.sim_clock = clock
        clock.wait_ready(running=not paused, timeout=timeout)
        return clock

    return _start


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


@dataclasses.dataclass
class TickingClock:
    """``/clock`` from a test's node: ``step_ns`` each tick; set ``ns`` back for a clock reset."""

    ns: int
    step_ns: int

    def tick(self, publisher: Any) -> None:
        from rosgraph_msgs.msg import Clock

        from planar_robot import adapters

        self.ns += self.step_ns
        publisher.publish(Clock(clock=adapters.ns_to_stamp(self.ns)))


def ticking_clock(node: Any, start_ns: int, step_ns: int, period: float) -> TickingClock:
    """A ``TickingClock`` from ``start_ns``, published on ``/clock`` by a timer of ``node``."""
    from rosgraph_msgs.msg import Clock

    from planar_robot.qos import LATCHED

    clock = TickingClock(start_ns, step_ns)
    publisher = node.create_publisher(Clock, '/clock', LATCHED)
    node.create_timer(period, lambda: clock.tick(publisher))
    return clock
