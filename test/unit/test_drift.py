"""The odometry error model (planar_robot.drift) as a pure function of the true wheels.

Exact when off, the biased closed form, the noise's stream, and the noise's statistics over
many seeds against the moments derived in the module's docstring.
"""

from __future__ import annotations

import math
from pathlib import Path
import re
import subprocess
import sys

import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest
import yaml

from planar_robot.actions import load_actions
from planar_robot.drift import (
    DeadReckoning,
    OdometryErrors,
    OdometryErrorsError,
    believed_arcs,
    step_normals,
)
from planar_robot.drive_config import DriveConfig
from planar_robot.drive_model import DriveModel
from planar_robot.kinematics import diffdrive
from planar_robot.testing.reference import lab_pose_at

S = 1_000_000_000
T = 20_000_000
"""ns: the 50 Hz publish grid."""
SEP = 0.5
ROUTE = [(0.8, 0.8, 1.0), (0.6, 1.4, 0.8), (-0.4, 0.4, 0.8), (-0.8, -0.8, 0.6),
         (1.4, 0.6, 0.6)]
"""A straight line, an arc, a spin in place, a reversal, an arc (v_left, v_right, s)."""
START = (1.0, -2.0, 0.5)


def drive(reckoning: DeadReckoning, route: list[tuple[float, float, float]], t0: int,
          stamps: list[int] | np.ndarray) -> np.ndarray:
    """Sample ``reckoning`` at ``stamps`` (increasing) and at every action boundary.

    Returns the poses at ``stamps``, (N, 3).
    """
    bounds = [t0 + round(sum(a[2] for a in route[:k]) * S) for k in range(len(route) + 1)]
    speeds = [(vl, vr) for vl, vr, _ in route] + [(0.0, 0.0)]
    events = sorted([(b, 0, k) for k, b in enumerate(bounds)]
                    + [(int(s), 1, i) for i, s in enumerate(stamps)])
    out = np.zeros((len(stamps), 3))
    current = (0.0, 0.0)
    for stamp, kind, k in events:
        if kind == 0:
            current = speeds[k]
            reckoning.sample(stamp, current)
        else:
            out[k] = reckoning.sample(stamp, current)[0]
    return out


def biased(route: list[tuple[float, float, float]], el: float,
           er: float) -> list[tuple[float, float, float]]:
    """The route as the odometry believes it: each wheel's speed times (1 + its error)."""
    return [(vl * (1.0 + el), vr * (1.0 + er), d) for vl, vr, d in route]


def angle_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = np.array(a, dtype=np.float64) - b
    d[..., 2] = np.arctan2(np.sin(d[..., 2]), np.cos(d[..., 2]))
    return d


# -- the model's parameters ----------------------------------------------------------------

@pytest.mark.parametrize('field, value', [
    ('left_radius', 0.6), ('right_radius', -0.51), ('separation', math.nan),
    ('wheel_noise', -0.01), ('wheel_noise', 1.5), ('wheel_noise', math.inf), ('seed', -1),
    ('seed', 2**63), ('seed', 1.5)])
def test_a_bad_field_is_refused_naming_it(field: str, value: float) -> None:
    with pytest.raises(OdometryErrorsError, match=f'^{field}: ') as info:
        OdometryErrors(**{field: value})
    assert info.value.field == field


def test_exact_only_with_no_bias_and_no_noise() -> None:
    assert OdometryErrors().exact
    assert OdometryErrors(seed=7).exact
    for field in ('left_radius', 'right_radius', 'separation', 'wheel_noise'):
        assert not OdometryErrors(**{field: 0.01}).exact


# -- the noise stream ----------------------------------------------------------------------

def reference_normals(seed: int, k: int) -> tuple[float, float]:
    """SplitMix64 on Python ints (arbitrary precision, masked), then Box-Muller, by hand."""
    mask = 2**64 - 1
    golden = 0x9E3779B97F4A7C15

    def mix(z: int) -> int:
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & mask
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & mask
        return z ^ (z >> 31)

    state = mix((seed * golden + golden) & mask)
    u = [((mix((state + (2 * k + j + 1) * golden) & mask) >> 11) + 0.5) / 2**53
         for j in (0, 1)]
    r = math.sqrt(-2.0 * math.log(u[0]))
    return r * math.cos(2.0 * math.pi * u[1]), r * math.sin(2.0 * math.pi * u[1])


