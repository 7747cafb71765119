"""Run one scenario through the live nodes and record it: processes, waits, exit statuses.

In the scenario's domain, DDS on loopback: ``sim_clock`` (paused, ``lockstep``), the recorder,
the scenario's nodes, each robot's driver (``fleet``) and, live, ``foxglove_server``. The
clock starts once the recorder listens, every driver's first command is out and the scan
consumers matched; the run ends ``settle`` s after the drivers finish and once ``min_clouds``
clouds came. Everything then gets SIGINT, the recorder first; every exit status is checked.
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
from planar_robot.lab import lockstep
from planar_robot.lab.errors import DemoError
from planar_robot.lab.fleet import fleet, write_params
from planar_robot.lab.lockstep import CLOCK, DRIVER_SIM_TIME, END_MARGIN
from planar_robot.lab.monitor import Monitor
from planar_robot.lab.run import RobotRun, Run
from planar_robot.lab.scenario import Scenario, default_config_dir
from planar_robot.nodes.scan_lookup import MATCHED
from planar_robot.processes import Process, domain_env

__all__ = ['LAYOUT', 'LIVE', 'RECORDER', 'Progress', 'RunOptions', 'run_scenario', 'wait_until']

RECORDER = 'bag_record'
SCAN_CONSUMERS = ('scan_to_world', 'scan_to_map', 'localizer')
"""Nodes that subscribe to the scans: the clock starts once they have."""
MATCH_SETTLE_S = 0.1
"""s after the scan consumers matched: the publisher's side of a match follows by a few ms."""
LIVE = 'foxglove_server'
LAYOUT = 'foxglove_layout.json'
RECORDER_DRAIN = 0.5
"""Wall s between the end of a run and stopping the recorder (it reads in 0.1 s batches)."""
STARTUP_TIMEOUT = 30.0
"""Wall s for each wait of a run (process start + discovery)."""
CLEAN_EXITS = (0, -signal.SIGINT)


@dataclass(frozen=True)
class RunOptions:
    """How to run a scenario (the same for every scenario of a demo run): the CLI's options."""

    speedup: float = 1.0
    robots: int = 1
    live_port: int | None = None
    """``foxglove_server``'s port; None: no server."""
    real_time_factor: float = 1.0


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
    """Spin ``monitor`` until ``done()``; ``DemoError`` if a child dies or ``timeout`` s pass.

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
    sim_args = lockstep.sim_params(run, run_dir / 'params')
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
                from planar_robot.nodes.foxglove_server import server_args

                live = Process(LIVE, server_args(options.live_port, '127.0.0.1'), env,
                               run.log_dir, log_name=f'{LIVE}.log')
                children.append(live)
            for r in run.robots:
                for name in scenario.nodes:
                    children.append(Process(name, [*_node_args(run, r), *sim_args], env,
                                            run.log_dir / r.robot.name, log_name=f'{name}.log',
                                            label=r.robot.label(name)))
            clock = Process(CLOCK, lockstep.clock_args(run, options.real_time_factor), env,
                            run.log_dir, log_name=f'{CLOCK}.log')
            children.append(clock)
            drivers = (_start_drivers(run, children, env, say, live is not None)
                       if scenario.driver else [])
            say(f'{tag}: started {", ".join(c.name for c in children)}; logs in {run.log_dir}')
            if live is not None:
                run.live_url = _wait_live(monitor, children, live)
                layout = scenario.params_file.parent / LAYOUT  # else the installed one
                if not layout.is_file():
                    layout = default_config_dir() / LAYOUT
                say(f'{tag}: open Foxglove -> {run.live_url} (layout: {layout})')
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
            end = lockstep.end_s(run)
            at_end = end is not None and clock.exited() == 0  # it stops there
            run.sim_s = end if at_end else monitor.now_ns() / SECOND_NS
            run.drive_wall_s = monitor.drive_wall_s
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


def _start_clock(run: Run, monitor: Monitor, children: list[Process], say: Progress) -> None:
    """Resume the paused clock once its service is up and each scan consumer logged its match.

    A best-effort scan sent before the match is lost; this process's graph cannot tell whether
    two other processes matched, so the consumer's own log line (``MATCHED``) is the sign.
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
    """The driver's actions file and its ``wheel_cmd`` subscribers to wait for.

    The simulator, the recorder, the monitor and, ``live``, ``foxglove_server`` (else it could
    be counted in the recorder's place).
    """
    overrides = run.scenario.driver_overrides(recorded=True, actions_file=r.actions_file)
    overrides['min_subscribers'] += 2 if live else 1
    return overrides


def _node_args(run: Run, r: RobotRun) -> list[str]:
    """``--ros-args`` of a robot's node: the scenario's files, or its namespace and file."""
    if r.params_file is None:
        return run.scenario.ros_args()
    return ['--ros-args', '-r', f'__ns:={r.robot.namespace}', '--params-file',
            str(r.params_file)]


def _start_drivers(run: Run, children: list[Process], env: dict[str, str], say: Progress,
                   live: bool) -> list[Process]:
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
    wait_until(monitor, children, lambda: monitor.wheel_cmds > 0, STARTUP_TIMEOUT,
               f'the first command of {" and ".join(names)}')
    _start_clock(run, monitor, children, say)
    longest = max(float(r.actions[:, 2].sum()) for r in run.robots if r.actions is not None)
    ended = (*names, CLOCK)  # the clock stops (exit 0) at its end
    wait_until(monitor, children, lambda: all(d.exited() is not None for d in drivers),
               longest / max(run.real_time_factor, 1.0) + STARTUP_TIMEOUT,
               f'{" and ".join(names)} to finish', ended)
    end = lockstep.end_s(run)
    assert end is not None
    until = min(monitor.now_ns() + round(scenario.settle * SECOND_NS),
                round((end - END_MARGIN) * SECOND_NS))
    wait_until(monitor, children,
               lambda: monitor.last_odom_ns is not None and monitor.last_odom_ns >= until,
               STARTUP_TIMEOUT, f'{scenario.settle:g} s of odometry after the last action', ended)
    say(f'{scenario.name}: {" and ".join(names)} finished; '
        + ('every robot' if len(drivers) > 1 else 'robot') + ' at rest')


def _wait_live(monitor: Monitor, children: Sequence[Process], live: Process) -> str:
    """Wait for ``foxglove_server``'s ready line; the URL it says."""
    from planar_robot.nodes.foxglove_server import READY_PATTERN

    wait_until(monitor, children, lambda: READY_PATTERN.search(live.output) is not None,
               STARTUP_TIMEOUT, f'{LIVE} to listen')
    found = READY_PATTERN.search(live.output)
    assert found is not None  # the output only grows
    return found.group(1)
