"""scan_to_map as a process over real DDS: a known scan's map cell by cell, latched, served."""

from __future__ import annotations

import math
from pathlib import Path
import subprocess
from typing import Any

from nav_msgs.msg import MapMetaData, OccupancyGrid
from nav_msgs.srv import GetMap
import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import LaserScan
from std_srvs.srv import Trigger

from planar_robot import adapters, kinematics
from planar_robot.map_io import load_map
from planar_robot.nodes.scan_lookup import LookupParameters, ScanLookup
from planar_robot.nodes.scan_to_map import ScanToMap
from planar_robot.occupancy import MapConfig, OccupancyMap, scan_rays
from planar_robot.qos import MAP, SENSOR
from planar_robot.room import cast_rays, load_room
from planar_robot.scan import beam_angles
from planar_robot.se2 import pose_to_matrix
from planar_robot.testing.fixtures import (
    collect,
    executable,
    frame_publishers,
    now_ns,
    tf_of,
    wait_for,
)
from planar_robot.testing.messages import occupancy_grid_arrays

ROOT = Path(__file__).resolve().parents[2]
STARTUP = 15.0
"""Seconds allowed for processes to start and discover each other (discovery: up to 2.5 s)."""
LAB_ROBOT = (5.0, -7.0, -math.pi / 4)
LAB_MOUNT = (0.2, 0.0, math.pi)
BEAMS = 361
SEPARATION = 0.4
"""m: wheel separation of the moving robot's arc."""
RATE = ['-p', 'publish_rate:=20.0']
"""Maps every 50 ms: the test need not wait a second for each."""


def f32(value: float) -> float:
    """``value`` as the float32 field of a message carries it."""
    return float(np.float32(value))


def value_of(p: float) -> int:
    """The OccupancyGrid value of probability ``p`` (``floor(100 p + 0.5)``)."""
    return math.floor(100.0 * p + 0.5)


def sigmoid(logodds: float) -> float:
    return 1.0 / (1.0 + math.exp(-logodds))


def link(pose: Any, parent: str, child: str, stamp_ns: int) -> Any:
    """A TFMessage with one planar link: ``child`` at ``pose`` in ``parent``."""
    return tf_of(adapters.pose_to_transform(np.asarray(pose, dtype=float), parent, child,
                                            stamp_ns))


def send(pub: Any, messages: list[Any], spin: Any, times: int = 5) -> None:
    """Publish ``messages`` ``times`` times, 0.1 s apart.

    The same samples again change nothing; a reader that had not matched the writer yet
    misses only the first copies.
    """
    for _ in range(times):
        for msg in messages:
            pub.publish(msg)
        spin(0.1)


def scan_msg(stamp_ns: int, ranges: np.ndarray, time_increment: float = 0.0) -> LaserScan:
    inc = math.pi / (ranges.size - 1)
    return adapters.laser_scan(ranges, 'laser', stamp_ns, -math.pi / 2, inc, 0.02, 30.0, 0.1,
                               time_increment)


def start_map(spawn: Any, node: Any, spin: Any, *args: str) -> tuple[Any, Any, Any, Any]:
    """scan_to_map and the test's publishers of scans and frames, matched both ways.

    A probe scan (NaN time_increment: refused at once) is sent until the node says so: the
    node's reader has matched the scan writer, so each scan sent after it arrives once (best
    effort, on loopback) and is integrated once.
    """
    proc = spawn('scan_to_map', '--ros-args', *RATE, *args)
    scan_pub = node.create_publisher(LaserScan, 'scan', SENSOR)
    frames_pub, static_pub = frame_publishers(node)
    wait_for(lambda: all(p.get_subscription_count() > 0
                         for p in (scan_pub, frames_pub, static_pub)), STARTUP, spin=spin)
    probe = scan_msg(now_ns(node), np.full(BEAMS, 1.0), math.nan)
    said = 'bad scan: time_increment must be finite'

    def refused() -> bool:
        scan_pub.publish(probe)
        spin(0.2)
        return said in proc.output

    wait_for(refused, STARTUP, spin=spin)
    return proc, scan_pub, frames_pub, static_pub


def grid_values(msg: OccupancyGrid) -> np.ndarray:
    values, _, _ = occupancy_grid_arrays(msg)
    return values


def map_with_stamp(maps: list[OccupancyGrid], stamp_ns: int, spin: Any) -> OccupancyGrid:
    return wait_for(lambda: next((m for m in reversed(maps)
                                  if adapters.stamp_to_ns(m.header.stamp) == stamp_ns), None),
                    STARTUP, spin=spin)