@pytest.mark.parametrize('seed', [0, 1, 12345, 2**63 - 1])
def test_the_normals_are_splitmix64_and_box_muller_of_seed_and_step(seed: int) -> None:
    steps = np.array([0, 1, 2, 99, 2**40 + 3])
    z = step_normals(seed, steps)
    want = [reference_normals(seed, int(k)) for k in steps]
    assert_allclose(z, want, rtol=1e-13, atol=1e-13)


def test_a_steps_draws_depend_on_seed_and_step_alone() -> None:
    z = step_normals(5, np.arange(1000))
    assert_array_equal(step_normals(5, 417), z[417])
    assert_array_equal(step_normals(5, [[3, 9], [417, 0]]), z[[[3, 9], [417, 0]]])
    assert not np.any(step_normals(6, np.arange(1000)) == z)
    assert_array_equal(step_normals([[5], [6]], [417, 3]), [[z[417], z[3]],
                                                            step_normals(6, [417, 3])])
    with pytest.raises(ValueError, match='>= 0'):
        step_normals(5, [-1])


def test_the_normals_are_standard_and_independent() -> None:
    """Mean 0, variance 1, no left/right or step-to-step correlation: 4-sigma bounds."""
    n = 200_000
    z = step_normals(11, np.arange(n))
    assert np.all(np.abs(z.mean(axis=0)) < 4.0 / math.sqrt(n))
    assert np.all(np.abs(z.var(axis=0) - 1.0) < 4.0 * math.sqrt(2.0 / n))
    assert abs(np.mean(z[:, 0] * z[:, 1])) < 4.0 / math.sqrt(n)
    assert np.all(np.abs(np.mean(z[1:] * z[:-1], axis=0)) < 4.0 / math.sqrt(n))
    # Gaussian tails: P(|z| > 3) = 0.0027
    tail = np.mean(np.abs(z) > 3.0)
    assert abs(tail - 0.0026998) < 4.0 * math.sqrt(0.0027 / (2 * n))


# -- the estimate -------------------------------------------------------------------------

def test_believed_arcs_chain_diffdrive_one_arc_at_a_time() -> None:
    rng = np.random.default_rng(2)
    dl, dr = rng.uniform(-0.05, 0.05, 40), rng.uniform(-0.05, 0.05, 40)
    dr[5] = dl[5]  # a straight piece
    poses = believed_arcs(START, dl, dr, 0.51)
    pose = np.array(START)
    assert_allclose(poses[0], pose, atol=0)
    for k in range(40):
        pose = diffdrive(pose, dl[k], dr[k], 1.0, 0.51)
        assert_allclose(angle_error(poses[k + 1], pose), 0.0, atol=1e-12)
    many = believed_arcs(START, np.stack([dl, dr]), np.stack([dr, dl]), 0.51)
    assert many.shape == (2, 41, 3)
    assert_allclose(many[0], poses, atol=0)


def test_without_errors_the_estimate_is_the_drive_models_truth() -> None:
    model = DriveModel(DriveConfig(wheel_separation=SEP, cmd_timeout=0.0), START, 0)
    reckoning = DeadReckoning(OdometryErrors(), SEP, T, START, 0)
    t = 0
    for vl, vr, d in ROUTE:
        model.command(vl, vr, t, t)
        reckoning.sample(t, (vl, vr))
        for stamp in range(t + 7_000_000, t + round(d * S), 13_000_000):
            assert_allclose(angle_error(reckoning.sample(stamp, (vl, vr))[0],
                                        model.state_at(stamp).pose), 0.0, atol=1e-12)
        t += round(d * S)


@pytest.mark.parametrize('el, er, eb', [(0.01, -0.01, 0.02), (-0.03, 0.0, -0.05),
                                        (0.0, 0.0, 0.1), (0.2, 0.1, 0.0)])
def test_systematic_errors_give_the_icc_arcs_of_the_believed_geometry(
        el: float, er: float, eb: float) -> None:
    """At any stamps (on and off the grid): the lab's R form with the believed geometry.

    testing.reference shares no arithmetic with the package.
    """
    t0 = 3 * S + 7
    stamps = t0 + np.sort(np.random.default_rng(1).integers(0, 4 * S, 300))
    reckoning = DeadReckoning(OdometryErrors(el, er, eb), SEP, T, START, 0)
    got = drive(reckoning, ROUTE, t0, stamps)
    want = lab_pose_at(START, biased(ROUTE, el, er), SEP * (1.0 + eb), (stamps - t0) / S)
    assert_allclose(angle_error(got, want), 0.0, atol=1e-9)
    # ... and not the truth: the test can tell
    truth = lab_pose_at(START, ROUTE, SEP, (stamps - t0) / S)
    assert np.max(np.abs(angle_error(got, truth))) > 1e-3


