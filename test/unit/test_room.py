"""The room model: box sides, ray casting and point-to-wall distances vs closed forms."""

from __future__ import annotations

import math
from pathlib import Path
import subprocess
import sys

import numpy as np
from numpy.testing import assert_allclose
import pytest

from planar_robot.room import Room, box_segments, cast_rays, distance_to_segments, load_room
from planar_robot.scan import load_scan
from planar_robot.se2 import pose_to_matrix

ROOT = Path(__file__).resolve().parents[2]
SQUARE = np.array([  # the square [0, 4] x [0, 2]
    [[0.0, 0.0], [4.0, 0.0]], [[4.0, 0.0], [4.0, 2.0]],
    [[4.0, 2.0], [0.0, 2.0]], [[0.0, 2.0], [0.0, 0.0]],
])


def test_box_segments_axis_aligned_corners_in_order() -> None:
    sides = box_segments([1.0, 2.0], [0.6, 0.4])
    assert_allclose(sides[:, 0], [[0.7, 1.8], [1.3, 1.8], [1.3, 2.2], [0.7, 2.2]], atol=1e-12)
    assert_allclose(sides[:, 1], np.roll(sides[:, 0], -1, axis=0), atol=0)


def test_box_segments_quarter_turn_swaps_the_sides() -> None:
    turned = box_segments([0.0, 0.0], [0.6, 0.4], math.pi / 2)
    assert_allclose(np.sort(np.abs(turned[:, 0, 0])), [0.2] * 4, atol=1e-12)
    assert_allclose(np.sort(np.abs(turned[:, 0, 1])), [0.3] * 4, atol=1e-12)


@pytest.mark.parametrize('angle', [-1.2, -0.5, 0.0, 0.3, 1.0])
def test_ray_to_a_wall_at_distance_d_has_range_d_over_cos(angle: float) -> None:
    wall = np.array([[[3.0, -100.0], [3.0, 100.0]]])
    r = cast_rays(wall, [1.0, 0.5], [angle])
    assert_allclose(r, [2.0 / math.cos(angle)], rtol=1e-12)


@pytest.mark.parametrize('angle', [math.pi, math.pi / 2, -math.pi / 2, 2.0])
def test_rays_away_from_or_along_a_wall_hit_nothing(angle: float) -> None:
    wall = np.array([[[3.0, -1.0], [3.0, 1.0]]])
    assert cast_rays(wall, [1.0, 0.0], [angle])[0] == np.inf


def test_ray_through_a_segment_end_hits_it_and_just_past_misses() -> None:
    wall = np.array([[[2.0, 0.0], [2.0, 1.0]]])
    end = math.atan2(1.0, 1.0)  # from (1, 0) straight at the end (2, 1)
    assert_allclose(cast_rays(wall, [1.0, 0.0], [end]), [math.sqrt(2.0)], rtol=1e-12)
    assert cast_rays(wall, [1.0, 0.0], [end + 1e-9])[0] == np.inf


def test_nearest_of_several_walls_wins() -> None:
    walls = np.array([[[5.0, -1.0], [5.0, 1.0]], [[2.0, -1.0], [2.0, 1.0]],
                      [[-1.0, -1.0], [-1.0, 1.0]]])
    assert_allclose(cast_rays(walls, [0.0, 0.0], [0.0, math.pi]), [2.0, 1.0], rtol=1e-12)


def test_random_rays_in_a_box_match_the_closed_form_and_end_on_a_wall() -> None:
    rng = np.random.default_rng(4)
    origins = rng.uniform([0.1, 0.1], [3.9, 1.9], size=(500, 2))
    angles = rng.uniform(-math.pi, math.pi, size=500)
    r = cast_rays(SQUARE, origins, angles)
    d = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    with np.errstate(divide='ignore'):
        tx = np.where(d[:, 0] > 0, (4.0 - origins[:, 0]) / d[:, 0], -origins[:, 0] / d[:, 0])
        ty = np.where(d[:, 1] > 0, (2.0 - origins[:, 1]) / d[:, 1], -origins[:, 1] / d[:, 1])
    assert_allclose(r, np.minimum(tx, ty), rtol=1e-12)
    hits = origins + r[:, None] * d
    assert np.max(distance_to_segments(SQUARE, hits)) < 1e-12


def test_distance_to_segments_foot_inside_and_beyond_the_ends() -> None:
    seg = np.array([[[0.0, 0.0], [2.0, 0.0]]])
    pts = np.array([[1.0, 0.5], [3.0, 0.0], [-1.0, -1.0], [2.0, -0.25]])
    assert_allclose(distance_to_segments(seg, pts), [0.5, 1.0, math.sqrt(2.0), 0.25],
                    atol=1e-15)


def test_room_cast_uses_the_laser_pose() -> None:
    room = Room(SQUARE)
    laser2world = pose_to_matrix(1.0, 1.0, math.pi / 2)  # facing +y
    assert_allclose(room.cast(laser2world, [0.0, math.pi / 2, -math.pi / 2]), [1.0, 1.0, 3.0],
                    rtol=1e-12)


def test_project_room_file_loads_walls_and_boxes() -> None:
    room = load_room(ROOT / 'data' / 'room.yaml')
    assert room.segments.shape == (4 + 4 * 4, 2, 2)
    assert room.frame == 'odom'
    # The robot base and the laser stand in free space, inside the walls.
    lab = pose_to_matrix(5.0, -7.0, -math.pi / 4) @ pose_to_matrix(0.2, 0.0, math.pi)
    inside = np.array([[5.0, -7.0], lab[:2, 2]])
    assert np.all(room.distance(inside) >= 0.5 - 1e-12)  # the cabinet is 0.5 m from the laser
    assert np.all(np.isfinite(room.cast(lab, np.linspace(-math.pi, math.pi, 720))))


