"""Two robots side by side on one graph: a namespace and a frame prefix each, one bag.

Each robot is ``diffdrive_sim`` + ``laser_sim`` + ``scan_to_world`` + ``drive_script`` in
``/robotK`` with ``frame_prefix:=robotK/``; ``/tf`` and ``/tf_static`` are shared, as tf2
expects. One ``bag_record`` records everything; the bag is read back with the mcap library
and rosbags' typestore (not the project's reader).
"""

from __future__ import annotations

import math
from pathlib import Path
import signal
from typing import Any

from mcap.reader import make_reader
import numpy as np
from numpy.testing import assert_allclose
from rosbags.typesys import Stores, get_typestore

from planar_robot.room import load_room
from planar_robot.testing.fixtures import wait_for
from planar_robot.testing.reference import lab_pose_at, wrap

ROOT = Path(__file__).resolve().parents[2]
STORE = get_typestore(Stores.ROS2_JAZZY)
STARTUP = 20.0
ROOM = load_room(ROOT / 'data' / 'room.yaml')
ROBOTS = {
    # both inside the lab room (data/room.yaml), clear of its boxes; odom frame = the room's
    'robot1': {'pose': [3.232233047033631, -6.646446609406726, 2.356194490192345],
               'actions': [[0.3, 0.5, 1.0], [0.4, 0.4, 0.5]]},
    'robot2': {'pose': [-0.657, -4.172, 0.3],
               'actions': [[-0.4, 0.4, 1.0], [0.2, 0.1, 0.5]]},
}
SEPARATION = 0.5
"""m: diffdrive_sim's default wheel_separation."""
ON_A_WALL = 1e-5
"""m: every cloud point (noise off, float32) on a wall of the room."""


def _stamp(msg: Any) -> int:
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


def _yaw(q: Any) -> float:
    return 2.0 * math.atan2(q.z, q.w)


def _messages(bag: Path) -> list[tuple[str, Any]]:
    out = []
    for path in sorted(bag.glob('*.mcap')):
        with path.open('rb') as fh:
            for schema, channel, message in make_reader(fh).iter_messages(log_time_order=True):
                out.append((channel.topic, STORE.deserialize_cdr(message.data, schema.name)))
    return out


def test_two_namespaced_robots_share_tf_with_their_own_frames_in_one_bag(
        spawn: Any, tmp_path: Path) -> None:
    bag = tmp_path / 'fleet'
    recorder = spawn('bag_record', '-o', str(bag), '--polling-interval', '0.1',
                     '--status-interval', '0.5', '-x', '^/(rosout|parameter_events)$')
    drivers = []
    for name, robot in ROBOTS.items():
        ns = ['--ros-args', '-r', f'__ns:=/{name}', '-p', f'frame_prefix:={name}/']
        spawn('diffdrive_sim', *ns, '-p', f'initial_pose:={robot["pose"]}')
        spawn('laser_sim', *ns)
        spawn('scan_to_world', *ns)
        actions = tmp_path / f'{name}.yaml'
        actions.write_text(f'actions: {robot["actions"]}\n')
        drivers.append(spawn('drive_script', *ns, '-p', f'actions_file:={actions}',
                             '-p', 'min_subscribers:=2', '-p', 'start_delay:=1.0'))
    wait_for(lambda: all(d.exited() is not None for d in drivers), STARTUP + 10.0)
    assert [d.exited() for d in drivers] == [0, 0], [d.output for d in drivers]
    wait_for(lambda: 'recording /robot2/cloud' in recorder.output
             and 'recording /robot1/cloud' in recorder.output, STARTUP)
    assert recorder.stop(signal.SIGINT) == 0, recorder.output

    msgs = _messages(bag)
    topics = {t for t, _ in msgs}
    for name in ROBOTS:
        assert {f'/{name}/odom', f'/{name}/scan', f'/{name}/cloud', f'/{name}/wheel_cmd',
                f'/{name}/joint_states'} <= topics
    assert {'/tf', '/tf_static'} <= topics and '/odom' not in topics and '/cloud' not in topics
    links = [(tr.header.frame_id, tr.child_frame_id, _stamp(tr), tr.transform)
             for t, m in msgs if t == '/tf' for tr in m.transforms]
    mounts = {(tr.header.frame_id, tr.child_frame_id) for t, m in msgs if t == '/tf_static'
              for tr in m.transforms}
    assert mounts == {(f'{n}/base_link', f'{n}/laser') for n in ROBOTS}
    assert {(p, c) for p, c, _, _ in links} == {  # each robot's pose and its wheels
        (f'{n}/{parent}', f'{n}/{child}') for n in ROBOTS
        for parent, child in (('odom', 'base_link'), ('base_link', 'left_wheel'),
                              ('base_link', 'right_wheel'))}
    for name, robot in ROBOTS.items():
        odom = [m for t, m in msgs if t == f'/{name}/odom']
        assert {(m.header.frame_id, m.child_frame_id) for m in odom} == {
            (f'{name}/odom', f'{name}/base_link')}
        # /tf carries this robot's odometry pose at every odometry stamp, exactly (both
        # recorded from the moment the recorder subscribed to each).
        tf = {s: tr for p, _, s, tr in links if p == f'{name}/odom'}
        both = [m for m in odom if min(tf) <= _stamp(m) <= max(tf)]
        # Not exact: on the wall clock the count depends on when the recorder subscribed and
        # when it was stopped; 50 is 1 s at 50 Hz, of a drive of 1.5 s + start_delay 1.0 s.
        assert len(both) >= 50
        for m in both:
            tr = tf[_stamp(m)]
            got = [tr.translation.x, tr.translation.y, _yaw(tr.rotation)]
            q = m.pose.pose.orientation
            want = [m.pose.pose.position.x, m.pose.pose.position.y, _yaw(q)]
            assert_allclose(got, want, rtol=0, atol=0)
        # It drove its own actions: the last pose is their end (the lab's formula).
        first, last = odom[0].pose.pose, odom[-1].pose.pose
        assert_allclose([first.position.x, first.position.y], robot['pose'][:2], rtol=0,
                        atol=1e-12)
        end = lab_pose_at(robot['pose'], robot['actions'], SEPARATION, 1e3)
        assert_allclose([last.position.x, last.position.y], end[:2], rtol=0, atol=1e-9)
        assert abs(wrap(_yaw(last.orientation) - end[2])) <= 1e-9
        # Its clouds, in its own odom frame, lie on the room's walls while it drives.
        clouds = [m for t, m in msgs if t == f'/{name}/cloud']
        assert len(clouds) >= 10  # not exact either (wall clock): 1 s of scans at 10 Hz
        assert {m.header.frame_id for m in clouds} == {f'{name}/odom'}
        assert {m.header.frame_id for t, m in msgs if t == f'/{name}/scan'} == {f'{name}/laser'}
        for m in clouds:
            data = np.frombuffer(bytes(m.data), dtype=np.dtype(
                {'names': ['x', 'y'], 'formats': ['<f4', '<f4'], 'offsets': [0, 4],
                 'itemsize': m.point_step}), count=m.width)
            xy = np.stack([data['x'], data['y']], axis=-1).astype(np.float64)
            # laser_sim's default 361 beams, all valid: the room is closed (11.55 x 8.66 m, every
            # ray hits within its 14.4 m diagonal < range_max 30 m), no wall within 0.02 m.
            assert xy.shape[0] == 361 and np.max(ROOM.distance(xy)) <= ON_A_WALL
