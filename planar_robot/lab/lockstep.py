"""How a lab run puts every node on ``sim_clock``: the clock's gates, rate and end, sim time.

``sim_clock`` starts paused at 0 s, at ``real_time_factor``: every node runs with
``use_sim_time:=true`` (``sim_params``, a parameters file given last) and the recorder with
``--use-sim-time``. The clock keeps up with each robot's ``odom`` (at most ``ODOM_LEAD`` s
ahead of its newest odometry; with clouds or poses recorded, ``CLOUD_LEAD`` of those), and
``diffdrive_sim`` runs in ``command_lockstep``: while a driver publishes, its odometry waits at
the newest command received. So every command is applied at its stamp and a run is the same at
any factor (the factor is how fast, not what happens). A driven scenario's clock stops at
``end_s``.
"""

from __future__ import annotations

from pathlib import Path

from planar_robot.lab.run import Run

__all__ = ['CLOCK', 'CLOUD_LEAD', 'DRIVER_SIM_TIME', 'END_MARGIN', 'ODOM_LEAD', 'SIM_PARAMETERS',
           'clock_args', 'clock_rate', 'end_s', 'sim_params']

CLOCK = 'sim_clock'
"""The clock's executable."""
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
GATE_TIMEOUT = 3.0
"""Wall seconds the gates may hold the clock still (a lost first scan: nothing would come)."""
CLOCK_RATE = 250.0
"""/clock messages per wall second at most (each advances factor / rate s)."""
CLOCK_ADVANCE = 0.01
"""s of sim time a /clock message advances at least: at factors below
``CLOCK_RATE * CLOCK_ADVANCE`` (2.5) the clock sends fewer messages (100 a second at factor
1; gazebo_ros sends 10), each a whole number of ``step``s as always. Every node on the clock
handles each message (a Python callback), so fewer cost less CPU (docs/performance.md)."""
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


def sim_params(run: Run, params_dir: Path) -> list[str]:
    """``--params-file`` of ``SIM_PARAMETERS`` for every node (written to ``params_dir``).

    One section per node under its full name (a scenario file's ``<node>:`` section would
    win over a ``/**`` one), given after the scenario's files (the later file wins).
    """
    import yaml

    names = [f'{r.robot.namespace.rstrip("/")}/{node}' for r in run.robots
             for node in run.scenario.nodes]
    path = params_dir / f'{run.scenario.name}_sim_time.yaml'
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('# lab_demo: every node on sim_clock (planar_robot/lab/lockstep.py)\n'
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


def clock_args(run: Run, factor: float) -> list[str]:
    """``sim_clock``'s arguments: paused at 0, ``factor``, the gates (the module docstring)."""
    gates = [f'{r.robot.topic("/odom")}:{ODOM_LEAD:g}' for r in run.robots]
    if '/cloud' in run.scenario.topics:
        gates += [f'{r.robot.topic("/cloud")}:{CLOUD_LEAD:g}' for r in run.robots]
    if '/pose' in run.scenario.topics:   # the localizer's: a scan waiting is never timed out
        gates += [f'{r.robot.topic("/pose")}:{CLOUD_LEAD:g}' for r in run.robots]
    args = ['--ros-args', '-p', f'real_time_factor:={float(factor)!r}', '-p', 'paused:=true',
            '-p', f'max_rate:={clock_rate(factor)!r}', '-p', f'gate_timeout:={GATE_TIMEOUT!r}']
    end = end_s(run)
    if end is not None:
        args += ['-p', f'duration:={end!r}']
    return [*args, '-p', 'keep_up_with:=[' + ', '.join(repr(g) for g in gates) + ']']


def end_s(run: Run) -> float | None:
    """Where a driven scenario's clock stops, s (None: no driver).

    The drivers' start (the paused clock's 0 plus ``start_delay``), the longest drive,
    ``settle`` and ``END_MARGIN``: the run ends at the same sim time at any factor (what the
    robot did at rest, what the laser saw meanwhile: the same).
    """
    scenario = run.scenario
    if not scenario.driver:
        return None
    start = float(scenario.node_params(scenario.driver).get('start_delay', DEFAULT_DELAY))
    longest = max(float(r.actions[:, 2].sum()) for r in run.robots if r.actions is not None)
    return start + longest + scenario.settle + END_MARGIN
