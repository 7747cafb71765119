"""The lab's figures (arrays in, PNG/GIF out) and plot_bag on a bag written by rosbags."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from matplotlib.colors import to_rgb
import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
from PIL import Image
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from planar_robot import kinematics, se2
from planar_robot.bag.reader import BagReader
from planar_robot.lab import animation, bagdata, drawing, figures, plot_bag

LAB_ACTIONS = [[0.1, 0.5, 2.0], [0.5, 0.1, 2.0], [0.2, 0.2, 2.0], [1.0, 0.0, 4.0],
               [0.4, 0.4, 2.0], [0.2, -0.2, 2.0], [0.5, 0.5, 2.0]]
BASE = np.array([5.0, -7.0, -np.pi / 4])
MOUNT = np.array([0.2, 0.0, np.pi])


def _pixels(path: Path) -> np.ndarray:
    with Image.open(path) as im:
        assert im.format == 'PNG'
        return np.asarray(im.convert('RGB'))


def _count(pixels: np.ndarray, color: str, tol: int = 50) -> int:
    """Pixels within ``tol`` of ``color`` (GIF frames are palette-quantized: a wide tol)."""
    rgb = np.round(np.array(to_rgb(color)) * 255).astype(int)
    return int(np.sum(np.all(np.abs(pixels.astype(int) - rgb) <= tol, axis=-1)))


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
    assert _has_color(a, drawing.POINT_COLOR) and _has_color(a, drawing.LASER_COLOR)


def test_positions_shows_robot_and_laser(tmp_path: Path) -> None:
    laser = se2.matrix_to_pose(se2.pose_to_matrix(*BASE) @ se2.pose_to_matrix(*MOUNT))
    px = _pixels(figures.render_positions(BASE, laser, tmp_path / 'positions.png'))
    assert _has_color(px, drawing.ROBOT_COLOR) and _has_color(px, drawing.LASER_COLOR)


def test_scan_global_differs_when_the_robot_moves(tmp_path: Path,
                                                  scan_points: np.ndarray) -> None:
    laser2odom = se2.pose_to_matrix(*BASE) @ se2.pose_to_matrix(*MOUNT)
    laser = se2.matrix_to_pose(laser2odom)
    pts = se2.transform_points(laser2odom, scan_points)
    a = _pixels(figures.render_scan_global(pts, BASE, laser, tmp_path / 'a.png'))
    moved = BASE + [0.0, 0.0, 0.5]
    b = _pixels(figures.render_scan_global(pts, moved, laser, tmp_path / 'b.png'))
    assert a.shape == b.shape and np.any(a != b)
    for color in (drawing.POINT_COLOR, drawing.ROBOT_COLOR, drawing.LASER_COLOR):
        assert _has_color(a, color)


def test_trajectory_with_closed_form_overlay(tmp_path: Path) -> None:
    traj = kinematics.simulate([0.0, 0.0, np.pi / 4], LAB_ACTIONS, 0.5, dt=0.05)
    boundary = kinematics.simulate([0.0, 0.0, np.pi / 4], LAB_ACTIONS, 0.5).poses
    plain = _pixels(figures.render_trajectory(traj.poses, tmp_path / 'plain.png'))
    overlaid = _pixels(figures.render_trajectory(traj.poses, tmp_path / 'overlay.png',
                                                 boundary_poses=boundary))
    assert _has_color(overlaid, drawing.CLOSED_FORM_COLOR)
    assert not _has_color(plain, drawing.CLOSED_FORM_COLOR)
    for color in ('tab:green', drawing.ROBOT_COLOR, drawing.POINT_COLOR):
        assert _has_color(plain, color)


def test_boundary_labels_merge_a_turn_in_place() -> None:
    boundary = kinematics.simulate([0.0, 0.0, np.pi / 4], LAB_ACTIONS, 0.5).poses
    labels = [label for label, _ in figures._boundary_labels(boundary)]
    # Action 6 (0.2, -0.2) turns in place: poses 5 and 6 share a position.
    assert labels == ['0', '1', '2', '3', '4', '5,6', '7']


def test_motion_length_counts_turns_in_place_and_not_rest() -> None:
    poses = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [3.0, 4.0, 0.0],
                      [3.0, 4.0, np.pi], [3.0, 4.0, -np.pi / 2], [3.0, 4.0, -np.pi / 2]])
    # rest, 5 m straight, a half turn, another half turn (across the +-pi seam), rest.
    assert_allclose(figures.motion_length(poses, turn_radius=0.1),
                    [0.0, 0.0, 5.0, 5.0 + 0.1 * np.pi, 5.0 + 0.15 * np.pi, 5.0 + 0.15 * np.pi],
                    atol=1e-12)


def test_moving_span_trims_rest_to_the_padding() -> None:
    t = np.arange(0.0, 10.0, 0.1)
    poses = np.zeros((t.size, 3))
    moving = (t > 3.0) & (t < 6.0)
    poses[moving, 0] = t[moving] - 3.0
    poses[t >= 6.0, 0] = 3.0
    span = plot_bag.moving_span(poses, t, pad=0.5)
    # last still sample before the motion 3.0 s, first sample at the end pose 6.0 s, +-0.5 s.
    assert_allclose([t[span][0], t[span][-1]], [2.5, 6.5], atol=1e-9)
    assert plot_bag.moving_span(np.zeros((4, 3)), t[:4]) == slice(0, 4)


@pytest.mark.parametrize(('samples', 'max_frames', 'expected'),
                         [(801, 60, 60), (801, 2, 2), (10, 60, 10), (1, 60, 1)])
def test_animation_frames_are_subsampled_evenly(samples: int, max_frames: int,
                                                expected: int) -> None:
    t = np.linspace(0.0, 16.0, samples)
    idx = animation.animation_frames(t, max_frames)
    assert idx.size == expected
    assert idx[0] == 0 and idx[-1] == samples - 1
    if expected > 2:
        steps = np.diff(t[idx])
        assert steps.max() - steps.min() <= 2.0 * (t[1] - t[0]) + 1e-12


def test_animation_gif_has_the_subsampled_frames(tmp_path: Path) -> None:
    traj = kinematics.simulate([0.0, 0.0, np.pi / 4], LAB_ACTIONS, 0.5, dt=0.02)
    out = animation.render_animation(traj.times, traj.poses, tmp_path / 'motion.gif',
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
    poses[2, 1] = np.nan
    with pytest.raises(ValueError, match='finite'):
        figures.render_trajectory(poses, tmp_path / 'x.png')
    with pytest.raises(ValueError, match='times'):
        animation.render_animation(np.arange(4.0), np.zeros((5, 3)), tmp_path / 'x.gif')


# -- bagdata and plot_bag on a bag written by rosbags' own writer (no project writer code) --

STORE = get_typestore(Stores.ROS2_JAZZY)
TYPES = STORE.types
T0_NS = 1_700_000_000 * 10**9
ACTIONS_YAML = """drive_script:
  ros__parameters:
    actions: [0.1, 0.5, 2.0, 0.5, 0.1, 2.0, 0.2, 0.2, 2.0, 1.0, 0.0, 4.0,
              0.4, 0.4, 2.0, 0.2, -0.2, 2.0, 0.5, 0.5, 2.0]