def call_get_map(node: Any, spin: Any, name: str = '/scan_to_map/map') -> OccupancyGrid:
    client = node.create_client(GetMap, name)
    wait_for(client.service_is_ready, STARTUP, spin=spin)
    future = client.call_async(GetMap.Request())
    wait_for(future.done, STARTUP, spin=spin)
    return future.result().map


def expected_map(config: MapConfig, msg: LaserScan, received: np.ndarray,
                 laser2odom: np.ndarray) -> OccupancyMap:
    """The pure core fed what the node got: the message's float32 fields, the true poses."""
    m = OccupancyMap(config)
    m.integrate(*scan_rays(received, f32(msg.angle_min), f32(msg.angle_increment),
                           f32(msg.range_min), f32(msg.range_max), laser2odom))
    return m


def cell_value(values: np.ndarray, origin: np.ndarray, res: float, point: np.ndarray) -> int:
    """The map's value at the cell holding ``point`` (m); -1 (unknown) outside the grid."""
    i, j = (int(v) for v in np.floor((point - origin) / res))
    inside = 0 <= i < values.shape[1] and 0 <= j < values.shape[0]
    return int(values[j, i]) if inside else -1


CASES = {
    'growing': ([], MapConfig()),
    # x -4..7 m, y -9..1 m: the laser and beam 180's wall, not the beams ending at x < -4
    # or y < -9 (cropped)
    'fixed': (['-p', 'size:=[11.0, 10.0]', '-p', 'origin:=[-4.0, -9.0]'],
              MapConfig(size=(11.0, 10.0), origin=(-4.0, -9.0))),
    'moving': ([], MapConfig()),
}


@pytest.mark.parametrize('case', list(CASES))
def test_1_a_known_scan_gives_the_cores_map_cell_by_cell(spawn: Any, node: Any, spin: Any,
                                                         case: str) -> None:
    args, config = CASES[case]
    maps = collect(node, OccupancyGrid, 'map', MAP)
    metadata = collect(node, MapMetaData, 'map_metadata', MAP)
    proc, scan_pub, frames_pub, static_pub = start_map(spawn, node, spin, *args)
    room = load_room(ROOT / 'data' / 'room.yaml')
    t0 = now_ns(node)
    static_pub.publish(link(LAB_MOUNT, 'base_link', 'laser', t0))
    moving = case == 'moving'
    # still at the lab pose, or driving an arc at 1 m/s, 0.5 rad/s: samples every 0.1 s
    v_left, v_right = kinematics.body_to_wheels(1.0, 0.5, SEPARATION) if moving else (0.0, 0.0)
    send(frames_pub, [link(kinematics.diffdrive(LAB_ROBOT, v_left, v_right, 0.1 * k, SEPARATION),
                           'odom', 'base_link', t0 + k * 100_000_000) for k in range(11)], spin)
    time_increment = 1e-3 if moving else 0.0   # 361 beams over 0.36 s: the laser moves 0.36 m
    stamp = t0 + 250_000_000
    beam_t = 0.25 + np.arange(BEAMS) * time_increment
    base2odom = kinematics.diffdrive(LAB_ROBOT, v_left, v_right, beam_t, SEPARATION)
    laser2odom = np.stack([pose_to_matrix(*pose) @ pose_to_matrix(*LAB_MOUNT)
                           for pose in base2odom])
    angles = beam_angles(BEAMS, -math.pi / 2, math.pi / (BEAMS - 1))
    heading = np.arctan2(laser2odom[:, 1, 0], laser2odom[:, 0, 0]) + angles
    ranges = cast_rays(room.segments, laser2odom[:, :2, 2], heading)   # the room, exactly
    msg = scan_msg(stamp, ranges, time_increment)
    scan_pub.publish(msg)
    got = map_with_stamp(maps, stamp, spin)

    # The pure core fed the same scan (as received: float32) through the true poses.
    received = np.asarray(msg.ranges, dtype=np.float64)
    core = expected_map(config, msg, received, laser2odom if moving else laser2odom[0])
    values, res, origin = occupancy_grid_arrays(got)
    assert got.header.frame_id == 'odom'
    assert (got.info.width, got.info.height) == (core.width, core.height)
    assert res == f32(0.05)   # MapMetaData.resolution is a float32
    res = config.resolution
    assert_allclose(origin, core.origin, rtol=0, atol=1e-12)
    assert_array_equal(values, core.occupancy())
    if case == 'fixed':
        assert (core.width, core.height) == (220, 200)
        assert_allclose(origin, [-4.0, -9.0], rtol=0, atol=0)
    # And independently of the core, from the room: beam 180 hits the back wall 9.75 m away.
    hit = laser2odom[180, :2, 2] + ranges[180] * np.array([np.cos(heading[180]),
                                                            np.sin(heading[180])])
    assert room.distance(hit[None])[0] < 1e-9
    true_hits = laser2odom[:, :2, 2] + ranges[:, None] * np.stack([np.cos(heading),
                                                                   np.sin(heading)], axis=1)
    cells = np.floor((true_hits - origin) / res).astype(int)
    k = int(np.sum(np.all(cells == cells[180], axis=1)))
    # the wall cell: k beams end in it and, in this scan, nothing else touches it
    assert cell_value(values, origin, res, hit) == value_of(sigmoid(min(k * 0.85, 3.5)))
    # halfway to the wall: crossed by beams, none ending there: misses only
    free = 0.5 * (laser2odom[180, :2, 2] + hit)
    misses_only = {value_of(sigmoid(max(-0.4 * k, -2.0))) for k in range(1, BEAMS + 1)}
    assert cell_value(values, origin, res, free) in misses_only
    # behind the wall: no beam gets there
    behind = hit + 0.3 * (hit - laser2odom[180, :2, 2]) / ranges[180]
    assert cell_value(values, origin, res, behind) == -1
    if not moving:  # every beam starts in the laser's cell: 361 misses, clamped at -2
        assert cell_value(values, origin, res, laser2odom[0, :2, 2]) == value_of(sigmoid(-2.0))

    # The service returns the same map, and a late subscriber gets it (latched).
    served = call_get_map(node, spin)
    assert served.header == got.header and served.info == got.info
    assert_array_equal(grid_values(served), values)
    late = collect(node, OccupancyGrid, 'map', MAP)
    wait_for(lambda: late, STARTUP, spin=spin)
    assert late[-1].header == got.header
    assert_array_equal(grid_values(late[-1]), values)
    meta = wait_for(lambda: [m for m in metadata if m == got.info], STARTUP, spin=spin)
    assert adapters.stamp_to_ns(meta[0].map_load_time) == stamp
    assert proc.exited() is None


