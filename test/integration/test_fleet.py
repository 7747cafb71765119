"""Two robots side by side on one graph: a namespace and a frame prefix each, one bag.

Each robot is ``diffdrive_sim`` + ``laser_sim`` + ``scan_to_world`` + ``drive_script`` in
``/robotK`` with ``frame_prefix:=robotK/``; ``/tf`` and ``/tf_static`` are shared, as tf2
expects. One ``bag_record`` records everything, all on ``sim_clock`` in lockstep (as the lab
runs), so the counts are exact; the bag is read back with the mcap library and rosbags'
typestore (not the project's reader).
"""

from __future__ import annotations

import math
from pathlib import Path
import signal
import time
from typing import Any

from mcap.reader import make_reader
import numpy as np
from numpy.testing import assert_allclose
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState

from planar_robot.lab.lockstep import CLOUD_LEAD, LOOK_AHEAD, ODOM_LEAD, SCAN_QUEUE, SCAN_WAIT
from planar_robot.qos import COMMAND
from planar_robot.room import load_room
from planar_robot.testing.fixtures import collect, wait_for
from planar_robot.testing.reference import lab_pose_at, wrap

ROOT = Path(__file__).resolve().parents[2]
STORE = get_typestore(Stores.ROS2_JAZZY)
STARTUP = 30.0
START_S = 0.5
"""s of sim time: each driver's start_delay (and lead_time), from the paused clock's 0."""
END_S = START_S + 1.5 + 0.5 + 0.1
"""s: the clock's end, the longest drive (1.5 s) plus 0.5 s at rest and a margin."""
ODOM_SAMPLES = 130
"""Each robot's /odom (and odom -> base_link on /tf): one at each 50 Hz stamp j * 0.02 s,
j = 1..130, to the clock's end at 2.6 s; every speed change (0.5, 1.5, 2.0 s) is on that grid."""
COMMANDS = 31
"""drive_script at 20 Hz: 20 commands for the 1 s action, 10 for the 0.5 s one, a final zero."""
SCANS = 25
"""laser_sim at 10 Hz: a scan at each k * 0.1 s whose sweep (0.1 s) is over by the clock's end,
k = 1..25; scan_to_world projects each into a cloud."""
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
        spawn: Any, sim_clock: Any, node: Any, spin: Any, tmp_path: Path) -> None:
    # On sim_clock, as the lab runs (planar_robot/lab/lockstep.py): paused at 0 until the
    # recorder and the drivers are ready, gates on each robot's odom and cloud, the simulator
    # in command_lockstep, the clock's end at END_S: the counts below are exact.
    gates = [f'/{n}/odom:{ODOM_LEAD:g}' for n in ROBOTS] + [
        f'/{n}/cloud:{CLOUD_LEAD:g}' for n in ROBOTS]
    clock = sim_clock(1.0, step=0.01, paused=True, duration=END_S, keep_up_with=gates,
                      max_rate=100.0, gate_timeout=3.0)
    bag = tmp_path / 'fleet'
    recorder = spawn('bag_record', '-o', str(bag), '--polling-interval', '0.1', '--use-sim-time',
                     '--status-interval', '0.5', '-x', '^/(rosout|parameter_events)$')
    drivers, consumers = [], []
    first_cmds = [collect(node, JointState, f'/{name}/wheel_cmd', COMMAND) for name in ROBOTS]
    for name, robot in ROBOTS.items():
        ns = ['--ros-args', '-r', f'__ns:=/{name}', '-p', f'frame_prefix:={name}/']
        lookup = ['-p', f'wait_timeout:={SCAN_WAIT}', '-p', f'queue_size:={SCAN_QUEUE}']
        spawn('diffdrive_sim', *ns, '-p', f'initial_pose:={robot["pose"]}',
              '-p', 'command_lockstep:=true', '-p', f'look_ahead:={LOOK_AHEAD}')
        spawn('laser_sim', *ns, *lookup)
        consumers.append((name, spawn('scan_to_world', *ns, *lookup)))
        actions = tmp_path / f'{name}.yaml'
        actions.write_text(f'actions: {robot["actions"]}\n')
        # The sim, the recorder and this test's node; the first command goes out on the
        # paused clock (start_delay = lead_time), so its start is picked at 0 + START_S.
        drivers.append(spawn('drive_script', *ns, '-p', f'actions_file:={actions}',
                             '-p', 'min_subscribers:=3', '-p', f'start_delay:={START_S}',
                             '-p', f'lead_time:={START_S}'))
    topics = [f'/{n}/{t}' for n in ROBOTS for t in ('odom', 'cloud', 'scan', 'wheel_cmd')]
    wait_for(lambda: all(f'recording {t}' in recorder.output for t in topics), STARTUP,
             spin=spin)
    wait_for(lambda: all(first_cmds), STARTUP, spin=spin)
    for name, consumer in consumers:  # a best-effort scan sent before the match is lost
        wait_for(lambda c=consumer, t=f'/{name}/scan: 1 publisher matched': t in c.output,
                 STARTUP, spin=spin)
    clock.resume()
    wait_for(lambda: clock.process.exited() is not None and all(
        d.exited() is not None for d in drivers), STARTUP + END_S, spin=spin)
    assert [d.exited() for d in drivers] == [0, 0], [d.output for d in drivers]
    assert clock.process.exited() == 0, clock.process.output
    deadline = time.monotonic() + 0.5  # the recorder takes its messages in 0.1 s batches
    while time.monotonic() < deadline:
        spin(0.05)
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
        assert len(odom) == len(both) == ODOM_SAMPLES
        assert len([m for t, m in msgs if t == f'/{name}/wheel_cmd']) == COMMANDS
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
        assert len(clouds) == len([m for t, m in msgs if t == f'/{name}/scan']) == SCANS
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