"""


def _header(frame: str, ns: int) -> object:
    stamp = TYPES['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9)
    return TYPES['std_msgs/msg/Header'](stamp=stamp, frame_id=frame)


def _quat(yaw: float) -> object:
    q = se2.yaw_to_quaternion(yaw)
    return TYPES['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=float(q[2]), w=float(q[3]))


def _vec(x: float = 0.0, y: float = 0.0) -> object:
    return TYPES['geometry_msgs/msg/Vector3'](x=float(x), y=float(y), z=0.0)


def _odom(pose: np.ndarray, ns: int) -> object:
    t = TYPES
    p = t['geometry_msgs/msg/Pose'](
        position=t['geometry_msgs/msg/Point'](x=float(pose[0]), y=float(pose[1]), z=0.0),
        orientation=_quat(pose[2]))
    twist = t['geometry_msgs/msg/Twist'](linear=_vec(), angular=_vec())
    return t['nav_msgs/msg/Odometry'](
        header=_header('odom', ns), child_frame_id='base_link',
        pose=t['geometry_msgs/msg/PoseWithCovariance'](pose=p, covariance=np.zeros(36)),
        twist=t['geometry_msgs/msg/TwistWithCovariance'](twist=twist, covariance=np.zeros(36)))


def _link(parent: str, child: str, pose: np.ndarray, ns: int) -> object:
    transform = TYPES['geometry_msgs/msg/Transform'](translation=_vec(pose[0], pose[1]),
                                                     rotation=_quat(pose[2]))
    return TYPES['geometry_msgs/msg/TransformStamped'](
        header=_header(parent, ns), child_frame_id=child, transform=transform)


def _scan(ranges: np.ndarray, ns: int) -> object:
    inc = np.pi / (ranges.size - 1)
    return TYPES['sensor_msgs/msg/LaserScan'](
        header=_header('laser', ns), angle_min=-np.pi / 2, angle_max=np.pi / 2,
        angle_increment=inc, time_increment=1e-4, scan_time=0.1, range_min=0.02,
        range_max=30.0, ranges=ranges.astype(np.float32),
        intensities=np.zeros(0, np.float32))


def _cloud(xy: np.ndarray, ns: int) -> object:
    field = TYPES['sensor_msgs/msg/PointField']
    arr = np.zeros(len(xy), dtype=[('x', '<f4'), ('y', '<f4'), ('z', '<f4'), ('index', '<u4')])
    arr['x'], arr['y'], arr['index'] = xy[:, 0], xy[:, 1], np.arange(len(xy))
    fields = [field(name=n, offset=4 * i, datatype=d, count=1)
              for i, (n, d) in enumerate([('x', 7), ('y', 7), ('z', 7), ('index', 6)])]
    return TYPES['sensor_msgs/msg/PointCloud2'](
        header=_header('odom', ns), height=1, width=len(xy), fields=fields,
        is_bigendian=False, point_step=16, row_step=16 * len(xy),
        data=np.frombuffer(arr.tobytes(), np.uint8), is_dense=True)


def _write_bag(path: Path, messages: list[tuple[str, str, int, object]]) -> Path:
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections: dict[str, object] = {}
        for topic, msgtype, ns, msg in sorted(messages, key=lambda m: m[2]):
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=STORE)
            writer.write(connections[topic], ns, STORE.serialize_cdr(msg, msgtype))
    return path


def _wheel(child: str, angle: float, ns: int) -> object:
    """A wheel on its axle: turned about y, a 3D link the planar reader must leave out."""
    transform = TYPES['geometry_msgs/msg/Transform'](
        translation=_vec(0.0, 0.25), rotation=TYPES['geometry_msgs/msg/Quaternion'](
            0.0, np.sin(angle / 2), 0.0, np.cos(angle / 2)))
    return TYPES['geometry_msgs/msg/TransformStamped'](
        header=_header('base_link', ns), child_frame_id=child, transform=transform)


LINK_TOPICS = {'tf': ('/tf', '/tf_static'), 'frames': ('/frames', '/frames_static')}


@pytest.fixture(params=list(LINK_TOPICS))
def lab_bag(tmp_path: Path, request: pytest.FixtureRequest,
            ) -> tuple[Path, kinematics.Trajectory, np.ndarray]:
    """The lab's motion (odom + links every 20 ms), the mount, 3 scans with their clouds.

    Links on /tf and /tf_static (TFMessage, with a 3D wheel link), or as bags recorded
    before the links moved there have them: TransformStamped on frames, frames_static.
    """
    dynamic, static = LINK_TOPICS[request.param]
    tf = request.param == 'tf'
    traj = kinematics.simulate([0.0, 0.0, np.pi / 4], LAB_ACTIONS, 0.5, dt=0.02)
    stamps = T0_NS + np.round(traj.times * 1e9).astype(np.int64)
    msgs: list[tuple[str, str, int, object]] = []

    def links(topic: str, ns: int, *transforms: object) -> None:
        if tf:
            msgs.append((topic, 'tf2_msgs/msg/TFMessage', ns,
                         TYPES['tf2_msgs/msg/TFMessage'](transforms=list(transforms))))
        else:
            msgs.extend((topic, 'geometry_msgs/msg/TransformStamped', ns, t)
                        for t in transforms if t.child_frame_id != 'left_wheel')

    for ns, pose in zip(stamps.tolist(), traj.poses):
        msgs.append(('/odom', 'nav_msgs/msg/Odometry', ns, _odom(pose, ns)))
        links(dynamic, ns, _link('odom', 'base_link', pose, ns),
              _wheel('left_wheel', 0.3 + 0.01 * (ns - T0_NS) / 1e6, ns))
    links(static, T0_NS, _link('base_link', 'laser', MOUNT, T0_NS))
    ranges = np.random.default_rng(7).uniform(1.0, 8.0, 181)
    ranges[[3, 50]] = np.nan
    angles = np.linspace(-np.pi / 2, np.pi / 2, ranges.size)
    clouds = []
    for k in range(3):
        ns = T0_NS + 5_000_000 + k * 100_000_000
        pose = kinematics.pose_at([0.0, 0.0, np.pi / 4], LAB_ACTIONS, 0.5, (ns - T0_NS) / 1e9)
        laser2odom = se2.pose_to_matrix(*pose) @ se2.pose_to_matrix(*MOUNT)
        ok = np.isfinite(ranges)
        pts = np.stack([ranges * np.cos(angles), ranges * np.sin(angles)], axis=-1)[ok]
        clouds.append(se2.transform_points(laser2odom, pts))
        msgs.append(('/scan', 'sensor_msgs/msg/LaserScan', ns, _scan(ranges, ns)))
        msgs.append(('/cloud', 'sensor_msgs/msg/PointCloud2', ns, _cloud(clouds[-1], ns)))
    return _write_bag(tmp_path / 'lab_bag', msgs), traj, clouds[-1]


def test_bagdata_reads_back_what_was_written(lab_bag: tuple) -> None:
    path, traj, last_cloud = lab_bag
    data = bagdata.load(path)
    n = traj.times.size
    dynamic, static = data.link_topics
    assert data.counts == {'/cloud': 3, dynamic: n, static: 1, '/odom': n, '/scan': 3}
    with BagReader(path) as reader:  # every record counted, not the metadata
        assert Counter(m.topic for m in reader.messages()) == data.counts
    assert data.odom is not None and data.odom.frame_id == 'odom'
    assert_allclose(data.odom.times(), traj.times, atol=1e-9)
    assert_allclose(data.odom.poses, traj.poses, atol=1e-12)
    assert len(data.scans) == 3 and np.isnan(data.scans[0].ranges[3])
    assert data.scans[0].time_increment == float(np.float32(1e-4))
    assert int(np.isnan(data.scans[0].points()[:, 0]).sum()) == 2
    assert_allclose(data.clouds[-1].points, last_cloud, atol=1e-5)  # float32 on the wire
    graph = data.frame_graph()
    stamp = T0_NS + 1_234_567_890
    expected = kinematics.pose_at([0.0, 0.0, np.pi / 4], LAB_ACTIONS, 0.5, 1.23456789)
    # Links every 20 ms, interpolated linearly: within the chord error of a 20 ms arc.
    got = se2.matrix_to_pose(graph.lookup('odom', 'base_link', stamp))
    assert_allclose(got, expected, atol=2e-4)
    assert graph.parent_of('laser') == 'base_link'
    assert graph.frames == {'odom', 'base_link', 'laser'}  # the 3D wheel link left out


TOP_LEVEL_ACTIONS_YAML = 'actions:\n' + ''.join(f'  - {row}\n' for row in LAB_ACTIONS)
"""The layout drive_script reads too (plot_bag once rejected it)."""


@pytest.mark.parametrize('actions_yaml', [ACTIONS_YAML, TOP_LEVEL_ACTIONS_YAML],
                         ids=['section-flat', 'top-level-rows'])
def test_plot_bag_renders_every_figure_from_the_bag(lab_bag: tuple, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str],
                                                    actions_yaml: str) -> None:
    path, _, _ = lab_bag
    actions = tmp_path / 'actions.yaml'
    actions.write_text(actions_yaml)
    out = tmp_path / 'figs'
    assert plot_bag.main([str(path), '-o', str(out), '--actions', str(actions),
                          '--max-frames', '8']) == 0
    printed = capsys.readouterr().out
    for name in ('scan_laser.png', 'positions.png', 'scan_global.png', 'trajectory.png',
                 'clouds.png'):
        assert str(out / name) in printed
        assert _pixels(out / name).shape[0] > 300
    with Image.open(out / 'motion.gif') as im:
        assert im.n_frames == 8
    assert _has_color(_pixels(out / 'trajectory.png'), drawing.CLOSED_FORM_COLOR)
    assert not _has_color(_pixels(out / 'clouds.png'), drawing.ROOM_COLOR)  # no --room


def test_plot_bag_draws_the_room_and_prefixes_the_files(lab_bag: tuple, tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str],
                                                        ) -> None:
    path, _, _ = lab_bag
    room = tmp_path / 'room.yaml'
    room.write_text('walls: [[[-3.0, -3.0], [3.0, -3.0]], [[3.0, -3.0], [3.0, 3.0]]]\n')
    out = tmp_path / 'figs'
    assert plot_bag.main([str(path), '-o', str(out), '--room', str(room), '--prefix', 'run1_',
                          '--max-frames', '4']) == 0
    names = {p.name for p in out.iterdir()}
    assert names == {f'run1_{n}' for n in ('scan_laser.png', 'positions.png',
                                            'scan_global.png', 'trajectory.png', 'clouds.png',
                                            'motion.gif')}
    assert _has_color(_pixels(out / 'run1_clouds.png'), drawing.ROOM_COLOR)
    assert str(out / 'run1_clouds.png') in capsys.readouterr().out


def _sweep(k: int) -> np.ndarray:
    """Scan k's points: an arc of radius 1 + k / 2 m around the origin."""
    a = np.linspace(0.0, np.pi, 50)
    return (1.0 + 0.5 * k) * np.stack([np.cos(a), np.sin(a)], axis=-1)