def test_2_a_scan_waiting_for_frames_is_integrated_once_they_arrive(spawn: Any, node: Any,
                                                                    spin: Any) -> None:
    maps = collect(node, OccupancyGrid, 'map', MAP)
    _, scan_pub, frames_pub, static_pub = start_map(spawn, node, spin,
                                                    '-p', 'wait_timeout:=20.0',
                                                    '-p', 'global_frame:=map',
                                                    '-p', 'sensor_frame:=lidar')
    t0 = now_ns(node)
    # Frame names from parameters: map -> base_link -> lidar (the scans still say 'laser').
    static_pub.publish(link(LAB_MOUNT, 'base_link', 'lidar', t0))
    send(frames_pub, [link([0.1 * k, 0.0, 0.0], 'map', 'base_link', t0 + k * 100_000_000)
                      for k in range(2)], spin)  # odometry up to t0 + 0.1 s only
    ranges = np.full(BEAMS, 2.0)
    msg = scan_msg(t0 + 300_000_000, ranges)
    scan_pub.publish(msg)
    with pytest.raises(TimeoutError):  # nothing integrated while the chain stops at t0 + 0.1
        wait_for(lambda: maps, 1.0, spin=spin)
    empty = call_get_map(node, spin)
    assert (empty.info.width, empty.info.height, len(empty.data)) == (0, 0, 0)
    assert empty.header.frame_id == 'map'
    frames_pub.publish(link([0.5, 0.0, 0.0], 'map', 'base_link', t0 + 500_000_000))
    got = map_with_stamp(maps, t0 + 300_000_000, spin)   # from the queue: no scan sent since
    assert got.header.frame_id == 'map'
    laser2map = pose_to_matrix(0.3, 0.0, 0.0) @ pose_to_matrix(*LAB_MOUNT)  # x at t0 + 0.3 s
    core = expected_map(MapConfig(), msg, np.asarray(msg.ranges, dtype=np.float64), laser2map)
    values, _, origin = occupancy_grid_arrays(got)
    assert_allclose(origin, core.origin, rtol=0, atol=1e-12)
    assert_array_equal(values, core.occupancy())
    # the laser (at x = 0.5 m, looking back along -x) saw the circle of 2 m around it: the
    # cell of beam 200's end holds the ends of k beams (1.75 cm apart), k hits
    a = beam_angles(BEAMS, -math.pi / 2, math.pi / (BEAMS - 1))
    ends = np.stack([0.5 - 2.0 * np.cos(a), -2.0 * np.sin(a)], axis=1)
    assert_allclose(ends[200], (laser2map @ [2.0 * math.cos(a[200]), 2.0 * math.sin(a[200]),
                                             1.0])[:2], rtol=0, atol=1e-12)
    cells = np.floor((ends - origin) / 0.05).astype(int)
    k = int(np.sum(np.all(cells == cells[200], axis=1)))
    end = ends[200]
    assert cell_value(values, origin, 0.05, end) == value_of(sigmoid(min(k * 0.85, 3.5)))
    assert cell_value(values, origin, 0.05, np.array([0.5, 0.0]) + 1.1 * (end - [0.5, 0.0])
                      ) == -1
    assert all(adapters.stamp_to_ns(m.header.stamp) == t0 + 300_000_000 for m in maps)


