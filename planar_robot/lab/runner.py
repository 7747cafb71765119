"""Run one scenario through the live nodes and record it: processes, waits, exit statuses.

``run_scenario`` starts, in the scenario's ROS domain with DDS on loopback, separate
processes from the installed executables (``lib/planar_robot/<exe>``, found as ``ros2 run``
finds them; ``planar_robot.processes``):

0. ``sim_clock``, paused at 0 s, at ``real_time_factor``: every node runs with
   ``use_sim_time:=true`` and the recorder with ``--use-sim-time``. The clock keeps up with
   each robot's ``odom`` (at most ``ODOM_LEAD`` s ahead of its newest odometry), and
   ``diffdrive_sim`` runs in ``command_lockstep``: while a driver publishes, its odometry
   waits at the newest command received. So every command is applied at its stamp and a
   run is the same at any factor (the factor is how fast, not what happens);
1. ``bag_record`` into ``<run>/bags/<scenario>``; then the scenario's nodes, each given
   ``--params-file robot.yaml --params-file <scenario>.yaml``;
2. with them the driver, if any, with its actions (sped up ``speedup`` times: the same
   arcs) written to ``<run>/params/``; it waits for its ``wheel_cmd`` subscribers (the
   simulator, the recorder and the monitor) and picks its start on the
   paused clock. Once the recorder is subscribed to the scenario's topics and every driver's
   first command is out, the clock starts (without a driver: once the recorder is); the run
   waits for the drivers to finish plus ``settle`` s of odometry (sim time; the clock stops
   there, ``_end_s``); then for ``min_clouds`` clouds, if any;
3. stops everything (SIGINT, the recorder first) and checks every exit status.

Several robots (``RunOptions.robots``, ``fleet``): robot k's nodes and driver run in
``/robot<k>`` with a parameters file of their own (``<run>/params/<scenario>_robot<k>.yaml``)
and its actions (``<scenario>_robot<k>_actions.yaml``), logs in
``<run>/logs/<scenario>/robot<k>/``; the one recorder waits for every robot's topics; the run
waits for every driver and for every robot's odometry and clouds.

Live (``RunOptions.live_port``): ``foxglove_server`` starts beside the recorder, the run waits
for its ready line and says the URL to open; the drivers then also wait for its
``wheel_cmd`` subscription (it subscribes to every topic), so the recorder is never the one
left out. It stops with the rest.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
import re
import signal
import sys
import time
from typing import IO

from planar_robot._typing import SECOND_NS
from planar_robot.actions import load_actions, speed_up, write_actions
from planar_robot.lab.errors import DemoError
from planar_robot.lab.fleet import fleet, write_params
from planar_robot.lab.monitor import Monitor
from planar_robot.lab.run import RobotRun, Run
from planar_robot.lab.scenario import Scenario, default_config_dir
from planar_robot.nodes.scan_lookup import MATCHED
from planar_robot.processes import Process, domain_env

__all__ = ['LAYOUT', 'LIVE', 'RECORDER', 'Progress', 'RunOptions', 'clock_rate', 'run_scenario',
           'wait_until']

RECORDER = 'bag_record'
CLOCK = 'sim_clock'
ODOM_LEAD = 0.3
"""s of sim time the clock may run ahead of the newest odometry (of each robot): below the
``wait_timeout`` (0.5 s) the scan nodes wait for the frame chain with."""
LOOK_AHEAD = 3.0
"""diffdrive_sim's ``look_ahead`` on the clock (s): in lockstep its clock may trail the
driver's by up to ``ODOM_LEAD`` plus a tick, so a command sent ``lead_time`` ahead can be
stamped up to about ``lead_time + ODOM_LEAD`` past its now."""
CLOUD_LEAD = 0.45
"""s of sim time the clock may run ahead of the newest cloud (scenarios that record clouds).
Above a scan period plus its sweep (0.1 + 0.1 s: the first scan, at 0.1 s, is cast and
projected before the clock is held), below the scan nodes' ``wait_timeout`` (0.5 s by
default): a scan waiting for its frames is never timed out by a clock that ran ahead (the
clock stays within 0.45 s of the scan before it, so within 0.35 s of its own stamp)."""
SCAN_WAIT = 5.0
"""The scan nodes' ``wait_timeout`` on the clock (s of sim time: 1/K of it in wall time at
factor K, so 0.5 s would be 25 ms at 20x): a node that falls behind on /tf catches up
instead of dropping scans."""
SCAN_QUEUE = 100
"""The scan nodes' ``queue_size`` on the clock (10 s of scans at 10 Hz)."""
SCAN_CONSUMERS = ('scan_to_world', 'scan_to_map', 'localizer')
"""Nodes that subscribe to the scans: the clock starts once they have."""
MATCH_SETTLE_S = 0.1
"""s after the scan consumers matched before the clock runs: the publisher's side of a match
follows the subscriber's by a few ms."""
GATE_TIMEOUT = 3.0
"""Wall seconds the gates may hold the clock still (a lost first scan: nothing would come)."""
CLOCK_RATE = 250.0
"""/clock messages per wall second at most (each advances factor / rate s)."""
CLOCK_ADVANCE = 0.01
"""s of sim time a /clock message advances at least: at factors below
``CLOCK_RATE * CLOCK_ADVANCE`` (2.5) the clock sends fewer messages (100 a second at factor
1; gazebo_ros sends 10), each a whole number of ``step``s as always. Every node on the clock
handles each message (a Python callback): at factor 1 a 250 Hz clock cost the locomotion run
19.7 s of its nodes' CPU and 5.6 s of the runner's, a 100 Hz one 14.1 s and 3.7 s, the same
odometry."""
DEFAULT_DELAY = 0.5
"""drive_script's default ``start_delay`` (s)."""
END_MARGIN = 0.1
"""s of sim time the clock runs past ``settle`` before it stops (a driven scenario)."""
SIM_PARAMETERS = {'use_sim_time': True, 'command_lockstep': True, 'look_ahead': LOOK_AHEAD,
                  'wait_timeout': SCAN_WAIT, 'queue_size': SCAN_QUEUE}
