"""The locomotion scenario on sim_clock at rising factors: exact up to which, how fast.

For each ``real_time_factor`` (``--factors``; 0 = as fast as the graph keeps up) the
scenario runs through the live nodes (``planar_robot.lab.runner``, as ``lab_demo`` runs it,
no figures); its bag is read back and every odometry pose compared with the closed form.
Prints, per factor: the largest pose error, the drive's wall time (first to last wheel
command, 16 s of robot time), the whole scenario's wall time, and whether it was exact
(every pose within 1e-9 m / rad). Then the highest exact factor and its drive time; the goal
is 16 s of robot time in under 1.5 s of wall time. Nothing is asserted.

    python bench/bench_sim_clock.py [--factors 1 10 20 50 100 0]
"""

from __future__ import annotations

import argparse
import io
from pathlib import Path
import tempfile

import numpy as np

from planar_robot.actions import load_actions
from planar_robot.domains import claim_domain_id
from planar_robot.lab import bagdata
from planar_robot.lab.runner import Progress, RunOptions, run_scenario
from planar_robot.lab.scenario import Scenario, default_config_dir
from planar_robot.testing.reference import lab_pose_at

EXACT = 1e-9
GOAL_S = 1.5


def run(factor: float, out: Path) -> tuple[float, float | None, float, int]:
    """(max pose error, drive wall s, scenario wall s, poses) at ``factor``."""
    scenario = Scenario.load(default_config_dir(), 'locomotion')
    with claim_domain_id() as did:
        r = run_scenario(scenario, out / f'x{factor:g}', did, Progress(io.StringIO()),
                         RunOptions(real_time_factor=factor))
    data = bagdata.load(r.bag)
    assert data.odom is not None and data.commands is not None
    t0 = int(data.commands.stamps_ns[0])
    pose0 = scenario.node_params('diffdrive_sim')['initial_pose']
    expected = lab_pose_at(pose0, load_actions(scenario.actions_file), 0.5,
                           (data.odom.stamps_ns - t0) / 1e9)
    d = data.odom.poses - expected
    d[:, 2] = np.arctan2(np.sin(d[:, 2]), np.cos(d[:, 2]))
    return float(np.abs(d).max()), r.drive_wall_s, r.wall_s, len(d)


def main() -> None:
    """Run every factor and print the table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--factors', type=float, nargs='+', default=[1, 10, 20, 50, 100, 0])
    args = p.parse_args()
    print(f'{"factor":>7} {"poses":>6} {"max error":>10} {"drive wall s":>12} '
          f'{"scenario wall s":>15}  exact')
    best: tuple[float, float] | None = None
    with tempfile.TemporaryDirectory() as tmp:
        for factor in args.factors:
            err, drive, wall, n = run(factor, Path(tmp))
            exact = err <= EXACT
            print(f'{factor:7g} {n:6d} {err:10.2e} {drive or float("nan"):12.3f} {wall:15.2f}  '
                  f'{"yes" if exact else "NO"}', flush=True)
            rank = factor if factor else float('inf')
            if exact and drive is not None and (best is None or rank > (best[0] or float('inf'))):
                best = (factor, drive)
    if best is None:
        print('no factor gave the exact result')
        return
    label = 'as fast as it keeps up (0)' if best[0] == 0 else f'{best[0]:g}'
    print(f'highest exact factor: {label}: the 16 s drive in {best[1]:.3f} s of wall time '
          f'(goal < {GOAL_S} s: {"met" if best[1] < GOAL_S else "NOT met"})')


if __name__ == '__main__':
    main()