def test_clouds_are_coloured_by_time_over_the_room(tmp_path: Path) -> None:
    scans = [(0.1 * k, _sweep(k)) for k in range(8)]
    poses = np.stack([np.linspace(0.0, 0.5, 20), np.zeros(20), np.zeros(20)], axis=-1)
    room = np.array([[[-5.0, -1.0], [5.0, -1.0]], [[5.0, -1.0], [5.0, 6.0]]])
    px = _pixels(figures.render_clouds(scans, poses, tmp_path / 'clouds.png', segments=room))
    # The first cloud in viridis' first colour, the last in its last, the room in grey.
    assert _has_color(px, '#440154', tol=12) and _has_color(px, '#fde725', tol=12)
    assert _has_color(px, drawing.ROOM_COLOR) and _has_color(px, drawing.ROBOT_COLOR)
    bare = _pixels(figures.render_clouds(scans, poses, tmp_path / 'bare.png'))
    assert not _has_color(bare, drawing.ROOM_COLOR)
    with pytest.raises(ValueError, match='in time order'):
        figures.render_clouds(scans[::-1], poses, tmp_path / 'x.png')
    with pytest.raises(ValueError, match=r'segments must have shape \(K, 2, 2\)'):
        figures.render_clouds(scans, poses, tmp_path / 'x.png', segments=np.zeros((3, 2)))