def test_the_twist_is_the_believed_one() -> None:
    reckoning = DeadReckoning(OdometryErrors(0.01, -0.02, 0.04), SEP, T, START, 0)
    _, v, w = reckoning.sample(0, (0.6, 1.4))
    assert v == pytest.approx((0.6 * 1.01 + 1.4 * 0.98) / 2, abs=1e-15)
    assert w == pytest.approx((1.4 * 0.98 - 0.6 * 1.01) / (SEP * 1.04), abs=1e-15)


def test_with_noise_the_estimate_does_not_depend_on_where_it_is_sampled() -> None:
    """The noise lives on the grid: where the estimate is sampled changes nothing.

    Grid stamps only, or many extra stamps (a wall-clock run, speed changes): the same
    estimate, to rounding.
    """
    errors = OdometryErrors(0.01, -0.01, 0.02, wheel_noise=0.05, seed=4)
    t0 = 5 * T + 3_000_000  # the route starts off the grid
    end = t0 + round(sum(a[2] for a in ROUTE) * S)
    coarse = np.arange(6 * T, end + 10 * T, T)
    fine = np.union1d(coarse, t0 + np.random.default_rng(3).integers(0, end - t0, 500))
    a = drive(DeadReckoning(errors, SEP, T, START, 0), ROUTE, t0, coarse)
    b = drive(DeadReckoning(errors, SEP, T, START, 0), ROUTE, t0, fine)
    assert_allclose(angle_error(b[np.searchsorted(fine, coarse)], a), 0.0, atol=1e-12)
    # ... and the noise is there: another seed ends elsewhere
    c = drive(DeadReckoning(OdometryErrors(0.01, -0.01, 0.02, 0.05, seed=5), SEP, T, START,
                            0), ROUTE, t0, coarse)
    assert np.max(np.abs(angle_error(c[-1], a[-1]))) > 1e-3


