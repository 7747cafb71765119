"""Map files in nav2_map_server's format: the rules byte by byte, and round trips."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.testing import assert_array_equal
import pytest
import yaml

from planar_robot.map_io import (
    GridMap,
    MapFileError,
    grid_to_pixels,
    load_map,
    pixels_to_grid,
    read_pgm,
    save_map,
    write_pgm,
)

# every grid value once: unknown, 0..100
VALUES = np.concatenate([[-1], np.arange(101)]).astype(np.int8)


def _grid(rng: np.random.Generator, h: int = 7, w: int = 11) -> GridMap:
    values = rng.choice(VALUES, size=(h, w)).astype(np.int8)
    return GridMap(values, 0.05, np.array([-1.234567, 2.5, 0.0]))


def test_trinary_save_rule_for_every_value() -> None:
    px = grid_to_pixels(VALUES[None, :], 'trinary', occupied_thresh=0.65, free_thresh=0.196)
    expected = np.where(VALUES < 0, 205, np.where(VALUES <= 20, 254,
                                                  np.where(VALUES >= 65, 0, 205)))
    assert_array_equal(px[0], expected)


def test_raw_save_rule() -> None:
    px = grid_to_pixels(VALUES[None, :], 'raw')
    assert_array_equal(px[0], np.where(VALUES < 0, 255, VALUES.astype(int)))


def test_rows_flip_bottom_row_is_the_image_last_row() -> None:
    values = np.array([[100, 0], [-1, 0]], dtype=np.int8)  # row 0 = bottom
    px = grid_to_pixels(values)
    assert_array_equal(px, [[205, 254], [0, 254]])
    assert_array_equal(pixels_to_grid(px), values)


@pytest.mark.parametrize('negate', [False, True])
def test_trinary_load_rule_for_every_pixel(negate: bool) -> None:
    pixels = np.arange(256)[None, :]
    grid = pixels_to_grid(pixels, 255, 'trinary', negate, occupied_thresh=0.65,
                          free_thresh=0.25)
    shade = pixels[0] / 255.0
    occ = shade if negate else 1.0 - shade
    expected = np.where(occ > 0.65, 100, np.where(occ < 0.25, 0, -1))
    assert_array_equal(grid[0], expected)
    # nav2's defaults read map_saver's grey 205 (occ 0.196) as free: the reason for 0.196
    if not negate:
        assert grid[0, 205] == 0


def test_scale_and_raw_load_rules() -> None:
    pixels = np.arange(256)[None, :]
    scale = pixels_to_grid(pixels, 255, 'scale', False, 0.65, 0.25)[0]
    occ = 1.0 - np.arange(256) / 255.0
    mid = np.rint((occ - 0.25) / 0.4 * 100.0)
    assert_array_equal(scale, np.where(occ > 0.65, 100, np.where(occ < 0.25, 0, mid)))
    raw = pixels_to_grid(pixels, 255, 'raw')[0]
    assert_array_equal(raw, np.where(np.arange(256) <= 100, np.arange(256), -1))


def test_pgm_header_is_p5_with_size_and_maxval(tmp_path: Path) -> None:
    grid = GridMap(np.zeros((3, 4), dtype=np.int8), 0.05, np.zeros(3))
    _, pgm = save_map(tmp_path / 'm', grid)
    data = pgm.read_bytes()
    lines = data.split(b'\n', 4)
    assert lines[0] == b'P5'
    assert lines[1].startswith(b'# ')
    assert lines[2:4] == [b'4 3', b'255']
    assert lines[4] == bytes([254]) * 12


def test_save_then_load_round_trips_trinary(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    grid = _grid(rng)
    yaml_path, pgm = save_map(tmp_path / 'room.yaml', grid)
    assert yaml_path == tmp_path / 'room.yaml' and pgm == tmp_path / 'room.pgm'
    doc = yaml.safe_load(yaml_path.read_text())
    assert doc == {'image': 'room.pgm', 'mode': 'trinary', 'resolution': 0.05,
                   'origin': [-1.234567, 2.5, 0.0], 'negate': 0, 'occupied_thresh': 0.65,
                   'free_thresh': 0.196}
    back = load_map(yaml_path)
    v = grid.values
    assert_array_equal(back.values, np.where(v < 0, -1, np.where(v <= 20, 0,
                                                                 np.where(v >= 65, 100, -1))))
    assert back.resolution == 0.05
    assert_array_equal(back.origin, grid.origin)
    # exactly what it was once trinary: a second round trip changes nothing
    save_map(tmp_path / 'again', back)
    assert_array_equal(load_map(tmp_path / 'again.yaml').values, back.values)


def test_an_independent_reader_sees_the_same_image(tmp_path: Path) -> None:
    """Pillow (the figures' dependency) reads the saved PGM: the same pixels, rows flipped."""
    from PIL import Image

    grid = _grid(np.random.default_rng(8))
    _, pgm = save_map(tmp_path / 'm', grid)
    with Image.open(pgm) as image:
        assert image.format == 'PPM' and image.mode == 'L'
        assert image.size == (grid.width, grid.height)
        assert_array_equal(np.asarray(image), grid_to_pixels(grid.values))
        assert_array_equal(np.asarray(image)[-1], grid_to_pixels(grid.values[:1])[0])


def test_raw_round_trip_is_exact(tmp_path: Path) -> None:
    grid = _grid(np.random.default_rng(2))
    save_map(tmp_path / 'raw', grid, mode='raw')
    assert_array_equal(load_map(tmp_path / 'raw.yaml').values, grid.values)


def test_pgm_reader_takes_comments_plain_and_16_bit(tmp_path: Path) -> None:
    (tmp_path / 'a.pgm').write_bytes(b'P5 # c\n#x\n2 # w\n1\n255\n' + bytes([7, 9]))
    px, maxval = read_pgm(tmp_path / 'a.pgm')
    assert maxval == 255 and px.tolist() == [[7, 9]]
    (tmp_path / 'b.pgm').write_bytes(b'P2\n2 2\n15\n0 1\n2 15\n')
    px, maxval = read_pgm(tmp_path / 'b.pgm')
    assert maxval == 15 and px.tolist() == [[0, 1], [2, 15]]
    (tmp_path / 'c.pgm').write_bytes(b'P5\n1 1\n1000\n' + (1000).to_bytes(2, 'big'))
    assert read_pgm(tmp_path / 'c.pgm')[0].tolist() == [[1000]]


@pytest.mark.parametrize('data, match', [
    (b'P6\n1 1\n255\n\x00\x00\x00', 'not a PGM'),
    (b'P5\n2 2\n255\n\x00', '2 x 2 pixels expected'),
    (b'P5\n2', 'truncated'),
    (b'P5\n0 2\n255\n', 'bad PGM size'),
    (b'P2\n1 1\n5\n9\n', 'above maxval'),
])
def test_bad_pgm_is_refused_with_its_reason(tmp_path: Path, data: bytes, match: str) -> None:
    (tmp_path / 'bad.pgm').write_bytes(data)
    with pytest.raises(MapFileError, match=match):
        read_pgm(tmp_path / 'bad.pgm')


def _yaml(tmp_path: Path, **doc: object) -> Path:
    write_pgm(tmp_path / 'm.pgm', np.full((2, 2), 254, dtype=np.uint8))
    base = {'image': 'm.pgm', 'resolution': 0.1, 'origin': [0.0, 0.0, 0.0], 'negate': 0,
            'occupied_thresh': 0.65, 'free_thresh': 0.25}
    base.update(doc)
    path = tmp_path / 'm.yaml'
    path.write_text(yaml.safe_dump({k: v for k, v in base.items() if v is not None}))
    return path


@pytest.mark.parametrize('doc, match', [
    ({'image': None}, "no 'image' key"),
    ({'resolution': -1.0}, 'resolution must be positive'),
    ({'origin': [0.0, 0.0]}, 'origin must have 3 elements'),
    ({'negate': 2}, 'negate must be 0 or 1'),
    ({'mode': 'ternary'}, 'mode must be one of'),
    ({'free_thresh': 0.7}, 'free_thresh < occupied_thresh'),
    ({'image': 'missing.pgm'}, 'cannot be read'),
    ({'free_thresh': 'low'}, 'free_thresh must be a finite number'),
])
def test_bad_yaml_names_the_key(tmp_path: Path, doc: dict[str, object], match: str) -> None:
    with pytest.raises(MapFileError, match=match):
        load_map(_yaml(tmp_path, **doc))


def test_defaults_of_the_format_mode_absent_negate_bool(tmp_path: Path) -> None:
    grid = load_map(_yaml(tmp_path, negate=True))
    assert_array_equal(grid.values, np.full((2, 2), 100))  # white, negated: occupied
    assert load_map(_yaml(tmp_path)).values.tolist() == [[0, 0], [0, 0]]


def test_absolute_image_path(tmp_path: Path) -> None:
    path = _yaml(tmp_path, image=str(tmp_path / 'm.pgm'))
    (tmp_path / 'sub').mkdir()
    moved = tmp_path / 'sub' / 'm.yaml'
    path.rename(moved)
    assert load_map(moved).width == 2


def test_failed_save_keeps_the_earlier_map(tmp_path: Path) -> None:
    grid = _grid(np.random.default_rng(1))
    save_map(tmp_path / 'm', grid)
    before = (tmp_path / 'm.yaml').read_bytes(), (tmp_path / 'm.pgm').read_bytes()
    bad = GridMap(grid.values, 0.05, np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(MapFileError, match='origin'):
        save_map(tmp_path / 'm', bad)
    with pytest.raises(MapFileError, match='does not exist'):
        save_map(tmp_path / 'nowhere' / 'm', grid)
    assert ((tmp_path / 'm.yaml').read_bytes(), (tmp_path / 'm.pgm').read_bytes()) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ['m.pgm', 'm.yaml']
