"""laserscan.dat parsing and polar -> Cartesian points."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest

from planar_robot.scan import (
    ScanFileError,
    angle_increment_for,
    beam_angles,
    beam_directions,
    beam_phasors,
    load_scan,
    save_scan,
    scan_points,
    valid_mask,
)


def write(tmp_path: Path, content: str | bytes, name: str = 'scan.dat') -> Path:
    p = tmp_path / name
    if isinstance(content, bytes):
        p.write_bytes(content)
    else:
        p.write_text(content)
    return p


@pytest.mark.parametrize('content', [
    '1.5 2.25 3\n', '1.5\t2.25   3', '  1.5 2.25 3  \r\n', '1.5\n2.25\n3\n', '1.5\r\n2.25\r\n3',
    '\n\n1.5 2.25 3\n\n',
])
def test_one_scan_in_any_layout(tmp_path: Path, content: str) -> None:
    got = load_scan(write(tmp_path, content))
    assert got.shape == (1, 3)
    assert_array_equal(got[0], [1.5, 2.25, 3.0])


def test_several_rows_are_several_scans(tmp_path: Path) -> None:
    got = load_scan(write(tmp_path, '1 2 3\n4 5 6\r\n7 8 9\n'))
    assert_array_equal(got, [[1, 2, 3], [4, 5, 6], [7, 8, 9]])


def test_invalid_beams_kept(tmp_path: Path) -> None:
    got = load_scan(write(tmp_path, '1 nan inf -inf -2 NaN Inf\n'))
    assert got.shape == (1, 7)
    assert np.isnan(got[0, 1]) and np.isnan(got[0, 5])
    assert got[0, 2] == np.inf and got[0, 3] == -np.inf and got[0, 4] == -2.0


@pytest.mark.parametrize(('content', 'where', 'what'), [
    ('', 'scan.dat: empty', 'empty'),
    ('  \n \r\n', 'scan.dat: empty', 'empty'),
    ('1 2 3\n4 x5 6\n', 'scan.dat:2:2', "'x5'"),
    ('1 2 3\n4 5\n', 'scan.dat:2', 'ragged'),
    ('1,2,3\n', 'scan.dat:1:1', "'1,2,3'"),
])
def test_malformed_files_name_file_and_position(tmp_path: Path, content: str, where: str,
                                                what: str) -> None:
    with pytest.raises(ScanFileError) as info:
        load_scan(write(tmp_path, content))
    assert where in str(info.value)
    assert what in str(info.value)
    assert str(tmp_path) in str(info.value)


def test_error_positions_are_attributes(tmp_path: Path) -> None:
    with pytest.raises(ScanFileError) as info:
        load_scan(write(tmp_path, '1 2\n\n3 4\n5 6 seven\n'))
    assert (info.value.line, info.value.column) == (4, 3)
    assert isinstance(info.value, ValueError)


def test_missing_directory_binary(tmp_path: Path) -> None:
    with pytest.raises(ScanFileError, match='no such file'):
        load_scan(tmp_path / 'nope.dat')
    with pytest.raises(ScanFileError, match='directory'):
        load_scan(tmp_path)
    with pytest.raises(ScanFileError, match='not a text file'):
        load_scan(write(tmp_path, b'\xff\xfe\x00\x01'))


@pytest.mark.skipif(os.geteuid() == 0, reason='root reads any file')
def test_unreadable(tmp_path: Path) -> None:
    p = write(tmp_path, '1 2 3')
    p.chmod(0)
    with pytest.raises(ScanFileError, match='permission'):
        load_scan(p)


def test_save_load_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    r = rng.uniform(0.1, 10, (2, 361))
    save_scan(tmp_path / 'out.dat', r)
    back = load_scan(tmp_path / 'out.dat')
    assert_allclose(back, r, rtol=0, atol=0.005 + 1e-12)
    assert (tmp_path / 'out.dat').read_text().count('\n') == 2


def test_angles_from_the_index() -> None:
    inc = angle_increment_for(361, -np.pi / 2, np.pi / 2)
    assert inc == pytest.approx(np.pi / 360, abs=1e-15)
    a = beam_angles(361, -np.pi / 2, inc)
    assert a[0] == -np.pi / 2
    assert a[180] == pytest.approx(0.0, abs=1e-15)
    assert a[-1] == pytest.approx(np.pi / 2, abs=1e-14)
    assert_allclose(a, np.linspace(-np.pi / 2, np.pi / 2, 361), rtol=0, atol=1e-14)


@pytest.mark.parametrize(('beams', 'lo', 'hi'), [(1, 0.0, 1.0), (10, 1.0, 1.0), (10, 1.0, 0.0)])
def test_angle_increment_rejects(beams: int, lo: float, hi: float) -> None:
    with pytest.raises(ValueError):
        angle_increment_for(beams, lo, hi)


def test_validity_bounds_are_inclusive() -> None:
    r = np.array([0.1, 0.2, 5.0, 10.0, 10.0001, np.nan, np.inf, -1.0, 0.19999])
    assert_array_equal(valid_mask(r, 0.2, 10.0),
                       [False, True, True, True, False, False, False, False, False])


@pytest.mark.parametrize(('range_min', 'range_max', 'expected'), [
    (-np.inf, 10.0, [True, True, True, False, False, False, True]),
    (-1.0, 10.0, [True, True, True, False, False, False, True]),
    (0.2, np.inf, [False, True, True, True, False, False, False]),
    (-np.inf, np.inf, [True, True, True, True, False, False, True]),
    (np.nan, 10.0, [False] * 7),
])
def test_validity_with_infinite_or_nan_bounds(range_min: float, range_max: float,
                                              expected: list[bool]) -> None:
    # inf and -inf are never valid, whatever the bounds (REP-117: no return / too close).
    r = np.array([0.1, 0.2, 5.0, 11.0, np.nan, np.inf, -1.0])
    assert_array_equal(valid_mask(r, range_min, range_max), expected)


def test_scan_points_polar_to_cartesian() -> None:
    inc = np.pi / 2
    pts, mask = scan_points([1.0, 2.0, np.nan], -np.pi / 2, inc, 0.0, 30.0)
    assert_array_equal(mask, [True, True, False])
    assert_allclose(pts[:2], [[0.0, -1.0], [2.0, 0.0]], rtol=0, atol=1e-15)
    assert np.all(np.isnan(pts[2]))


def test_scan_points_rejects_non_1d() -> None:
    with pytest.raises(ValueError, match='1-D'):
        scan_points(np.zeros((2, 3)), 0.0, 0.1, 0.0, 1.0)


def test_beam_phasors_are_the_directions_as_complex() -> None:
    d = beam_directions(181, -1.0, 0.01)
    p = beam_phasors(181, -1.0, 0.01)
    assert p.dtype == np.complex128 and not p.flags.writeable
    assert_array_equal(p.real, d[:, 0])
    assert_array_equal(p.imag, d[:, 1])
    assert beam_phasors(181, -1.0, 0.01) is p


def test_beam_directions_cached_read_only_and_exact() -> None:
    d = beam_directions(361, -np.pi / 2, np.pi / 360)
    a = beam_angles(361, -np.pi / 2, np.pi / 360)
    assert_allclose(d, np.stack([np.cos(a), np.sin(a)], axis=1), rtol=0, atol=0)
    assert beam_directions(361, -np.pi / 2, np.pi / 360) is d
    assert not d.flags.writeable
    assert beam_directions(361, -np.pi / 2, np.pi / 180) is not d