@pytest.mark.parametrize(('text', 'where'), [
    ('walls: [[[0, 0], [1]]]', 'walls[0]'),
    ('walls: [[[0, 0], [0, 0]]]', 'walls[0]: zero-length'),
    ('walls: [[[0, 0], [1, x]]]', 'walls[0]'),
    ('boxes: [{center: [0, 0]}]', 'boxes[0]'),
    ('boxes: [{center: [0, 0], size: [1, -1]}]', 'boxes[0].size'),
    ('boxes: [{center: [0, 0], size: [1, 1], yaw: north}]', 'boxes[0].yaw'),
    ('walls: []', 'no walls'),
    ('- just a list', 'mapping'),
    ('walls: [[', 'not valid YAML'),
])
def test_malformed_room_files_name_the_file_and_entry(tmp_path: Path, text: str,
                                                      where: str) -> None:
    path = tmp_path / 'bad_room.yaml'
    path.write_text(text)
    with pytest.raises(ValueError, match='bad_room.yaml') as info:
        load_room(path)
    assert where in str(info.value)


def test_room_pose_places_the_room_frame_in_the_world(tmp_path: Path) -> None:
    path = tmp_path / 'turned.yaml'
    path.write_text('pose: [1.0, 2.0, 1.5707963267948966]\n'
                    'walls: [[[0.0, 0.0], [3.0, 0.0]]]\n'
                    'boxes: [{center: [1.0, 1.0], size: [2.0, 0.5]}]\n')
    room = load_room(path)
    # Room x is world y: the wall runs from (1, 2) to (1, 5).
    assert_allclose(room.segments[0], [[1.0, 2.0], [1.0, 5.0]], atol=1e-12)
    assert_allclose(room.segments[1:], box_segments([0.0, 3.0], [2.0, 0.5], math.pi / 2),
                    atol=1e-12)


@pytest.mark.parametrize('pose', ['[1.0, 2.0]', '[0, 0, .nan]', 'north'])
def test_bad_room_pose_is_named(tmp_path: Path, pose: str) -> None:
    path = tmp_path / 'room.yaml'
    path.write_text(f'pose: {pose}\nwalls: [[[0, 0], [1, 0]]]\n')
    with pytest.raises(ValueError, match=r'room.yaml: pose: expected \[x, y, yaw\]'):
        load_room(path)


def test_missing_room_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match='nowhere.yaml: cannot be read'):
        load_room(tmp_path / 'nowhere.yaml')


def test_generator_reproduces_the_committed_scan_file(tmp_path: Path) -> None:
    out = tmp_path / 'laserscan.dat'
    done = subprocess.run([sys.executable, str(ROOT / 'tools' / 'make_laserscan.py'),
                           '--out', str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert out.read_bytes() == (ROOT / 'data' / 'laserscan.dat').read_bytes()
    ranges = load_scan(out)
    assert ranges.shape == (1, 361)
    assert 0.5 <= ranges.min() and ranges.max() < 11.5


def test_generator_refuses_a_laser_outside_the_room(tmp_path: Path) -> None:
    done = subprocess.run([sys.executable, str(ROOT / 'tools' / 'make_laserscan.py'),
                           '--out', str(tmp_path / 'x.dat'), '--pose', '50', '0', '0'],
                          capture_output=True, text=True)
    assert done.returncode == 2
    assert 'hit nothing' in done.stderr
    assert not (tmp_path / 'x.dat').exists()


def test_hit_points_are_where_the_beams_meet_the_walls() -> None:
    room = Room(segments=SQUARE)
    laser2world = pose_to_matrix(1.0, 1.5, math.pi / 2)   # looking along +y
    angles = np.array([0.0, math.pi / 2, -math.pi / 2, math.pi, math.atan2(-3.0, 0.25)])
    points = room.hit_points(laser2world, angles)
    # +y -> (1, 2); left (-x) -> (0, 1.5); right (+x) -> (4, 1.5); back -> (1, 0);
    # the last beam (3 right, 0.25 ahead in the laser frame: (3, 0.25) in the world)
    # -> the wall x = 4, 3 m right of the laser, at y = 1.5 + 0.25
    assert_allclose(points, [[1.0, 2.0], [0.0, 1.5], [4.0, 1.5], [1.0, 0.0],
                             [4.0, 1.75]], atol=1e-12)


def test_hit_points_per_beam_poses_and_range_limits() -> None:
    room = Room(segments=SQUARE)
    # a laser moving along x, one pose per beam, each looking along -y (the wall y = 0)
    laser2world = np.stack([pose_to_matrix(0.5 + k, 1.8, -math.pi / 2) for k in range(3)])
    points = room.hit_points(laser2world, np.zeros(3))
    assert_allclose(points, [[0.5, 0.0], [1.5, 0.0], [2.5, 0.0]], atol=1e-12)
    # ranges 1.8 m: outside [0, 1.5] -> NaN rows; inside [1.8, 2] kept
    assert np.all(np.isnan(room.hit_points(laser2world, np.zeros(3), 0.0, 1.5)))
    assert_allclose(room.hit_points(laser2world, np.zeros(3), 1.8, 2.0), points, atol=1e-12)
    # a beam out of an open room (one wall only) hits nothing: NaN
    wall = Room(segments=SQUARE[:1])
    got = wall.hit_points(pose_to_matrix(1.0, 1.0, 0.0), np.array([-math.pi / 2, math.pi / 2]))
    assert_allclose(got[0], [1.0, 0.0], atol=1e-12)
    assert np.all(np.isnan(got[1]))
    with pytest.raises(ValueError, match=r'\(3, 3\) or \(2, 3, 3\)'):
        room.hit_points(laser2world, np.zeros(2))