"""Every node's parameters on the clock, in a parameters file given last (it wins over the
scenario's files; ``command_lockstep`` and ``look_ahead`` are ``diffdrive_sim``'s,
``wait_timeout`` and ``queue_size`` the scan nodes')."""
DRIVER_SIM_TIME = ('-p', 'use_sim_time:=true')
"""The driver's (its ``ready_timeout`` is in wall time)."""
LIVE = 'foxglove_server'
LAYOUT = 'foxglove_layout.json'
"""The Foxglove layout in the config folder."""
RECORDER_DRAIN = 0.5
"""Wall seconds between the end of a run (clock stopped or paused) and stopping the recorder."""
STARTUP_TIMEOUT = 30.0
"""s for the recorder to subscribe to a scenario's topics (process start + discovery)."""
CLEAN_EXITS = (0, -signal.SIGINT)
"""Exit statuses of a process stopped with SIGINT that shut down cleanly."""


@dataclass(frozen=True)
class RunOptions:
    """How to run a scenario (the same for every scenario of a demo run)."""

    speedup: float = 1.0
    """Each action this many times faster for 1/speedup of its time (scenarios that drive)."""
    robots: int = 1
    """Robots per scenario (``fleet``); 1: the scenario as configured."""
    live_port: int | None = None
    """Run ``foxglove_server`` on this port beside each scenario; None: not."""
    real_time_factor: float = 1.0
    """sim_clock's factor: sim seconds per wall second (0: as fast as the graph keeps up)."""


class Progress:
    """Timestamped progress lines on stdout."""

    def __init__(self, stream: IO[str] = sys.stdout) -> None:
        self.t0 = time.monotonic()
        self.stream = stream

    def __call__(self, msg: str) -> None:
        """Print ``[  t s] msg``, t from the start of the run."""
        print(f'[{time.monotonic() - self.t0:5.1f} s] {msg}', file=self.stream, flush=True)


