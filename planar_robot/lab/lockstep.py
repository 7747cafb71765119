"""How a lab run puts every node on ``sim_clock``: the clock's gates, rate and end, sim time.

The clock starts paused and keeps up with each robot's odometry (and clouds or poses), and
``diffdrive_sim`` runs in ``command_lockstep``: every command is applied at its stamp, so a
run is the same at any factor.
"""

from __future__ import annotations

from pathlib import Path

from planar_robot.lab.run import Run

__all__ = ['CLOCK', 'CLOUD_LEAD', 'DRIVER_SIM_TIME', 'END_MARGIN', 'ODOM_LEAD', 'SIM_PARAMETERS',
           'clock_args', 'clock_rate', 'end_s', 'sim_params']

CLOCK = 'sim_clock'
ODOM_LEAD = 0.3
"""s of sim time the clock may run ahead of each robot's newest odometry: below the scan
nodes' default ``wait_timeout`` (0.5 s)."""
LOOK_AHEAD = 3.0
"""diffdrive_sim's ``look_ahead`` (s): in lockstep its clock may trail the driver's by
``ODOM_LEAD`` plus a tick."""
CLOUD_LEAD = 0.45
"""s of sim time the clock may run ahead of the newest cloud: above a scan period plus its
sweep (0.2 s), below ``wait_timeout`` (0.5 s), so a scan waiting for frames never times out."""
SCAN_WAIT = 5.0
"""The scan nodes' ``wait_timeout`` (sim s: at 20x, 0.5 s would be 25 ms of wall time)."""
SCAN_QUEUE = 100
GATE_TIMEOUT = 3.0
"""Wall s the gates may hold the clock still (a lost first scan: nothing would come)."""
CLOCK_RATE = 250.0
"""/clock messages per wall second at most."""
CLOCK_ADVANCE = 0.01
"""s of sim time a /clock message advances at least: every node handles each message in
Python, so fewer cost less CPU (docs/performance.md)."""
DEFAULT_DELAY = 0.5
"""drive_script's default ``start_delay`` (s)."""
END_MARGIN = 0.1
"""s of sim time the clock runs past ``settle`` before it stops."""
SIM_PARAMETERS = {'use_sim_time': True, 'command_lockstep': True, 'look_ahead': LOOK_AHEAD,
                  'wait_timeout': SCAN_WAIT, 'queue_size': SCAN_QUEUE}
"""Every node's parameters on the clock, in a parameters file given last (it wins)."""
DRIVER_SIM_TIME = ('-p', 'use_sim_time:=true')
"""The driver's (its ``ready_timeout`` is in wall time)."""


def sim_params(run: Run, params_dir: Path) -> list[str]:
    """``--params-file`` of ``SIM_PARAMETERS`` for every node (written to ``params_dir``).

    A section per node's full name: a scenario file's ``<node>:`` would win over ``/**``.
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
    """sim_clock's ``max_rate`` at ``factor``: at least 1, at most ``CLOCK_RATE`` messages/s."""
    if factor <= 0.0:
        return CLOCK_RATE
    return max(1.0, min(CLOCK_RATE, factor / CLOCK_ADVANCE))


def clock_args(run: Run, factor: float) -> list[str]:
    """``sim_clock``'s arguments: paused at 0, ``factor``, the gates."""
    leads = [('/odom', ODOM_LEAD), *((t, CLOUD_LEAD) for t in ('/cloud', '/pose')
                                     if t in run.scenario.topics)]  # /pose: the localizer's
    gates = [f'{r.robot.topic(t)}:{lead:g}' for t, lead in leads for r in run.robots]
    args = ['--ros-args', '-p', f'real_time_factor:={float(factor)!r}', '-p', 'paused:=true',
            '-p', f'max_rate:={clock_rate(factor)!r}', '-p', f'gate_timeout:={GATE_TIMEOUT!r}']
    end = end_s(run)
    if end is not None:
        args += ['-p', f'duration:={end!r}']
    return [*args, '-p', 'keep_up_with:=[' + ', '.join(repr(g) for g in gates) + ']']


def end_s(run: Run) -> float | None:
    """Where a driven scenario's clock stops, s (None: no driver): the same at any factor."""
    scenario = run.scenario
    if not scenario.driver:
        return None
    start = float(scenario.node_params(scenario.driver).get('start_delay', DEFAULT_DELAY))
    longest = max(float(r.actions[:, 2].sum()) for r in run.robots if r.actions is not None)
    return start + longest + scenario.settle + END_MARGIN
