"""The lab's figures: arrays in, readable PNG/GIF files out, bad shapes refused."""

from __future__ import annotations

from pathlib import Path

from matplotlib.colors import to_rgb
import numpy as np
from numpy.testing import assert_array_equal
from PIL import Image
import pytest

from planar_robot import kinematics, se2
from planar_robot.lab import figures

LAB_ACTIONS = [[0.1, 0.5, 2.0], [0.5, 0.1, 2.0], [0.2, 0.2, 2.0], [1.0, 0.0, 4.0],
               [0.4, 0.4, 2.0], [0.2, -0.2, 2.0], [0.5, 0.5, 2.0]]
BASE = np.array([5.0, -7.0, -np.pi / 4])
MOUNT = np.array([0.2, 0.0, np.pi])


def _pixels(path: Path) -> np.ndarray:
    with Image.open(path) as im:
        assert im.format == 'PNG'
        return np.asarray(im.convert('RGB'))


def _has_color(pixels: np.ndarray, color: str, tol: int = 3) -> bool:
    rgb = np.round(np.array(to_rgb(color)) * 255).astype(int)
    return bool(np.any(np.all(np.abs(pixels.astype(int) - rgb) <= tol, axis=-1)))


@pytest.fixture
def scan_points() -> np.ndarray:
    rng = np.random.default_rng(6)
    angles = np.linspace(-np.pi / 2, np.pi / 2, 181)
    ranges = rng.uniform(1.0, 8.0, angles.size)
    return np.stack([ranges * np.cos(angles), ranges * np.sin(angles)], axis=-1)


def test_scan_laser_writes_png_and_ignores_invalid_beams(tmp_path: Path,
                                                         scan_points: np.ndarray) -> None:
    clean = figures.render_scan_laser(scan_points, tmp_path / 'clean.png')
    with_nan = np.vstack([scan_points, np.full((5, 2), np.nan)])
    dirty = figures.render_scan_laser(with_nan, tmp_path / 'sub' / 'dirty.png')
    assert dirty == tmp_path / 'sub' / 'dirty.png'
    a, b = _pixels(clean), _pixels(dirty)
    assert a.shape[0] > 300 and a.shape[1] > 300
    # NaN rows are invalid beams: not drawn, not counted in the legend.
    assert_array_equal(a, b)
    assert _has_color(a, figures.POINT_COLOR) and _has_color(a, figures.LASER_COLOR)


def test_positions_shows_robot_and_laser(tmp_path: Path) -> None:
    laser = se2.matrix_to_pose(se2.pose_to_matrix(*BASE) @ se2.pose_to_matrix(*MOUNT))
    px = _pixels(figures.render_positions(BASE, laser, tmp_path / 'positions.png'))
    assert _has_color(px, figures.ROBOT_COLOR) and _has_color(px, figures.LASER_COLOR)


def test_scan_global_differs_when_the_robot_moves(tmp_path: Path,
                                                  scan_points: np.ndarray) -> None:
    laser2odom = se2.pose_to_matrix(*BASE) @ se2.pose_to_matrix(*MOUNT)
    laser = se2.matrix_to_pose(laser2odom)
    pts = se2.transform_points(laser2odom, scan_points)
    a = _pixels(figures.render_scan_global(pts, BASE, laser, tmp_path / 'a.png'))
    moved = BASE + [0.0, 0.0, 0.5]
    b = _pixels(figures.render_scan_global(pts, moved, laser, tmp_path / 'b.png'))
    assert a.shape == b.shape and np.any(a != b)
    for color in (figures.POINT_COLOR, figures.ROBOT_COLOR, figures.LASER_COLOR):
        assert _has_color(a, color)


def test_trajectory_with_closed_form_overlay(tmp_path: Path) -> None:
    traj = kinematics.simulate([0.0, 0.0, np.pi / 4], LAB_ACTIONS, 0.5, dt=0.05)
    boundary = kinematics.simulate([0.0, 0.0, np.pi / 4], LAB_ACTIONS, 0.5).poses
    plain = _pixels(figures.render_trajectory(traj.poses, tmp_path / 'plain.png',
                                              times=traj.times))
    overlaid = _pixels(figures.render_trajectory(traj.poses, tmp_path / 'overlay.png',
                                                 times=traj.times, boundary_poses=boundary))
    assert _has_color(overlaid, figures.CLOSED_FORM_COLOR)
    assert not _has_color(plain, figures.CLOSED_FORM_COLOR)
    for color in ('tab:green', figures.ROBOT_COLOR, figures.POINT_COLOR):
        assert _has_color(plain, color)


def test_boundary_labels_merge_a_turn_in_place() -> None:
    boundary = kinematics.simulate([0.0, 0.0, np.pi / 4], LAB_ACTIONS, 0.5).poses
    labels = [label for label, _ in figures._boundary_labels(boundary)]
    # Action 6 (0.2, -0.2) turns in place: poses 5 and 6 share a position.
    assert labels == ['0', '1', '2', '3', '4', '5,6', '7']


@pytest.mark.parametrize(('samples', 'max_frames', 'expected'),
                         [(801, 60, 60), (801, 2, 2), (10, 60, 10), (1, 60, 1)])
def test_animation_frames_are_subsampled_evenly(samples: int, max_frames: int,
                                                expected: int) -> None:
    t = np.linspace(0.0, 16.0, samples)
    idx = figures.animation_frames(t, max_frames)
    assert idx.size == expected
    assert idx[0] == 0 and idx[-1] == samples - 1
    if expected > 2:
        steps = np.diff(t[idx])
        assert steps.max() - steps.min() <= 2.0 * (t[1] - t[0]) + 1e-12


def test_animation_gif_has_the_subsampled_frames(tmp_path: Path) -> None:
    traj = kinematics.simulate([0.0, 0.0, np.pi / 4], LAB_ACTIONS, 0.5, dt=0.02)
    out = figures.render_animation(traj.times, traj.poses, tmp_path / 'motion.gif',
                                   max_frames=12, fps=5.0)
    with Image.open(out) as im:
        assert im.format == 'GIF'
        assert im.n_frames == 12
        first = np.asarray(im.convert('RGB'))
        im.seek(im.n_frames - 1)
        last = np.asarray(im.convert('RGB'))
    assert np.any(first != last)
    assert out.stat().st_size < 400_000


@pytest.mark.parametrize('bad', [np.zeros((3,)), np.zeros((4, 3)), np.zeros((0, 2, 1))])
def test_points_of_the_wrong_shape_are_refused(tmp_path: Path, bad: np.ndarray) -> None:
    with pytest.raises(ValueError, match='shape'):
        figures.render_scan_laser(bad, tmp_path / 'x.png')
    assert not (tmp_path / 'x.png').exists()


def test_poses_must_be_finite_and_times_must_match(tmp_path: Path) -> None:
    poses = np.zeros((5, 3))
    with pytest.raises(ValueError, match='times'):
        figures.render_trajectory(poses, tmp_path / 'x.png', times=np.arange(4.0))
    poses[2, 1] = np.nan
    with pytest.raises(ValueError, match='finite'):
        figures.render_trajectory(poses, tmp_path / 'x.png')
    with pytest.raises(ValueError, match='times'):
        figures.render_animation(np.arange(4.0), np.zeros((5, 3)), tmp_path / 'x.gif')