def wait_until(monitor: Monitor, children: Sequence[Process], done: Callable[[], bool],
               timeout: float, what: str, allowed_exits: Sequence[str] = ()) -> None:
    """Spin ``monitor`` until ``done()``; fail if a child dies or ``timeout`` s pass.

    ``allowed_exits``: children that may exit with status 0 meanwhile (a finished driver).
    """
    deadline = time.monotonic() + timeout
    while not done():
        for child in children:
            status = child.exited()
            if status is not None and not (child.name in allowed_exits and status == 0):
                raise DemoError(f'{child.name} exited with status {status} while waiting for '
                                f'{what}; its log ({child.log_path}):\n{child.tail()}')
        if time.monotonic() > deadline:
            logs = '\n'.join(f'  {c.name} ({c.log_path}):\n{c.tail(8)}' for c in children)
            raise DemoError(f'timed out after {timeout:g} s waiting for {what}\n{logs}')
        monitor.spin(0.05)


def run_scenario(scenario: Scenario, run_dir: Path, domain_id: int, say: Progress,
                 options: RunOptions = RunOptions()) -> Run:
    """Record one scenario through the live nodes; return where everything went."""
    tag = scenario.name
    run = Run(scenario, domain_id, run_dir / 'bags' / tag, run_dir / 'logs' / tag,
              speedup=options.speedup if scenario.driver else 1.0,
              real_time_factor=options.real_time_factor,
              robots=[RobotRun(robot) for robot in fleet(scenario, options.robots)])
    run.bag.parent.mkdir(parents=True, exist_ok=True)
    _prepare(run, run_dir / 'params', options)
    sim_args = _sim_params(run, run_dir / 'params')
    env = domain_env(domain_id)
    started = time.monotonic()
    say(f'{tag}: {scenario.description} (ROS_DOMAIN_ID={domain_id}, loopback only)')
    if len(run.robots) > 1:
        for r in run.robots:
            say(f'{tag}: {r.robot.describe(bool(scenario.driver))}')
    children: list[Process] = []
    with Monitor(domain_id, [r.robot.namespace for r in run.robots], sim_time=True) as monitor:
        try:
            children.append(Process(
                RECORDER, ['-o', str(run.bag), '--polling-interval', '0.1', '--use-sim-time',
                           '--status-interval', '60', '-x', '^/parameter_events$'],
                env, run.log_dir, log_name=f'{RECORDER}.log'))
            live = None
            if options.live_port is not None:
                live = _start_live(options.live_port, env, run.log_dir)
                children.append(live)
            for r in run.robots:
                for name in scenario.nodes:
                    children.append(Process(name, [*_node_args(run, r), *sim_args], env,
                                            run.log_dir / r.robot.name, log_name=f'{name}.log',
                                            label=r.robot.label(name)))
            clock = Process(CLOCK, _clock_args(run, options.real_time_factor), env, run.log_dir,
                            log_name=f'{CLOCK}.log')
            children.append(clock)
            # The drivers at once: each waits for every wheel_cmd subscriber (the recorder's
            # among them) and picks its start on the paused clock.
            drivers = (_start_drivers(run, children, env, say, live is not None)
                       if scenario.driver else [])
            say(f'{tag}: started {", ".join(c.name for c in children)}; logs in {run.log_dir}')
            if live is not None:
                run.live_url = _wait_live(monitor, children, live)
                say(f'{tag}: open Foxglove -> {run.live_url} (layout: {_layout(scenario)})')
            topics = list(dict.fromkeys(r.robot.topic(t) for r in run.robots
                                        for t in scenario.topics))  # in order, once each
            wait_until(monitor, children,
                       lambda: monitor.subscribed_topics(RECORDER, topics) == set(topics),
                       STARTUP_TIMEOUT,
                       f'the recorder to subscribe to {" ".join(topics)}')
            say(f'{tag}: recording {" ".join(topics)} to {run.bag}')
            if drivers:
                _drive(run, monitor, children, drivers, say)
                wait_until(monitor, children, lambda: clock.exited() is not None,
                           STARTUP_TIMEOUT, f'{CLOCK} to reach its end',
                           (*(d.name for d in drivers), CLOCK))
            else:
                _start_clock(run, monitor, children, say)
            if scenario.min_clouds:
                first = monitor.clouds
                wait_until(monitor, children,
                           lambda: monitor.clouds - first >= scenario.min_clouds,
                           STARTUP_TIMEOUT, f'{scenario.min_clouds} clouds'
                           + (' from every robot' if len(run.robots) > 1 else ''))
                say(f'{tag}: {monitor.clouds - first} clouds published while recording'
                    + (' (the fewest of a robot)' if len(run.robots) > 1 else ''))
                if clock.exited() is None:
                    monitor.set_paused(True)  # done: time stands still while all stops
            end = _end_s(run)
            at_end = end is not None and clock.exited() == 0  # it stops there
            run.sim_s = end if at_end else monitor.now_ns() / SECOND_NS
            run.drive_wall_s = monitor.drive_wall_s
            # The recorder takes its messages in batches (up to 0.1 s): let it have the last.
            deadline = time.monotonic() + RECORDER_DRAIN
            while time.monotonic() < deadline:
                monitor.spin(0.05)
        finally:
            # The recorder first, while everything is live; then the nodes.
            for child in children:
                run.exits[child.name] = child.stop()
    run.wall_s = time.monotonic() - started
    bad = {name: code for name, code in run.exits.items() if code not in CLEAN_EXITS}
    if bad:
        raise DemoError(f'{tag}: processes exited badly {bad}; logs in {run.log_dir}')
    if not (run.bag / 'metadata.yaml').is_file():
        raise DemoError(f'{tag}: the recorder left no {run.bag / "metadata.yaml"}; see '
                        f'{run.log_dir / (RECORDER + ".log")}')
    say(f'{tag}: done in {run.wall_s:.1f} s of wall time, {run.sim_s:.1f} s of sim time '
        f'(real_time_factor {run.real_time_factor:g}), bag {run.bag}')
    return run


