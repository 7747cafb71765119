"""lab_demo: the lab end to end. Live nodes, one bag per scenario, figures and a report.

The command line only: each scenario of the config folder runs in a domain of its own
(``runner``), then its bag is read back and analysed (``analysis``) into ``<run>/report.md``
and ``report.json`` (``report``). Exit status 2 for a bad command line, 1 for a failed run.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import datetime
import errno
import math
import os
from pathlib import Path
import signal
import socket
import sys
from typing import Any

from planar_robot.bag.errors import BagError, UnknownTypeError
from planar_robot.domains import DomainError, claim_domain_ids
from planar_robot.lab import analysis, report
from planar_robot.lab.animation import GIF_MAX_FRAMES
from planar_robot.lab.errors import DemoError
from planar_robot.lab.fleet import MAX_ROBOTS
from planar_robot.lab.run import Run
from planar_robot.lab.runner import Progress, RunOptions, run_scenario
from planar_robot.lab.scenario import Scenario, available, default_config_dir

__all__ = ['main']

ALL = 'all'
MAX_SPEEDUP = 16.0
MAX_FACTOR = 1000.0
LIVE_PORT = 8765


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='lab_demo', description='Run the lab end to end: live nodes, bags, figures and '
                                     'a report under runs/<timestamp>/.')
    p.add_argument('--out', type=Path,
                   help='run folder (default runs/<timestamp> in the current directory)')
    p.add_argument('--scenario', default=ALL, metavar='NAME',
                   help='which scenario to run: a config file with a lab_scenario section '
                        '(sensing, locomotion; default: all, in their order)')
    p.add_argument('--locomotion-speedup', type=float, default=1.0, metavar='K',
                   help='drive each action K times faster for 1/K of its time: the same '
                        'path in 16/K s (default 1)')
    p.add_argument('--real-time-factor', type=float, default=1.0, metavar='K',
                   help='run each scenario on sim_clock, K s of robot time per s of wall '
                        'time (0: as fast as the nodes keep up); the results are the same '
                        'at any K (default 1)')
    p.add_argument('--robots', type=int, default=1, metavar='N',
                   help=f'robots per scenario (1..{MAX_ROBOTS}, default 1): robot k in '
                        'namespace /robotk with frames robotk/*, 1 m left of robot k-1, even '
                        'ones driving the actions mirrored; one bag for all')
    p.add_argument('--live', action='store_true',
                   help='run foxglove_server beside each scenario and print the URL to open '
                        'in Foxglove (layout: config/foxglove_layout.json)')
    p.add_argument('--live-port', type=int, default=LIVE_PORT, metavar='PORT',
                   help=f'the port of --live (default {LIVE_PORT}; loopback only)')
    p.add_argument('--max-frames', type=int, default=GIF_MAX_FRAMES,
                   help=f'animation frames at most (default {GIF_MAX_FRAMES})')
    p.add_argument('--config-dir', type=Path,
                   help='folder with robot.yaml and the scenario files '
                        '(default: the installed share/planar_robot/config)')
    return p


def _usage_error(msg: str) -> int:
    print(f'lab_demo: error: {msg}', file=sys.stderr)
    return 2


def _run_dir(out: Path | None) -> Path:
    if out is not None:
        return out
    base = Path('runs') / datetime.datetime.now().strftime('%Y%m%d-%H%M%S')
    path, i = base, 1
    while path.exists():
        path, i = base.with_name(f'{base.name}-{i}'), i + 1
    return path


def _port_in_use(port: int) -> bool:
    """Whether something listens on 127.0.0.1:``port`` (closing connections do not count)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(('127.0.0.1', port))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                return True
            raise
    return False


def _terminate(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt(f'signal {signum}')


class _UsageError(Exception):
    """A command line naming what the config folder does not have (exit 2)."""


def _scenarios(config_dir: Path, choice: str) -> list[Scenario]:
    """The scenarios to run (``choice`` or all, in their order), each checked."""
    names = available(config_dir)
    if choice != ALL and choice not in names:
        raise _UsageError(f'--scenario must be one of {", ".join((*names, ALL))}, '
                          f'got {choice!r}')
    scenarios = [Scenario.load(config_dir, name)
                 for name in (names if choice == ALL else (choice,))]
    for scenario in scenarios:
        analysis.check(scenario)
    return scenarios


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``lab_demo`` / ``python -m planar_robot.lab.demo``; the exit status."""
    args = _parser().parse_args(argv)
    if not (math.isfinite(args.locomotion_speedup)
            and 0.0 < args.locomotion_speedup <= MAX_SPEEDUP):
        return _usage_error(f'--locomotion-speedup must be in (0, {MAX_SPEEDUP:g}]')
    if not (math.isfinite(args.real_time_factor) and 0.0 <= args.real_time_factor
            <= MAX_FACTOR):
        return _usage_error(f'--real-time-factor must be in [0, {MAX_FACTOR:g}]')
    if args.max_frames < 2:
        return _usage_error('--max-frames must be >= 2')
    if not 1 <= args.robots <= MAX_ROBOTS:
        return _usage_error(f'--robots must be in 1..{MAX_ROBOTS}, got {args.robots}')
    if args.live:
        if not 1 <= args.live_port <= 65535:
            return _usage_error(f'--live-port must be in 1..65535, got {args.live_port}')
        try:
            in_use = _port_in_use(args.live_port)
        except OSError as exc:
            return _usage_error(f'--live-port {args.live_port}: cannot listen on it: '
                                f'{exc.strerror}')
        if in_use:
            return _usage_error(f'--live-port {args.live_port} is in use on 127.0.0.1 '
                                '(another foxglove_server or foxglove_bridge?); choose another '
                                'with --live-port N')
    run_dir = _run_dir(args.out)
    say = Progress()
    try:
        config_dir = args.config_dir or default_config_dir()
        scenarios = _scenarios(config_dir, args.scenario)
    except _UsageError as exc:
        return _usage_error(str(exc))
    except (ValueError, OSError) as exc:  # ScenarioError: not installed, a bad file
        say(f'error: {exc}')
        return 1
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # this process's monitor too
    signal.signal(signal.SIGTERM, _terminate)  # stop the children as Ctrl-C does
    options = RunOptions(speedup=args.locomotion_speedup, robots=args.robots,
                         real_time_factor=args.real_time_factor,
                         live_port=args.live_port if args.live else None)
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        say(f'lab demo: {", ".join(s.name for s in scenarios)} -> {run_dir} '
            f'(config {config_dir})')
        runs: list[Run] = []
        with claim_domain_ids(len(scenarios)) as ids:
            for scenario, did in zip(scenarios, ids):
                runs.append(run_scenario(scenario, run_dir, did, say, options))
        result: dict[str, Any] = {
            'created': datetime.datetime.now().isoformat(timespec='seconds'),
            'run_dir': str(run_dir), 'scenarios': {}}
        figures_dir = run_dir / 'figures'
        for run in runs:
            say(f'{run.scenario.name}: reading {run.bag} back, rendering figures')
            result['scenarios'][run.scenario.name] = analysis.analyse(run, args.max_frames,
                                                                      figures_dir)
    except (DemoError, BagError, UnknownTypeError, DomainError, OSError, ValueError) as exc:
        say(f'error: {exc}')
        return 1
    except KeyboardInterrupt:
        say(f'interrupted: every process stopped; partial results in {run_dir}')
        return 130
    _, md_path = report.write(result, run_dir)
    for line in report.summary(result):
        say(line)
    say(f'figures: {figures_dir}')
    for path in report.figure_paths(result):
        print(f'    {path}', flush=True)
    say(f'report: {md_path}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
