"""Run one scenario through the live nodes and record it: processes, waits, exit statuses.

``run_scenario`` starts, in the scenario's ROS domain with DDS on loopback, separate
processes from the installed executables (``lib/planar_robot/<exe>``, found as ``ros2 run``
finds them; ``planar_robot.processes``):

0. ``sim_clock``, paused at 0 s, at ``real_time_factor``: every node runs with
   ``use_sim_time:=true`` and the recorder with ``--use-sim-time``. The clock keeps up with
   ``odom`` (at most ``ODOM_LEAD`` s ahead of the newest odometry) and, while a driver runs,
   stays half its ``lead_time`` behind the newest wheel command: the run is the same at any
   factor (the factor is how fast, not what happens);
1. ``bag_record`` into ``<run>/bags/<scenario>``; then the scenario's nodes, each given
   ``--params-file robot.yaml --params-file <scenario>.yaml``;
2. once the recorder is subscribed to the scenario's topics: the driver, if any, with its
   actions (sped up ``speedup`` times: the same arcs) written to ``<run>/params/``; it waits
   for two ``wheel_cmd`` subscribers (the simulator and the recorder) and picks its start on
   the paused clock; once its first command is out the clock starts (without a driver: at
   once); the run waits for the driver to finish plus ``settle`` s of odometry (sim time);
   then for ``min_clouds`` clouds, if any;
3. stops everything (SIGINT, the recorder first) and checks every exit status.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
import signal
import sys
import time
from typing import IO

from planar_robot._typing import SECOND_NS, Array
from planar_robot.actions import load_actions, speed_up, write_actions
from planar_robot.lab.errors import DemoError
from planar_robot.lab.monitor import Monitor
from planar_robot.lab.scenario import Scenario
from planar_robot.processes import Process, domain_env

__all__ = ['RECORDER', 'Progress', 'Run', 'RunOptions', 'run_scenario', 'wait_until']

RECORDER = 'bag_record'
CLOCK = 'sim_clock'
ODOM_LEAD = 0.5
"""s of sim time the clock may run ahead of the newest odometry."""
CLOCK_RATE = 250.0
"""/clock messages per wall second at most (each advances factor / rate s)."""
DEFAULT_LEAD = 0.5
"""drive_script's default ``lead_time`` (s), when the scenario's files do not set one."""
STARTUP_TIMEOUT = 30.0
"""s for the recorder to subscribe to a scenario's topics (process start + discovery)."""
CLEAN_EXITS = (0, -signal.SIGINT)
"""Exit statuses of a process stopped with SIGINT that shut down cleanly."""


@dataclass(frozen=True)
class RunOptions:
    """How to run a scenario (the same for every scenario of a demo run)."""

    speedup: float = 1.0
    """Each action this many times faster for 1/speedup of its time (scenarios that drive)."""
    real_time_factor: float = 1.0
    """sim_clock's factor: sim seconds per wall second (0: as fast as the graph keeps up)."""


@dataclass
class Run:
    """One scenario's run: where its bag and logs went, what it drove."""

    scenario: Scenario
    domain_id: int
    bag: Path
    log_dir: Path
    wall_s: float = 0.0
    speedup: float = 1.0
    real_time_factor: float = 1.0
    sim_s: float = 0.0
    """Sim time the scenario ran (from the clock's start to the stop), s."""
    drive_wall_s: float | None = None
    """Wall time from the first to the last wheel command the monitor saw, s."""
    actions: Array | None = None
    """(K, 3) actions the driver was given (sped up), None without a driver."""
    actions_file: Path | None = None
    exits: dict[str, int] = field(default_factory=dict)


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
              real_time_factor=options.real_time_factor)
    run.bag.parent.mkdir(parents=True, exist_ok=True)
    env = domain_env(domain_id)
    started = time.monotonic()
    say(f'{tag}: {scenario.description} (ROS_DOMAIN_ID={domain_id}, loopback only)')
    children: list[Process] = []
    with Monitor(domain_id, sim_time=True) as monitor:
        try:
            children.append(Process(
                RECORDER, ['-o', str(run.bag), '--polling-interval', '0.1', '--use-sim-time',
                           '--status-interval', '60', '-x', '^/parameter_events$'],
                env, run.log_dir, log_name=f'{RECORDER}.log'))
            for name in scenario.nodes:
                children.append(Process(name, [*scenario.ros_args(), *SIM_TIME], env,
                                        run.log_dir, log_name=f'{name}.log'))
            clock = Process(CLOCK, _clock_args(scenario, options.real_time_factor), env,
                            run.log_dir, log_name=f'{CLOCK}.log')
            children.append(clock)
            say(f'{tag}: started {", ".join(c.name for c in children)}; logs in {run.log_dir}')
            topics = set(scenario.topics)
            wait_until(monitor, children,
                       lambda: monitor.subscribed_topics(RECORDER, scenario.topics) == topics,
                       STARTUP_TIMEOUT,
                       f'the recorder to subscribe to {" ".join(scenario.topics)}')
            say(f'{tag}: recording {" ".join(scenario.topics)} to {run.bag}')
            if scenario.driver:
                _drive(run, monitor, children, env, say)
            else:
                _start_clock(run, monitor, children, say)
            if scenario.min_clouds:
                first = monitor.clouds
                wait_until(monitor, children,
                           lambda: monitor.clouds - first >= scenario.min_clouds,
                           STARTUP_TIMEOUT, f'{scenario.min_clouds} clouds')
                say(f'{tag}: {monitor.clouds - first} clouds published while recording')
            run.sim_s = monitor.now_ns() / SECOND_NS
            run.drive_wall_s = monitor.drive_wall_s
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


