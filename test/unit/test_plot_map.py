"""Occupancy grids in bags: read back with rosbags, drawn by plot_bag with the room over them."""

from __future__ import annotations

import math
from pathlib import Path

from matplotlib.colors import to_rgb
import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
from PIL import Image
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from planar_robot.lab import bagdata, drawing, map_figures, plot_bag
from planar_robot.se2 import yaw_to_quaternion

STORE = get_typestore(Stores.ROS2_JAZZY)
TYPES = STORE.types
T0_NS = 1_700_000_000 * 10**9
ROOM_YAML = """name: test_room
frame: odom
walls:
  - [[0.0, 0.0], [4.0, 0.0]]
  - [[4.0, 0.0], [4.0, 3.0]]
  - [[4.0, 3.0], [0.0, 3.0]]
  - [[0.0, 3.0], [0.0, 0.0]]
"""


def _pixels(path: Path) -> np.ndarray:
    with Image.open(path) as im:
        assert im.format == 'PNG'
        return np.asarray(im.convert('RGB'))


def _has_color(pixels: np.ndarray, color: str, tol: int = 3) -> bool:
    rgb = np.round(np.array(to_rgb(color)) * 255).astype(int)
    return bool(np.any(np.all(np.abs(pixels.astype(int) - rgb) <= tol, axis=-1)))