BAD = [
    (['-p', 'resolution:=0.0'], "parameter 'resolution'"),
    (['-p', 'miss:=0.0'], "parameter 'miss': must be negative"),
    (['-p', 'hit:=-0.5'], "parameter 'hit'"),
    (['-p', 'min_logodds:=0.5'], "parameter 'min_logodds'"),
    (['-p', 'max_logodds:=0.0'], "parameter 'max_logodds': must be positive"),
    (['-p', 'size:=[10.0]'], "parameter 'size'"),
    (['-p', 'size:=[10.0, -1.0]'], "parameter 'size': must be positive"),
    (['-p', 'origin:=[1.0, .nan]'], "parameter 'origin'"),
    (['-p', 'publish_rate:=0.0'], "parameter 'publish_rate': must be positive"),
    (['-p', "global_frame:=''"], "parameter 'global_frame'"),
    (['-p', 'free_no_return:=3'], "parameter 'free_no_return'"),
    (['-p', 'size:=[2000.0, 2000.0]'], "parameter 'size'"),   # 1.6e9 cells > max_cells
]


def test_3_bad_parameters_exit_2_naming_them(ros_env: dict[str, str]) -> None:
    procs = [(args, named, subprocess.Popen(
        [executable('scan_to_map'), '--ros-args', *args], env=ros_env, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True)) for args, named in BAD]
    failures = []
    for args, named, proc in procs:
        try:
            output, _ = proc.communicate(timeout=STARTUP)
        except subprocess.TimeoutExpired:
            proc.kill()
            output, _ = proc.communicate()
        if (proc.returncode != 2 or 'error:' not in output or named not in output
                or 'Traceback' in output):
            failures.append(f'{" ".join(args)}: exit {proc.returncode}\n{output}')
    assert not failures, '\n'.join(failures)


def test_4_clear_forgets_the_dynamic_links_and_the_queue_not_the_mount(node: Any) -> None:
    """What a clock-jump callback calls: ScanLookup.clear() on a real node (no DDS traffic)."""
    handled: list[int] = []
    lookup = ScanLookup(node, LookupParameters('odom', '', 30.0, 5, 10.0),
                        lambda msg, frames: handled.append(frames.stamp_ns))
    t0 = now_ns(node)
    lookup.graph.set_transform('base_link', 'laser', t0, LAB_MOUNT, static=True)
    for k in range(3):
        lookup.graph.set_transform('odom', 'base_link', t0 + k * 10**8, LAB_ROBOT)
    lookup.add(scan_msg(t0 + 10**8, np.full(BEAMS, 2.0)))       # covered: handled at once
    lookup.add(scan_msg(t0 + 5 * 10**8, np.full(BEAMS, 2.0)))   # past the samples: waits
    assert handled == [t0 + 10**8] and lookup.pending == 1
    lookup.clear()
    assert lookup.pending == 0 and lookup.dropped == 0
    assert lookup.graph.parent_of('laser') == 'base_link'      # the mount stays
    assert lookup.graph.parent_of('base_link') is None          # odometry is gone
    lookup.graph.set_transform('odom', 'base_link', t0 + 6 * 10**8, LAB_ROBOT)
    lookup.add(scan_msg(t0 + 6 * 10**8, np.full(BEAMS, 2.0)))
    assert handled == [t0 + 10**8, t0 + 6 * 10**8]


def call_save_map(node: Any, spin: Any) -> Any:
    client = node.create_client(Trigger, '/scan_to_map/save_map')
    wait_for(client.service_is_ready, STARTUP, spin=spin)
    future = client.call_async(Trigger.Request())
    wait_for(future.done, STARTUP, spin=spin)
    return future.result()