def _sim_params(run: Run, params_dir: Path) -> list[str]:
    """``--params-file`` of ``SIM_PARAMETERS`` for every node (written to ``params_dir``).

    One section per node under its full name (a scenario file's ``<node>:`` section would
    win over a ``/**`` one), given after the scenario's files (the later file wins).
    """
    import yaml

    names = [f'{r.robot.namespace.rstrip("/")}/{node}' for r in run.robots
             for node in run.scenario.nodes]
    path = params_dir / f'{run.scenario.name}_sim_time.yaml'
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('# lab_demo: every node on sim_clock (planar_robot/lab/runner.py)\n'
                    + yaml.safe_dump({name: {'ros__parameters': dict(SIM_PARAMETERS)}
                                      for name in names}), encoding='utf-8')
    return ['--params-file', str(path)]


def clock_rate(factor: float) -> float:
    """sim_clock's ``max_rate`` at ``factor``: ``CLOCK_RATE``, fewer below factor 2.5.

    Each message then advances at least ``CLOCK_ADVANCE`` s of sim time (0: as fast as the
    gates allow, at ``CLOCK_RATE``); never below 1 message a second (``max_rate``'s bound).
    """
    if factor <= 0.0:
        return CLOCK_RATE
    return max(1.0, min(CLOCK_RATE, factor / CLOCK_ADVANCE))


def _clock_args(run: Run, factor: float) -> list[str]:
    """``sim_clock``'s arguments: paused at 0, ``factor``, the gates (see the module doc)."""
    gates = [f'{r.robot.topic("/odom")}:{ODOM_LEAD:g}' for r in run.robots]
    if '/cloud' in run.scenario.topics:
        gates += [f'{r.robot.topic("/cloud")}:{CLOUD_LEAD:g}' for r in run.robots]
    if '/pose' in run.scenario.topics:   # the localizer's: a scan waiting is never timed out
        gates += [f'{r.robot.topic("/pose")}:{CLOUD_LEAD:g}' for r in run.robots]
    args = ['--ros-args', '-p', f'real_time_factor:={float(factor)!r}', '-p', 'paused:=true',
            '-p', f'max_rate:={clock_rate(factor)!r}', '-p', f'gate_timeout:={GATE_TIMEOUT!r}']
    end = _end_s(run)
    if end is not None:
        args += ['-p', f'duration:={end!r}']
    return [*args, '-p', 'keep_up_with:=[' + ', '.join(repr(g) for g in gates) + ']']