def test_the_animation_shows_each_scan_as_the_robot_sweeps_it(tmp_path: Path) -> None:
    t = np.linspace(0.0, 1.0, 51)
    poses = np.stack([t, np.zeros_like(t), np.zeros_like(t)], axis=-1)
    scans = [(0.3 + 0.1 * k, _sweep(k)) for k in range(6)]  # nothing before t = 0.3 s
    room = np.array([[[-5.0, -1.0], [5.0, -1.0]]])
    out = animation.render_animation(t, poses, tmp_path / 'sweep.gif', max_frames=11,
                                   scans=scans, segments=room)
    frames = []
    with Image.open(out) as im:
        assert im.n_frames == 11
        for i in range(im.n_frames):
            im.seek(i)
            frames.append(np.asarray(im.convert('RGB')))
    # The legend shows both markers in every frame: count the pixels beyond the first frame's.
    scan_px = np.array([_count(f, animation.SCAN_COLOR) for f in frames])
    trail_px = np.array([_count(f, animation.TRAIL_COLOR, tol=6) for f in frames])
    scan_px -= scan_px[0]
    trail_px -= trail_px[0]
    # Frames about every 0.1 s: no scan before 0.3 s, one from then on; the ones swept before
    # in grey from the second scan on, more with each (the palette moves counts by a few).
    assert np.all(np.abs(scan_px[:3]) <= 10) and np.all(scan_px[3:] > 100)
    assert np.all(np.abs(trail_px[:4]) <= 10) and np.all(trail_px[4:] > 30)
    assert np.all(np.diff(trail_px[3:9]) > 20)