def trinary(values: np.ndarray) -> np.ndarray:
    """What a saved map reloads as, by map_io's rules at the defaults (0.65, 0.196)."""
    return np.where(values < 0, -1, np.where(values <= 20, 0, np.where(values >= 65, 100, -1)))


def lab_scan(node: Any, static_pub: Any, frames_pub: Any, spin: Any) -> LaserScan:
    """The lab's scan from the lab pose, its frames sent; the message to publish."""
    room = load_room(ROOT / 'data' / 'room.yaml')
    t0 = now_ns(node)
    static_pub.publish(link(LAB_MOUNT, 'base_link', 'laser', t0))
    send(frames_pub, [link(LAB_ROBOT, 'odom', 'base_link', t0 + k * 100_000_000)
                      for k in range(3)], spin, times=2)
    laser2odom = pose_to_matrix(*LAB_ROBOT) @ pose_to_matrix(*LAB_MOUNT)
    ranges = room.cast(laser2odom, beam_angles(BEAMS, -math.pi / 2, math.pi / (BEAMS - 1)))
    return scan_msg(t0 + 100_000_000, ranges)


def test_5_save_map_writes_what_get_map_serves_in_map_server_format(
        spawn: Any, node: Any, spin: Any, tmp_path: Path) -> None:
    maps = collect(node, OccupancyGrid, 'map', MAP)
    target = tmp_path / 'maps' / 'lab'
    proc, scan_pub, frames_pub, static_pub = start_map(spawn, node, spin, '-p',
                                                       f'save_path:={target}')
    # before any scan, and into a folder that does not exist: refused, said, nothing written
    empty = call_save_map(node, spin)
    assert not empty.success and 'the map is empty' in empty.message
    msg = lab_scan(node, static_pub, frames_pub, spin)
    scan_pub.publish(msg)
    map_with_stamp(maps, adapters.stamp_to_ns(msg.header.stamp), spin)
    missing = call_save_map(node, spin)
    assert not missing.success and 'does not exist' in missing.message
    assert not (tmp_path / 'maps').exists()
    target.parent.mkdir()
    done = call_save_map(node, spin)
    assert done.success, done.message
    assert f'saved {target}.yaml and lab.pgm' in done.message
    served = call_get_map(node, spin)
    values, res, origin = occupancy_grid_arrays(served)
    saved = load_map(f'{target}.yaml')
    assert_array_equal(saved.values, trinary(values))
    assert saved.resolution == 0.05
    assert_allclose(saved.origin, [*origin, 0.0], rtol=0, atol=1e-12)
    assert (saved.values == 100).sum() > 100 and (saved.values == 0).sum() > 1000
    assert 'map not saved' in proc.output


def test_6_finish_saves_at_exit_when_asked(ros_context: Any, node: Any, tmp_path: Path) -> None:
    """What ``nodes.common.run`` calls after spinning: ``finish()``, on a node in this process."""
    target = tmp_path / 'at_exit'
    overrides = [Parameter('save_path', value=str(target)),
                 Parameter('save_on_exit', value=True)]
    mapper = ScanToMap(context=ros_context, parameter_overrides=overrides)
    try:
        t0 = now_ns(node)
        mapper.graph.set_transform('base_link', 'laser', t0, LAB_MOUNT, static=True)
        mapper.graph.set_transform('odom', 'base_link', t0, LAB_ROBOT)
        mapper.graph.set_transform('odom', 'base_link', t0 + 10**8, LAB_ROBOT)
        room = load_room(ROOT / 'data' / 'room.yaml')
        laser2odom = pose_to_matrix(*LAB_ROBOT) @ pose_to_matrix(*LAB_MOUNT)
        ranges = room.cast(laser2odom, beam_angles(BEAMS, -math.pi / 2, math.pi / (BEAMS - 1)))
        mapper.lookup.add(scan_msg(t0 + 5 * 10**7, ranges))
        assert mapper.integrated == 1
        assert not target.with_suffix('.yaml').exists()
        mapper.finish()
        saved = load_map(target.with_suffix('.yaml'))
        assert_array_equal(saved.values, trinary(mapper.map.occupancy()))
        # without save_on_exit, finish() writes nothing
        quiet = ScanToMap(context=ros_context, parameter_overrides=[
            Parameter('save_path', value=str(tmp_path / 'quiet'))])
        quiet.finish()
        quiet.destroy_node()
        assert not (tmp_path / 'quiet.yaml').exists()
    finally:
        mapper.destroy_node()