def _end_s(run: Run) -> float | None:
    """Where a driven scenario's clock stops, s (None: no driver).

    The drivers' start (the paused clock's 0 plus ``start_delay``), the longest drive,
    ``settle`` and ``END_MARGIN``.

    So the run ends at the same sim time at any factor (what the robot did at rest, what the
    laser saw meanwhile: the same).
    """
    scenario = run.scenario
    if not scenario.driver:
        return None
    start = float(scenario.node_params(scenario.driver).get('start_delay', DEFAULT_DELAY))
    longest = max(float(r.actions[:, 2].sum()) for r in run.robots if r.actions is not None)
    return start + longest + scenario.settle + END_MARGIN


def _start_clock(run: Run, monitor: Monitor, children: list[Process], say: Progress) -> None:
    """Resume the paused clock once the graph is ready.

    The clock's service is up, and each scan consumer has matched its robot's ``scan``
    publisher: it logs the match (``scan_lookup.MATCHED``), seen from its own side (the
    graph this process sees does not say whether the two matched each other; a best-effort
    scan sent before they match is lost, and then the map misses it and the clock waits for
    its cloud). ``MATCH_SETTLE_S`` more lets the publisher's side of the match complete.
    """
    wait_until(monitor, children, monitor.clock_ready, STARTUP_TIMEOUT, f'{CLOCK} to serve')
    by_name = {c.name: c for c in children}
    for r in run.robots:
        scan = r.robot.topic('/scan')
        line = re.compile(MATCHED.format(topic=re.escape(scan), count=r'[1-9]\d*', s='s?'))
        for node in (n for n in SCAN_CONSUMERS if n in run.scenario.nodes):
            child = by_name[r.robot.label(node)]
            wait_until(monitor, children,
                       lambda c=child, line=line: line.search(c.output) is not None,
                       STARTUP_TIMEOUT, f'{child.name} to match a publisher of {scan}')
    settled = time.monotonic() + MATCH_SETTLE_S
    while time.monotonic() < settled:
        monitor.spin(settled - time.monotonic())
    message = monitor.set_paused(False)
    say(f'{run.scenario.name}: clock {message}, real_time_factor {run.real_time_factor:g}')


def _prepare(run: Run, params_dir: Path, options: RunOptions) -> None:
    """Each robot's (sped-up) actions and, with several robots, its parameters file."""
    scenario, speedup = run.scenario, run.speedup
    actions = None
    if scenario.driver:
        assert scenario.actions_file is not None  # Scenario.load: a driver has its actions
        actions = load_actions(scenario.actions_file)
        if speedup != 1.0:
            actions = speed_up(actions, speedup)
    several = len(run.robots) > 1
    for r in run.robots:
        tag = f'{scenario.name}_{r.robot.name}' if several else scenario.name
        extra: dict[str, dict[str, object]] = {}
        if actions is not None:
            r.actions = r.robot.actions(actions)
            r.actions_file = write_actions(
                params_dir / f'{tag}_actions.yaml', r.actions,
                f'{scenario.actions_file} sped up {speedup:g}x (the same arcs in '
                f'1/{speedup:g} of the time)' + ('; left and right wheels swapped (mirrored)'
                                                 if r.robot.mirrored else ''))
            extra[scenario.driver] = _driver_overrides(run, r, options.live_port is not None)
        if several:
            nodes = [*scenario.nodes, *([scenario.driver] if scenario.driver else [])]
            r.params_file = write_params(params_dir / f'{tag}.yaml', scenario, r.robot, nodes,
                                         extra)
    run.actions, run.actions_file = run.robots[0].actions, run.robots[0].actions_file


def _driver_overrides(run: Run, r: RobotRun, live: bool) -> dict[str, object]:
    """The driver's actions file and the ``wheel_cmd`` subscribers it waits for.

    The simulator and the recorder; with ``live``, ``foxglove_server`` too (it subscribes to
    every topic: two of three could otherwise be the simulator and the server).
    """
    overrides = run.scenario.driver_overrides(recorded=True, actions_file=r.actions_file)
    # ... and the monitor (it starts the clock once it sees the first command).
    overrides['min_subscribers'] += 1
    if live:
        overrides['min_subscribers'] += 1
    return overrides


