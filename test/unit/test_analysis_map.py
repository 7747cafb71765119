"""The survey's map analysis on a synthetic bag (rosbags): the final map scored vs the room."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numpy.testing import assert_array_equal
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from planar_robot import kinematics
from planar_robot.lab import bagdata, map_analysis
from planar_robot.lab.errors import DemoError
from planar_robot.lab.map_score import score_map
from planar_robot.occupancy import MapConfig, OccupancyMap, scan_rays
from planar_robot.room import Room, box_segments, cast_rays
from planar_robot.scan import beam_angles
from planar_robot.se2 import pose_to_matrix, yaw_to_quaternion

STORE = get_typestore(Stores.ROS2_JAZZY)
TYPES = STORE.types
T0_NS = 1_700_000_000 * 10**9
MOUNT = (0.2, 0.0, math.pi)
SEPARATION = 0.4
V_LEFT, V_RIGHT = kinematics.body_to_wheels(0.8, 0.4, SEPARATION)
START = (-1.0, -0.5, 0.3)
BEAMS = 181
ANGLE_MIN, INC = -math.pi / 2, math.pi / (BEAMS - 1)
TIME_INCREMENT = 5e-4
RANGE_MIN, RANGE_MAX = 0.02, 6.0
# a 7 m x 5 m room turned 0.4 rad (walls oblique to the grid) with a crate in it
ROOM = Room(segments=np.concatenate([box_segments([0.3, 0.2], [7.0, 5.0], 0.4),
                                     box_segments([1.8, 0.9], [0.6, 0.8], -0.2)]))


def _stamp(ns: int) -> object:
    return TYPES['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9)


def _header(frame: str, ns: int) -> object:
    return TYPES['std_msgs/msg/Header'](stamp=_stamp(ns), frame_id=frame)


def _link(parent: str, child: str, pose: np.ndarray, ns: int) -> object:
    q = yaw_to_quaternion(pose[2])
    t = TYPES
    transform = t['geometry_msgs/msg/Transform'](
        translation=t['geometry_msgs/msg/Vector3'](x=float(pose[0]), y=float(pose[1]), z=0.0),
        rotation=t['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=float(q[2]), w=float(q[3])))
    return t['geometry_msgs/msg/TransformStamped'](header=_header(parent, ns),
                                                   child_frame_id=child, transform=transform)


def _tf(*links: object) -> object:
    return TYPES['tf2_msgs/msg/TFMessage'](transforms=list(links))


def _scan(ranges: np.ndarray, ns: int, frame: str = 'laser') -> object:
    return TYPES['sensor_msgs/msg/LaserScan'](
        header=_header(frame, ns), angle_min=ANGLE_MIN, angle_max=-ANGLE_MIN,
        angle_increment=INC, time_increment=TIME_INCREMENT, scan_time=0.1,
        range_min=RANGE_MIN, range_max=RANGE_MAX, ranges=ranges.astype(np.float32),
        intensities=np.zeros(0, np.float32))


def _grid(m: OccupancyMap, ns: int, yaw: float = 0.0) -> object:
    t = TYPES
    q = yaw_to_quaternion(yaw)
    pose = t['geometry_msgs/msg/Pose'](
        position=t['geometry_msgs/msg/Point'](x=float(m.origin[0]), y=float(m.origin[1]),
                                              z=0.0),
        orientation=t['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=float(q[2]),
                                                      w=float(q[3])))
    info = t['nav_msgs/msg/MapMetaData'](map_load_time=_stamp(ns), resolution=m.resolution,
                                         width=m.width, height=m.height, origin=pose)
    return t['nav_msgs/msg/OccupancyGrid'](header=_header('odom', ns), info=info,
                                           data=m.occupancy().ravel())


def laser2odom_at(t: np.ndarray) -> np.ndarray:
    """``(N, 3, 3)`` true laser poses at ``t`` s after the start (the closed-form arc)."""
    base = kinematics.diffdrive(START, V_LEFT, V_RIGHT, t, SEPARATION)
    return np.stack([pose_to_matrix(*b) @ pose_to_matrix(*MOUNT) for b in base])


def scan_at(k: int) -> tuple[int, np.ndarray, np.ndarray]:
    """Scan k (10 Hz, from 0.05 s): stamp, ranges cast in the room, per-beam laser2odom."""
    ns = T0_NS + 50_000_000 + k * 100_000_000
    t = (ns - T0_NS) / 1e9 + np.arange(BEAMS) * TIME_INCREMENT
    T = laser2odom_at(t)
    heading = np.arctan2(T[:, 1, 0], T[:, 0, 0]) + beam_angles(BEAMS, ANGLE_MIN, INC)
    ranges = cast_rays(ROOM.segments, T[:, :2, 2], heading)
    return ns, np.where(ranges <= RANGE_MAX, ranges, np.inf), T


@pytest.fixture
def survey_bag(tmp_path: Path) -> tuple[Path, OccupancyMap, np.ndarray]:
    """1.5 s of a robot driving an arc: /tf at 50 Hz, the mount, 14 scans, maps at 1 Hz-ish.

    The map is built by the core from scans 0..9 (float32 ranges, the true per-beam poses);
    scans 10..13 come after the last map; one scan before it is in a frame nobody publishes.
    """
    msgs: list[tuple[str, str, int, object]] = [
        ('/tf_static', 'tf2_msgs/msg/TFMessage', T0_NS,
         _tf(_link('base_link', 'laser', np.array(MOUNT), T0_NS)))]
    for k in range(76):
        ns = T0_NS + k * 20_000_000
        pose = kinematics.diffdrive(START, V_LEFT, V_RIGHT, k * 0.02, SEPARATION)
        msgs.append(('/tf', 'tf2_msgs/msg/TFMessage', ns, _tf(_link('odom', 'base_link', pose,
                                                                    ns))))
    m = OccupancyMap(MapConfig())
    truth = []
    for k in range(14):
        ns, ranges, T = scan_at(k)
        msgs.append(('/scan', 'sensor_msgs/msg/LaserScan', ns, _scan(ranges, ns)))
        if k < 10:
            r32 = ranges.astype(np.float32).astype(np.float64)
            m.integrate(*scan_rays(r32, float(np.float32(ANGLE_MIN)), float(np.float32(INC)),
                                   float(np.float32(RANGE_MIN)), float(np.float32(RANGE_MAX)),
                                   T))
            angles = beam_angles(BEAMS, float(np.float32(ANGLE_MIN)), float(np.float32(INC)))
            truth.append(ROOM.hit_points(T, angles, float(np.float32(RANGE_MIN)),
                                         float(np.float32(RANGE_MAX))))
        if k == 4:
            msgs.append(('/map', 'nav_msgs/msg/OccupancyGrid', ns + 1, _grid(m, ns)))
        if k == 9:
            msgs.append(('/map', 'nav_msgs/msg/OccupancyGrid', ns + 1, _grid(m, ns)))
    msgs.append(('/scan', 'sensor_msgs/msg/LaserScan', T0_NS + 60_000_000,
                 _scan(np.full(BEAMS, 1.0), T0_NS + 60_000_000, 'nowhere')))
    path = tmp_path / 'survey'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns: dict[str, object] = {}
        for topic, msgtype, ns, msg in sorted(msgs, key=lambda x: x[2]):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=STORE)
            writer.write(conns[topic], ns, STORE.serialize_cdr(msg, msgtype))
    return path, m, np.concatenate(truth)


def test_the_final_map_is_scored_over_the_true_hit_points_of_its_scans(
        survey_bag: tuple[Path, OccupancyMap, np.ndarray]) -> None:
    path, m, truth = survey_bag
    data = bagdata.load(path)
    assert len(data.maps) == 2 and len(data.scans) == 15
    got = map_analysis.score_final_map(data, ROOM)['map']
    assert (got['scans_scored'], got['scans_without_frames']) == (10, 1)
    assert (got['width'], got['height']) == (m.width, m.height)
    final = data.maps[-1]
    assert_array_equal(final.values, m.occupancy())
    # The same figures from the test's own inputs: the map it built, the closed-form poses.
    expected = score_map(m.occupancy(), final.resolution, m.origin, ROOM, seen_points=truth)
    for key in ('precision', 'recall_hits', 'recall', 'recall_one_cell', 'occupied',
                'occupied_on_walls', 'hit_cells', 'hit_cells_occupied', 'boundary_seen'):
        assert got[key] == getattr(expected, key), key
    assert got['precision'] == 1.0   # noise-free: every occupied cell holds a wall point
    assert got['goals_met'] is (got['recall_hits'] >= 0.95)


def test_true_hit_points_follow_the_moving_laser_beam_by_beam(
        survey_bag: tuple[Path, OccupancyMap, np.ndarray]) -> None:
    path, _, _ = survey_bag
    data = bagdata.load(path)
    ns, ranges, T = scan_at(3)
    points, used, skipped = map_analysis.true_hit_points(data, ROOM, 'odom', until_ns=ns)
    assert (used, skipped) == (4, 1)                  # scans 0..3; 'nowhere' has no frames
    seen = points[3 * BEAMS:]
    heading = np.arctan2(T[:, 1, 0], T[:, 0, 0]) + beam_angles(BEAMS, ANGLE_MIN, INC)
    ok = np.isfinite(ranges)
    expected = T[:, :2, 2] + ranges[:, None] * np.stack([np.cos(heading), np.sin(heading)], 1)
    # the arc interpolated between 50 Hz samples is the closed form; float32 angles: 1e-6 m
    assert np.all(np.isnan(seen[~ok]))
    assert np.max(np.abs(seen[ok] - expected[ok])) < 1e-5
    assert np.max(ROOM.distance(seen[ok])) < 1e-9          # on the walls


def test_no_map_or_a_rotated_one_is_refused(tmp_path: Path,
                                            survey_bag: tuple[Path, OccupancyMap, np.ndarray]
                                            ) -> None:
    path, m, _ = survey_bag
    data = bagdata.load(path)
    with pytest.raises(DemoError, match='no OccupancyGrid recorded'):
        map_analysis.score_final_map(bagdata.BagData(data.path, data.counts, data.types,
                                                 data.start_ns, data.end_ns), ROOM)
    turned = tmp_path / 'turned'
    with Writer(turned, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/map', 'nav_msgs/msg/OccupancyGrid', typestore=STORE)
        writer.write(conn, T0_NS, STORE.serialize_cdr(_grid(m, T0_NS, yaw=0.5),
                                                      'nav_msgs/msg/OccupancyGrid'))
    with pytest.raises(DemoError, match='rotated'):
        map_analysis.score_final_map(bagdata.load(turned), ROOM)