SIM_TIME = ('-p', 'use_sim_time:=true', '-p', 'diffdrive_sim:command_lockstep:=true')


def _clock_args(scenario: Scenario, factor: float) -> list[str]:
    """``sim_clock``'s arguments: paused at 0, ``factor``, the gates (see the module doc)."""
    gates = [f'/odom:{ODOM_LEAD:g}']
    if scenario.driver:
        lead = float(scenario.node_params(scenario.driver).get('lead_time', DEFAULT_LEAD))
        gates.append(f'/wheel_cmd:{-lead / 2:g}')
    return ['--ros-args', '-p', f'real_time_factor:={float(factor)!r}', '-p', 'paused:=true',
            '-p', f'max_rate:={CLOCK_RATE!r}',
            '-p', 'keep_up_with:=[' + ', '.join(repr(g) for g in gates) + ']']


def _start_clock(run: Run, monitor: Monitor, children: list[Process], say: Progress) -> None:
    """Resume the paused clock (once the graph is ready)."""
    wait_until(monitor, children, monitor.clock_ready, STARTUP_TIMEOUT, f'{CLOCK} to serve')
    message = monitor.set_paused(False)
    say(f'{run.scenario.name}: clock {message}, real_time_factor {run.real_time_factor:g}')


def _drive(run: Run, monitor: Monitor, children: list[Process], env: dict[str, str],
           say: Progress) -> None:
    """Start the driver with the (sped-up) actions; wait for it and ``settle`` s of odom."""
    scenario, speedup = run.scenario, run.speedup
    assert scenario.actions_file is not None  # Scenario.load: a driver has its actions
    source = scenario.actions_file
    actions = load_actions(source)
    if speedup != 1.0:
        actions = speed_up(actions, speedup)
    run.actions = actions
    run.actions_file = write_actions(
        run.bag.parent.parent / 'params' / f'{scenario.name}_actions.yaml', actions,
        f'{source} sped up {speedup:g}x (the same arcs in 1/{speedup:g} of the time)')
    total = float(actions[:, 2].sum())
    overrides = scenario.driver_overrides(recorded=True, actions_file=run.actions_file)
    # ... and for the clock's gate and the monitor: both see the first command.
    overrides['min_subscribers'] = int(overrides['min_subscribers']) + 2
    args = [*scenario.ros_args()]
    for key, value in overrides.items():
        args += ['-p', f'{key}:={value}']
    driver = Process(scenario.driver, [*args, *SIM_TIME], env, run.log_dir,
                     log_name=f'{scenario.driver}.log')
    children.append(driver)
    say(f'{scenario.name}: {scenario.driver} drives {len(actions)} actions, {total:g} s '
        f'(speedup {speedup:g}x) from {run.actions_file}')
    # Its start is picked on the paused clock: the same stamps at any factor.
    wait_until(monitor, children, lambda: monitor.wheel_cmds > 0, STARTUP_TIMEOUT,
               f'the first command of {scenario.driver}')
    _start_clock(run, monitor, children, say)
    wait_until(monitor, children, lambda: driver.exited() is not None,
               total / max(run.real_time_factor, 1.0) + STARTUP_TIMEOUT,
               f'{scenario.driver} to finish', (scenario.driver,))
    until = monitor.now_ns() + round(scenario.settle * SECOND_NS)

    def settled() -> bool:
        return monitor.last_odom_ns is not None and monitor.last_odom_ns >= until

    wait_until(monitor, children, settled, STARTUP_TIMEOUT,
               f'{scenario.settle:g} s of odometry after the last action', (scenario.driver,))
    say(f'{scenario.name}: {scenario.driver} finished; robot at rest')