def _node_args(run: Run, r: RobotRun) -> list[str]:
    """``--ros-args`` of a robot's node: the scenario's files, or its namespace and file."""
    if r.params_file is None:
        return run.scenario.ros_args()
    return ['--ros-args', '-r', f'__ns:={r.robot.namespace}', '--params-file',
            str(r.params_file)]


def _start_drivers(run: Run, children: list[Process], env: dict[str, str], say: Progress,
                   live: bool = False) -> list[Process]:
    """Start each robot's driver with its actions (they wait for their subscribers)."""
    scenario = run.scenario
    drivers = []
    for r in run.robots:
        assert r.actions is not None and r.actions_file is not None  # _prepare
        args = [*_node_args(run, r), *DRIVER_SIM_TIME]
        if r.params_file is None:  # one robot: the overrides on the command line
            for key, value in _driver_overrides(run, r, live).items():
                args += ['-p', f'{key}:={value}']
        driver = Process(scenario.driver, args, env, run.log_dir / r.robot.name,
                         log_name=f'{scenario.driver}.log', label=r.robot.label(scenario.driver))
        drivers.append(driver)
        children.append(driver)
        total = float(r.actions[:, 2].sum())
        say(f'{scenario.name}: {driver.name} drives {len(r.actions)} actions, {total:g} s '
            f'(speedup {run.speedup:g}x) from {r.actions_file}')
    return drivers


def _drive(run: Run, monitor: Monitor, children: list[Process], drivers: list[Process],
           say: Progress) -> None:
    """Start the clock once every driver is out; wait for them and ``settle`` s of odom."""
    scenario = run.scenario
    names = tuple(d.name for d in drivers)
    # Their starts are picked on the paused clock: the same stamps at any factor.
    wait_until(monitor, children, lambda: monitor.wheel_cmds > 0, STARTUP_TIMEOUT,
               f'the first command of {" and ".join(names)}')
    _start_clock(run, monitor, children, say)
    longest = max(float(r.actions[:, 2].sum()) for r in run.robots if r.actions is not None)
    ended = (*names, CLOCK)  # the clock stops (exit 0) at its end
    wait_until(monitor, children, lambda: all(d.exited() is not None for d in drivers),
               longest / max(run.real_time_factor, 1.0) + STARTUP_TIMEOUT,
               f'{" and ".join(names)} to finish', ended)
    end = _end_s(run)
    assert end is not None
    until = min(monitor.now_ns() + round(scenario.settle * SECOND_NS),
                round((end - END_MARGIN) * SECOND_NS))

    def settled() -> bool:
        return monitor.last_odom_ns is not None and monitor.last_odom_ns >= until

    wait_until(monitor, children, settled, STARTUP_TIMEOUT,
               f'{scenario.settle:g} s of odometry after the last action', ended)
    say(f'{scenario.name}: {" and ".join(names)} finished; '
        + ('every robot' if len(drivers) > 1 else 'robot') + ' at rest')


def _layout(scenario: Scenario) -> Path:
    """The Foxglove layout: the scenario's config folder's, else the installed one."""
    path = scenario.params_file.parent / LAYOUT
    return path if path.is_file() else default_config_dir() / LAYOUT


def _start_live(port: int, env: dict[str, str], log_dir: Path) -> Process:
    """``foxglove_server`` on ``port`` (loopback) in the scenario's domain."""
    from planar_robot.nodes.foxglove_server import server_args

    return Process(LIVE, server_args(port, '127.0.0.1'), env, log_dir, log_name=f'{LIVE}.log')


def _wait_live(monitor: Monitor, children: Sequence[Process], live: Process) -> str:
    """Wait for ``foxglove_server``'s ready line; the URL it says (a port in use: it exits 2)."""
    from planar_robot.nodes.foxglove_server import READY_PATTERN

    url: list[str] = []

    def ready() -> bool:
        found = READY_PATTERN.search(live.output)
        if found:
            url.append(found.group(1))
        return bool(found)

    wait_until(monitor, children, ready, STARTUP_TIMEOUT, f'{LIVE} to listen')
    return url[0]