def test_a_jump_back_moves_nothing_and_reset_starts_again() -> None:
    reckoning = DeadReckoning(OdometryErrors(separation=0.1), SEP, T, START, 0)
    reckoning.sample(0, (1.0, 1.2))
    here = reckoning.sample(S, (1.0, 1.2))[0]
    assert_allclose(reckoning.sample(S // 2, (1.0, 1.2))[0], here, atol=0)
    assert reckoning.stamp_ns == S
    reckoning.continue_at(10 * S)  # a clock that changed source: no time passed
    assert_allclose(reckoning.sample(10 * S, (0.0, 0.0))[0], here, atol=0)
    reckoning.reset((0.0, 0.0, 0.0), 11 * S)
    assert_allclose(reckoning.sample(12 * S, (0.0, 0.0))[0], [0.0, 0.0, 0.0], atol=0)


# -- the noise's statistics over many seeds ----------------------------------------------

SEEDS = 10_000
N_STEPS = 100
SIGMA = 0.02
SPEED = 0.5
"""m/s: each wheel rolls d = SPEED * T per step."""


def straight_ends(el: float = 0.0, er: float = 0.0, seeds: int = SEEDS) -> np.ndarray:
    """End poses (seeds, 3) of a straight run of N_STEPS whole grid steps, one per seed.

    Each seed's per-step factors from the model, the arcs of all seeds integrated at once
    (``test_many_seeds_at_once_are_dead_reckoning_seed_by_seed`` ties it to the node's path).
    """
    d = SPEED * T / S
    steps = np.arange(N_STEPS)
    travel = d * np.stack([OdometryErrors(el, er, 0.0, SIGMA, seed).factors(steps)
                           for seed in range(seeds)])
    return believed_arcs((0.0, 0.0, 0.0), travel[..., 0], travel[..., 1], SEP)[:, -1]


def test_many_seeds_at_once_are_dead_reckoning_seed_by_seed() -> None:
    ends = straight_ends(0.01, -0.005, seeds=30)
    for seed in range(30):
        reckoning = DeadReckoning(OdometryErrors(0.01, -0.005, 0.0, SIGMA, seed), SEP, T,
                                  (0.0, 0.0, 0.0), 0)
        reckoning.sample(0, (SPEED, SPEED))
        end = reckoning.sample(N_STEPS * T, (0.0, 0.0))[0]
        assert_allclose(angle_error(end, ends[seed]), 0.0, atol=1e-12)


def within_mean(samples: np.ndarray, mean: float, variance: float) -> bool:
    """The sample mean within 4 standard errors of ``mean``."""
    return abs(samples.mean() - mean) < 4.0 * math.sqrt(variance / len(samples))


def within_variance(samples: np.ndarray, variance: float) -> bool:
    """The sample variance within 4 of its standard errors (Gaussian: sqrt(2 / (n - 1)))."""
    n = len(samples)
    return abs(samples.var(ddof=1) / variance - 1.0) < 4.0 * math.sqrt(2.0 / (n - 1))


def test_a_straight_runs_end_pose_error_has_the_models_mean_and_variance() -> None:
    """The model's moments, within 4-sigma confidence bounds.

    Heading: exact Gaussian, variance 2 N (sigma d / b)^2. Lateral and along: the first-order
    moments in the module's docstring (the heading stays below 0.02 rad, so the second-order
    terms are below 1e-4 of them, far inside the bounds).
    """
    d = SPEED * T / S
    ends = straight_ends()
    var_theta = 2 * N_STEPS * (SIGMA * d / SEP) ** 2
    var_y = 2 * (SIGMA * d * d / SEP) ** 2 * (N_STEPS**3 / 3 - N_STEPS / 12)
    var_x = N_STEPS * (SIGMA * d) ** 2 / 2
    cov_y_theta = 2 * (SIGMA * d / SEP) ** 2 * d * N_STEPS**2 / 2
    x_err, y, theta = ends[:, 0] - N_STEPS * d, ends[:, 1], ends[:, 2]
    assert within_mean(theta, 0.0, var_theta) and within_variance(theta, var_theta)
    assert within_mean(y, 0.0, var_y) and within_variance(y, var_y)
    assert within_mean(x_err, 0.0, var_x) and within_variance(x_err, var_x)
    rho = cov_y_theta / math.sqrt(var_y * var_theta)  # ~0.87: y and theta move together
    r = np.corrcoef(y, theta)[0, 1]
    assert abs(r - rho) < 4.0 * (1.0 - rho**2) / math.sqrt(SEEDS)


def test_with_a_radius_bias_the_mean_heading_is_the_biased_closed_form() -> None:
    """Heading is linear in the noise: its mean is the systematic model's, exactly."""
    el, er = 0.01, -0.005
    d = SPEED * T / S
    theta = straight_ends(el, er)[:, 2]
    mean = N_STEPS * d * ((1 + er) - (1 + el)) / SEP
    var = 2 * N_STEPS * (SIGMA * d / SEP) ** 2  # the noise scales the true travel
    assert abs(mean) > 10 * math.sqrt(var / SEEDS)  # the bias shows
    assert within_mean(theta, mean, var) and within_variance(theta, var)


# -- the route tool --------------------------------------------------------------------------

def test_the_survey_drifts_as_the_readme_says() -> None:
    """tools/drift_on_route.py against the lab's R form with the believed geometry, by hand."""
    root = Path(__file__).resolve().parents[2]
    done = subprocess.run([sys.executable, str(root / 'tools' / 'drift_on_route.py'), 'survey',
                           '--left', '0.01', '--right', '-0.01', '--separation', '0.02'],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    end = float(re.search(r'dead reckoning ends ([0-9.]+) m', done.stdout).group(1))
    actions = load_actions(root / 'config' / 'survey_actions.yaml')
    pose0 = yaml.safe_load((root / 'config' / 'survey.yaml').read_text())[
        'diffdrive_sim']['ros__parameters']['initial_pose']
    t = float(actions[:, 2].sum())
    truth = lab_pose_at(pose0, actions, SEP, t)
    believed = lab_pose_at(pose0, biased([tuple(a) for a in actions], 0.01, -0.01),
                           SEP * 1.02, t)
    assert end == pytest.approx(math.hypot(*(believed[:2] - truth[:2])), abs=0.0005)
    assert end >= 0.3