def _grid_msg(values: np.ndarray, resolution: float, origin: tuple[float, float], ns: int,
              frame: str = 'odom', yaw: float = 0.0) -> object:
    t = TYPES
    stamp = t['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9)
    q = yaw_to_quaternion(yaw)
    pose = t['geometry_msgs/msg/Pose'](
        position=t['geometry_msgs/msg/Point'](x=origin[0], y=origin[1], z=0.0),
        orientation=t['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=float(q[2]),
                                                      w=float(q[3])))
    height, width = values.shape
    info = t['nav_msgs/msg/MapMetaData'](map_load_time=stamp, resolution=resolution,
                                         width=width, height=height, origin=pose)
    return t['nav_msgs/msg/OccupancyGrid'](
        header=t['std_msgs/msg/Header'](stamp=stamp, frame_id=frame), info=info,
        data=values.ravel().astype(np.int8))


def growing_maps() -> list[tuple[np.ndarray, float, tuple[float, float]]]:
    """Three maps of a 4 m x 3 m room as a robot sees more of it: (values, res, origin)."""
    maps = []
    for k, (width, height) in enumerate([(40, 30), (60, 40), (80, 60)]):
        values = np.full((height, width), -1, dtype=np.int8)
        values[:height // 2, : width // 2] = 0             # free space seen
        values[0, : width // 2] = 100                      # the wall y = 0 (one row)
        values[3, 3 + k] = 55
        maps.append((values, 0.05, (0.0, 0.0)))
    return maps


def write_map_bag(path: Path, frame: str = 'odom') -> Path:
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        grid = writer.add_connection('/map', 'nav_msgs/msg/OccupancyGrid', typestore=STORE)
        meta = writer.add_connection('/map_metadata', 'nav_msgs/msg/MapMetaData',
                                     typestore=STORE)
        for k, (values, res, origin) in enumerate(growing_maps()):
            ns = T0_NS + k * 10**9
            msg = _grid_msg(values, res, origin, ns, frame)
            writer.write(grid, ns, STORE.serialize_cdr(msg, 'nav_msgs/msg/OccupancyGrid'))
            writer.write(meta, ns, STORE.serialize_cdr(msg.info, 'nav_msgs/msg/MapMetaData'))
    return path


def test_bagdata_reads_every_map_back(tmp_path: Path) -> None:
    data = bagdata.load(write_map_bag(tmp_path / 'bag'))
    assert data.counts == {'/map': 3, '/map_metadata': 3}
    assert len(data.maps) == 3
    for k, (got, (values, res, origin)) in enumerate(zip(data.maps, growing_maps())):
        assert got.stamp_ns == T0_NS + k * 10**9 and got.frame_id == 'odom'
        assert got.values.dtype == np.int8
        assert_array_equal(got.values, values)            # row-major, (height, width)
        assert got.resolution == pytest.approx(res, rel=1e-7)    # float32 on the wire
        assert_array_equal(got.origin, origin)
        assert got.yaw == 0.0


def test_a_rotated_origin_is_read_as_its_yaw(tmp_path: Path) -> None:
    values = np.zeros((3, 5), dtype=np.int8)
    path = tmp_path / 'turned'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/local_map', 'nav_msgs/msg/OccupancyGrid', typestore=STORE)
        msg = _grid_msg(values, 0.1, (2.0, -1.0), T0_NS, 'map', yaw=0.3)
        writer.write(conn, T0_NS, STORE.serialize_cdr(msg, 'nav_msgs/msg/OccupancyGrid'))
    (got,) = bagdata.load(path).maps      # the only OccupancyGrid topic, whatever its name
    assert got.yaw == pytest.approx(0.3, abs=1e-12) and got.frame_id == 'map'
    assert_array_equal(got.origin, [2.0, -1.0])


def test_plot_bag_draws_the_map_with_the_room_over_it(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_map_bag(tmp_path / 'bag')
    room = tmp_path / 'room.yaml'
    room.write_text(ROOM_YAML)
    out = tmp_path / 'figs'
    assert plot_bag.main([str(bag), '-o', str(out), '--room', str(room)]) == 0
    printed = capsys.readouterr().out
    assert f'{out / "map.png"} (room: {room})' in printed
    assert str(out / 'map_growth.gif') in printed
    assert 'scan_laser   skipped: no LaserScan' in printed
    px = _pixels(out / 'map.png')
    for color in (drawing.ROOM_COLOR, map_figures.MAP_UNKNOWN_COLOR, 'black', 'white'):
        assert _has_color(px, color), color
    with Image.open(out / 'map_growth.gif') as im:
        assert im.format == 'GIF' and im.n_frames == 3
        first = np.asarray(im.convert('RGB'))
        im.seek(2)
        last = np.asarray(im.convert('RGB'))
    assert np.any(first != last)
    # --room none: the same map without the walls
    assert plot_bag.main([str(bag), '-o', str(tmp_path / 'bare'), '--room', 'none']) == 0
    bare = _pixels(tmp_path / 'bare' / 'map.png')
    assert not _has_color(bare, drawing.ROOM_COLOR)
    assert _has_color(bare, map_figures.MAP_UNKNOWN_COLOR)


@pytest.mark.parametrize(('frame', 'drawn'), [('odom', True), ('map', False)])
def test_the_default_room_is_the_installed_one_in_its_frame_only(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], frame: str, drawn: bool) -> None:
    installed = plot_bag.installed_room()
    assert installed is not None, 'the package is not installed: run make setup'
    bag = write_map_bag(tmp_path / 'bag', frame)
    assert plot_bag.main([str(bag), '-o', str(tmp_path / 'figs')]) == 0
    printed = capsys.readouterr().out
    assert (f'(room: {installed})' in printed) is drawn
    assert _has_color(_pixels(tmp_path / 'figs' / 'map.png'), drawing.ROOM_COLOR) is drawn


def test_a_bag_without_maps_skips_them(tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / 'empty'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/chatter', 'std_msgs/msg/String', typestore=STORE)
        writer.write(conn, T0_NS, STORE.serialize_cdr(TYPES['std_msgs/msg/String'](data='x'),
                                                      'std_msgs/msg/String'))
    assert plot_bag.main([str(path), '-o', str(tmp_path / 'figs')]) == 1
    printed = capsys.readouterr().out
    assert 'map          skipped: no OccupancyGrid in the bag' in printed


def test_a_bad_room_file_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_map_bag(tmp_path / 'bag')
    assert plot_bag.main([str(bag), '-o', str(tmp_path / 'f'), '--room',
                          str(tmp_path / 'nope.yaml')]) == 1
    assert 'nope.yaml: cannot be read' in capsys.readouterr().err


def test_map_colours_and_corners() -> None:
    rgb = map_figures.map_rgb(np.array([[-1, 0, 50, 100]], dtype=np.int8))
    assert_allclose(rgb[0], [to_rgb(map_figures.MAP_UNKNOWN_COLOR), [1.0] * 3, [0.5] * 3,
                             [0.0] * 3], atol=1e-12)
    grid = map_figures.MapImage(np.zeros((2, 4), dtype=np.int8), 0.5, np.array([1.0, -1.0]),
                            math.pi / 2)
    # 2 m along the grid's x (now world +y), 1 m along its y (now world -x)
    assert_allclose(grid.corners(), [[1.0, -1.0], [1.0, 1.0], [0.0, 1.0], [0.0, -1.0]],
                    atol=1e-12)


def test_a_rotated_map_is_drawn_turned(tmp_path: Path) -> None:
    values = np.full((20, 40), 0, dtype=np.int8)
    values[:, :5] = 100
    straight = map_figures.render_map(map_figures.MapImage(values, 0.1, np.zeros(2)),
                                  tmp_path / 'a.png')
    turned = map_figures.render_map(map_figures.MapImage(values, 0.1, np.zeros(2), math.pi / 2),
                                tmp_path / 'b.png')
    a, b = _pixels(straight), _pixels(turned)
    assert a.shape == b.shape and np.any(a != b)
    with pytest.raises(ValueError, match='resolution'):
        map_figures.render_map(map_figures.MapImage(values, 0.0, np.zeros(2)), tmp_path / 'c.png')
