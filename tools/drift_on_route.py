r"""How far dead reckoning drifts on a scenario's route under an odometry error model.

Computed, not run: the route's true closed form (``kinematics``) against the odometry's
estimate (``drift.DeadReckoning``, sampled at every action boundary and on the publish grid),
from the scenario's ``diffdrive_sim`` parameters (robot.yaml, then the scenario's file) with
the error parameters given here on top. With noise, over many seeds.

    python tools/drift_on_route.py survey --left 0.01 --right -0.01 --separation 0.02
    python tools/drift_on_route.py survey --left 0.01 --right -0.01 --separation 0.02 \\
        --noise 0.01 --seeds 200
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import numpy as np

from planar_robot._typing import SECOND_NS
from planar_robot.actions import load_actions
from planar_robot.drift import DeadReckoning, OdometryErrors
from planar_robot.kinematics import pose_at
from planar_robot.lab.scenario import Scenario, default_config_dir
from planar_robot.nodes.odometry_errors import ODOMETRY_ERRORS

DEFAULTS = {p.name: p.default for p in ODOMETRY_ERRORS}


def errors_along(actions: np.ndarray, pose0: np.ndarray, separation: float, rate: float,
                 errors: OdometryErrors) -> tuple[float, float, float]:
    """End position error (m), largest position error (m), end heading error (rad)."""
    period = round(SECOND_NS / rate)
    t0 = period  # the route starts on the grid, as drive_script's t0 on a simulated clock
    bounds = t0 + np.concatenate([[0], np.cumsum(np.round(actions[:, 2] * SECOND_NS))])
    stamps = np.union1d(np.arange(0, int(bounds[-1]) + period, period), bounds).astype(np.int64)
    truth = pose_at(pose0, actions, separation, (stamps - t0) / SECOND_NS)
    reckoning = DeadReckoning(errors, separation, period, pose0, 0)
    speeds = [tuple(a[:2]) for a in actions] + [(0.0, 0.0)]
    k, held, est = 0, (0.0, 0.0), np.zeros_like(truth)
    for i, stamp in enumerate(stamps):
        while k < len(bounds) and bounds[k] <= stamp:
            held = speeds[k]
            k += 1
        est[i] = reckoning.sample(int(stamp), held)[0]
    off = np.hypot(est[:, 0] - truth[:, 0], est[:, 1] - truth[:, 1])
    heading = float(np.angle(np.exp(1j * (est[-1, 2] - truth[-1, 2]))))
    return float(off[-1]), float(off.max()), heading


def main(argv: Sequence[str] | None = None) -> int:
    """Print the drift of the scenario's route; the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('scenario', nargs='?', default='survey')
    parser.add_argument('--left', type=float, help='odom_left_radius_error')
    parser.add_argument('--right', type=float, help='odom_right_radius_error')
    parser.add_argument('--separation', type=float, help='odom_separation_error')
    parser.add_argument('--noise', type=float, help='odom_wheel_noise')
    parser.add_argument('--seed', type=int, help='odom_noise_seed (the first of --seeds)')
    parser.add_argument('--seeds', type=int, default=1, help='runs with noise (seed, seed+1..)')
    args = parser.parse_args(argv)
    scenario = Scenario.load(default_config_dir(), args.scenario)
    if scenario.actions_file is None:
        parser.error(f'{args.scenario}: no route (no driver)')
    params = {**DEFAULTS, **scenario.node_params('diffdrive_sim')}
    for flag, name in (('left', 'odom_left_radius_error'), ('right', 'odom_right_radius_error'),
                       ('separation', 'odom_separation_error'), ('noise', 'odom_wheel_noise'),
                       ('seed', 'odom_noise_seed')):
        if getattr(args, flag) is not None:
            params[name] = getattr(args, flag)
    actions = load_actions(scenario.actions_file)
    pose0 = np.asarray(params.get('initial_pose', [0.0, 0.0, 0.0]), dtype=np.float64)
    separation = float(params.get('wheel_separation', 0.5))
    rate = float(params.get('publish_rate', 50.0))
    print(f'{args.scenario}: {len(actions)} actions, {actions[:, 2].sum():g} s, l = '
          f'{separation:g} m, {rate:g} Hz grid; ' + ', '.join(
              f'{p.name} {params[p.name]}' for p in ODOMETRY_ERRORS[1:]))
    runs = []
    for k in range(max(1, args.seeds)):
        errors = OdometryErrors(
            float(params['odom_left_radius_error']), float(params['odom_right_radius_error']),
            float(params['odom_separation_error']), float(params['odom_wheel_noise']),
            int(params['odom_noise_seed']) + k)
        runs.append(errors_along(actions, pose0, separation, rate, errors))
    end, worst, heading = np.array(runs).T
    if len(runs) == 1:
        print(f'dead reckoning ends {end[0]:.3f} m and {np.degrees(heading[0]):.2f} deg off the '
              f'truth (at worst {worst[0]:.3f} m on the way)')
    else:
        print(f'{len(runs)} seeds: end {end.mean():.3f} m mean, {end.min():.3f} .. '
              f'{end.max():.3f} m (5 %: {np.percentile(end, 5):.3f} m); heading '
              f'{np.degrees(heading.mean()):.2f} +- {np.degrees(heading.std()):.2f} deg; worst '
              f'on the way {worst.max():.3f} m')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