def test_plot_bag_skips_what_the_bag_cannot_show(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    still = np.array([5.0, -7.0, -np.pi / 4])
    msgs = [('/odom', 'nav_msgs/msg/Odometry', T0_NS + k, _odom(still, T0_NS + k))
            for k in range(0, 10**9, 10**8)]
    path = _write_bag(tmp_path / 'still', msgs)
    assert plot_bag.main([str(path), '-o', str(tmp_path / 'figs')]) == 1
    printed = capsys.readouterr().out
    assert 'trajectory   skipped: the robot did not move' in printed
    assert 'scan_laser   skipped: no LaserScan' in printed
    assert not (tmp_path / 'figs' / 'trajectory.png').exists()


def test_plot_bag_names_a_missing_bag(tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    assert plot_bag.main([str(tmp_path / 'nope'), '-o', str(tmp_path / 'figs')]) == 1
    assert 'nope: no such bag' in capsys.readouterr().err


def test_a_bag_of_two_robots_draws_both_trajectories_and_one_with_namespace(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    starts = {'robot1': [0.0, 0.0, np.pi / 4], 'robot2': [3.0, -1.0, -np.pi / 2]}
    msgs: list[tuple[str, str, int, object]] = []
    paths = {}
    for name, start in starts.items():
        traj = kinematics.simulate(start, LAB_ACTIONS[:3], 0.5, dt=0.05)
        paths[name] = traj.poses
        for ns, pose in zip((T0_NS + np.round(traj.times * 1e9).astype(np.int64)).tolist(),
                            traj.poses):
            msgs.append((f'/{name}/odom', 'nav_msgs/msg/Odometry', ns, _odom(pose, ns)))
        msgs.append((f'/{name}/scan', 'sensor_msgs/msg/LaserScan', T0_NS,
                     _scan(np.full(181, 2.0), T0_NS)))
    path = _write_bag(tmp_path / 'two', msgs)
    data = bagdata.load(path)
    assert data.odom is None and sorted(data.odoms) == ['/robot1/odom', '/robot2/odom']
    for name, poses in paths.items():
        assert_allclose(data.odoms[f'/{name}/odom'].poses, poses, atol=1e-12)
    assert not data.scans
    assert data.notes == [
        'several nav_msgs/msg/Odometry topics (/robot1/odom, /robot2/odom): choose one',
        'several sensor_msgs/msg/LaserScan topics (/robot1/scan, /robot2/scan): choose one']
    out = tmp_path / 'figs'
    assert plot_bag.main([str(path), '-o', str(out)]) == 0
    printed = capsys.readouterr().out
    assert str(out / 'trajectories.png') in printed
    assert 'trajectory   skipped: 2 robots: choose one with --namespace' in printed
    assert {p.name for p in out.iterdir()} == {'trajectories.png'}
    px = _pixels(out / 'trajectories.png')
    assert _has_color(px, 'tab:blue') and _has_color(px, 'tab:red')  # one colour each
    one = bagdata.load(path, namespace='robot2')
    assert_allclose(one.odom.poses, paths['robot2'], atol=1e-12)
    assert len(one.scans) == 1 and not one.notes
    assert plot_bag.main([str(path), '-o', str(tmp_path / 'r2'), '--namespace', '/robot2']) == 0
    assert {'trajectory.png', 'scan_laser.png', 'trajectories.png'} <= {
        p.name for p in (tmp_path / 'r2').iterdir()}
    with pytest.raises(bagdata.BagDataError, match='no Odometry on /robot3/odom'):
        bagdata.load(path, namespace='/robot3')
