"""The lab end to end: ``lab_demo`` on the live nodes, checked from its bags.

One demo run (the four scenarios; locomotion, survey and localization sped up 4x: the same
arcs in 4 s and 2.75 s) is shared by the tests of this module. Every expectation is computed here,
independently of the demo: the bags are read with the mcap library and rosbags' CDR
deserializer (not ``bagdata``), the closed form with the lab's own formulas (the R = v / w
step, the mount composed by hand, each beam at ``angle_min + i * angle_increment``, each ray
cast with Cramer's rule) from the config files' numbers. Each figure of the report is
recomputed from the bag and must match it (both ways: a report saying 0.0 fails).

Two shorter runs of locomotion alone (16x): ``--robots 2`` (each robot's own topics, frames,
actions and closed form in one bag) and ``--live`` (a client of the Foxglove WebSocket
protocol connects while it runs and gets ``/odom``, the bag's own bytes).
"""

from __future__ import annotations

from collections import Counter
import json
import math
import os
from pathlib import Path
import socket
import subprocess
import sys
import threading
from typing import Any

from foxglove_client import FoxgloveClient, decode_with_schema
from mcap.reader import make_reader
import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
from PIL import Image
import pytest
from rosbags.typesys import Stores, get_typestore
from urdf_parser_py.urdf import URDF
import yaml

from planar_robot import kinematics, se2
from planar_robot.domains import claim_domain_id, domain_ids
from planar_robot.lab import demo, plot_bag, report
from planar_robot.lab.lockstep import ODOM_LEAD, clock_rate
from planar_robot.lab.monitor import Monitor
from planar_robot.room import load_room
from planar_robot.testing.fixtures import wait_for

SPEEDUP = 4.0
FACTOR = 10.0
"""The demo's --real-time-factor here: robot time 10x faster than real time, same results."""
MAX_FRAMES = 12
LOCOMOTION_SAMPLES = 255
"""/odom and /joint_states messages in the locomotion bag: one at each 50 Hz stamp j * 0.02 s,
j = 1..255, to the clock's end at 0.5 + 16 s / SPEEDUP + 0.5 + 0.1 = 5.1 s (the recorder listens
before the clock starts); each speed change (0.5 s + k * 0.5 s) is on that grid: none more."""
DEMO_TIMEOUT = 240.0
"""s: a hang guard for the subprocess, not a timing claim."""
SCHED_S = 0.25
"""s of wall time: how far a loaded 2-core machine may delay one process's delivery behind
another's (measured with three CPU burners: 28 ms; log times mapped from the wall clock
would be 1.7e9 s off, from the wrong clock sample seconds off)."""
# drive_script stamps every command on the schedule (the sped-up durations are whole
# nanoseconds) and diffdrive_sim integrates exact arcs between command stamps: the recorded
# odometry is the closed form up to float rounding (~1e-15 m). One 20 ms odom tick of
# misalignment would be > 1e-2 m at these speeds.
EXACT = 1e-9
# Cloud points travel as float32 (x, y up to ~10 m): 10 m * 2^-24 ~ 6e-7 m per coordinate.
FLOAT32_M = 2e-6
# The report's figures recomputed here from the same bag with the same float64 formula agree
# to the last bits; through a different but equivalent formula (the lab's trig instead of
# 3x3 matrices), to a few ulps of ~10 m.
SAME = 1e-12
STORE = get_typestore(Stores.ROS2_JAZZY)
# One xdist worker runs each group: its tests share one demo run, which every worker running
# one of them would otherwise repeat. The runs are session fixtures: a module fixture is torn
# down whenever the worker runs another module's test in between, and the lab run was made
# three times, the fleet run twice (~130 s of one worker, the suite's longest path).
LAB = pytest.mark.xdist_group('demo_lab')
"""Tests of the one shared demo run (session fixture): on one xdist worker, run once."""
FLEET = pytest.mark.xdist_group('demo_fleet')

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / 'config'
# sensor_msgs/PointField datatypes as numpy types (FLOAT32 = 7, UINT32 = 6).
FIELD_TYPES = {6: 'u4', 7: 'f4', 8: 'f8'}


@pytest.fixture(scope='session')
def lab_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    run_dir = tmp_path_factory.mktemp('lab') / 'run'
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    proc = subprocess.run(
        [sys.executable, '-m', 'planar_robot.lab.demo', '--out', str(run_dir),
         '--locomotion-speedup', str(SPEEDUP), '--max-frames', str(MAX_FRAMES),
         '--real-time-factor', str(FACTOR)],
        env=env, capture_output=True, text=True, timeout=DEMO_TIMEOUT)
    assert proc.returncode == 0, f'demo failed:\n{proc.stdout}\n{proc.stderr}'
    report = json.loads((run_dir / 'report.json').read_text())
    return {'dir': run_dir, 'stdout': proc.stdout, 'report': report,
            'markdown': (run_dir / 'report.md').read_text()}


# -- the bag and the lab's formulas, written here -----------------------------------------


def _messages(bag: Path) -> list[tuple[str, str, Any]]:
    """(topic, type, deserialized message) for every record of the bag's .mcap files."""
    out = []
    for path in sorted(bag.glob('*.mcap')):
        with path.open('rb') as fh:
            for schema, channel, message in make_reader(fh).iter_messages(log_time_order=True):
                out.append((channel.topic, schema.name,
                            STORE.deserialize_cdr(message.data, schema.name)))
    return out


def _stamp(msg: Any) -> int:
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


def _yaw(q: Any) -> float:
    """Yaw of a planar quaternion (roll = pitch = 0), the textbook formula."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _wrap(a: Any) -> Any:
    return np.arctan2(np.sin(a), np.cos(a))


def _params(name: str, node: str) -> dict[str, Any]:
    doc = yaml.safe_load((CONFIG / name).read_text())
    return {**doc.get('/**', {}).get('ros__parameters', {}),
            **doc.get(node, {}).get('ros__parameters', {})}


def _lab_actions() -> np.ndarray:
    doc = yaml.safe_load((CONFIG / 'lab_actions.yaml').read_text())
    return np.array(doc['drive_script']['ros__parameters']['actions'], dtype=float)


def _lab_step(pose: tuple[float, float, float], vl: float, vr: float, t: float,
              sep: float) -> tuple[float, float, float]:
    """The lab's differential drive step written literally (R = v / w form)."""
    x, y, th = pose
    v, w = (vr + vl) / 2, (vr - vl) / sep
    if w == 0.0:
        return x + v * math.cos(th) * t, y + v * math.sin(th) * t, th
    r = v / w
    return (x - r * math.sin(th) + r * math.sin(th + w * t),
            y + r * math.cos(th) - r * math.cos(th + w * t), th + w * t)


def _lab_boundaries(pose0: list[float], actions: np.ndarray, sep: float) -> np.ndarray:
    poses = [tuple(pose0)]
    for vl, vr, dt in actions:
        poses.append(_lab_step(poses[-1], vl, vr, dt, sep))
    out = np.array(poses, dtype=float)
    out[:, 2] = _wrap(out[:, 2])
    return out


def _lab_pose_at(pose0: list[float], actions: np.ndarray, sep: float,
                 t: np.ndarray) -> np.ndarray:
    """Pose at each ``t`` s from the start of the first action (still before and after)."""
    starts = np.concatenate([[0.0], np.cumsum(actions[:, 2])])
    bounds = [tuple(pose0)]
    for vl, vr, dt in actions:
        bounds.append(_lab_step(bounds[-1], vl, vr, dt, sep))
    out = []
    for ti in t:
        if ti <= 0.0:
            out.append(bounds[0])
        elif ti >= starts[-1]:
            out.append(bounds[-1])
        else:
            k = int(np.searchsorted(starts, ti, side='right')) - 1
            vl, vr, _ = actions[k]
            out.append(_lab_step(bounds[k], vl, vr, ti - starts[k], sep))
    poses = np.array(out, dtype=float)
    poses[:, 2] = _wrap(poses[:, 2])
    return poses


def _compose(a2b: Any, c2a: Any) -> np.ndarray:
    """Pose of frame c in b from c in a and a in b, by hand: [x, y, theta]."""
    x, y, th = a2b
    cx, cy, cth = c2a
    return np.array([x + math.cos(th) * cx - math.sin(th) * cy,
                     y + math.sin(th) * cx + math.cos(th) * cy, float(_wrap(th + cth))])


def _cloud_xy_index(cloud: Any) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) float64 x, y and (N,) beam index of a PointCloud2, from its declared fields."""
    fields = {f.name: f for f in cloud.fields}
    assert {'x', 'y', 'index'} <= set(fields) and not cloud.is_bigendian
    dtype = np.dtype({'names': ['x', 'y', 'index'],
                      'formats': ['<' + FIELD_TYPES[fields[n].datatype] for n in ('x', 'y',
                                                                                  'index')],
                      'offsets': [fields[n].offset for n in ('x', 'y', 'index')],
                      'itemsize': cloud.point_step})
    arr = np.frombuffer(bytes(cloud.data), dtype=dtype, count=cloud.width * cloud.height)
    return np.stack([arr['x'], arr['y']], axis=-1).astype(float), arr['index'].astype(int)


def _beams(ranges: np.ndarray, angle_min: float, angle_increment: float, range_min: float,
           range_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Valid beam indices (finite, range_min <= r <= range_max) and every beam's angle."""
    with np.errstate(invalid='ignore'):
        valid = np.isfinite(ranges) & (ranges >= range_min) & (ranges <= range_max)
    return np.flatnonzero(valid), angle_min + np.arange(ranges.size) * angle_increment


# -- the run --------------------------------------------------------------------------------


SCENARIOS = ['sensing', 'locomotion', 'survey', 'localization']


@LAB
def test_demo_says_where_everything_is(lab_run: dict[str, Any]) -> None:
    out, run_dir = lab_run['stdout'], lab_run['dir']
    for name in SCENARIOS:
        bag = run_dir / 'bags' / name
        assert (bag / 'metadata.yaml').is_file() and list(bag.glob('*.mcap'))
        assert f'bag {bag}' in out
        assert f'{name}: reading {bag} back' in out
    assert f'report: {run_dir / "report.md"}' in out
    assert 'ROS_DOMAIN_ID=' in out
    report = lab_run['report']['scenarios']
    assert list(report) == SCENARIOS
    ids = {s['domain_id'] for s in report.values()}
    assert len(ids) == len(SCENARIOS) and ids <= set(domain_ids())
    cloud = report['sensing']['cloud']
    assert (f'sensing: cloud of {cloud["points"]} points, max error vs closed form '
            f'{cloud["max_error_m"]:.2e} m') in out
    final = report['locomotion']['final_pose']
    assert (f'error {final["error"]["distance"]:.2e} m, {final["error"]["dtheta"]:.2e} rad'
            in out)
    d = report['survey']['survey']['distance']
    assert (f'survey: clouds vs the room: max {d["recorded"]["max_m"]:.2e} m, p99 '
            f'{d["recorded"]["p99_m"]:.2e} m as recorded (arc); linear rule max '
            f'{d["linear"]["max_m"]:.2e} m') in out


FIGURES = {'sensing': {'scan_laser', 'positions', 'scan_global'},
           # every bag holds /odom and /ground_truth (two odometries): 'trajectories' too
           'locomotion': {'trajectory', 'motion', 'trajectories'},
           'survey': {'scan_laser', 'positions', 'scan_global', 'trajectory', 'motion',
                      'clouds', 'map', 'map_growth', 'trajectories'},
           'localization': {'scan_laser', 'positions', 'scan_global', 'trajectory', 'motion',
                            'trajectories', 'localization'}}


@LAB
def test_figures_are_rendered_and_not_empty(lab_run: dict[str, Any]) -> None:
    scenarios = lab_run['report']['scenarios']
    assert {name: set(s['figures']) for name, s in scenarios.items()} == FIGURES
    figs = [(name, Path(path)) for s in scenarios.values() for name, path in s['figures'].items()]
    assert len({path for _, path in figs}) == len(figs)  # no scenario overwrote another's
    assert all(path.name.startswith('survey_') for path in map(Path,
                                                               scenarios['survey']['figures']
                                                               .values()))
    for name, path in figs:
        assert path.parent == lab_run['dir'] / 'figures'
        assert f'`figures/{path.name}`' in lab_run['markdown']
        with Image.open(path) as im:
            if name == 'motion':
                assert im.format == 'GIF' and im.n_frames == MAX_FRAMES
            elif name == 'map_growth':
                assert im.format == 'GIF' and im.n_frames >= 2
            else:
                assert im.format == 'PNG'
            pixels = np.asarray(im.convert('RGB'))
        assert pixels.shape[0] >= 300 and pixels.shape[1] >= 300
        assert len(np.unique(pixels.reshape(-1, 3), axis=0)) > 20, f'{name} looks blank'


@LAB
def test_report_counts_are_the_bags(lab_run: dict[str, Any]) -> None:
    report, md = lab_run['report'], lab_run['markdown']
    for name, s in report['scenarios'].items():
        msgs = _messages(lab_run['dir'] / 'bags' / name)
        counts = Counter(t for t, _, _ in msgs)
        types = {t: ty for t, ty, _ in msgs}
        assert s['counts'] == dict(counts)
        assert s['types'] == types
        assert f'({len(msgs)} messages, ' in md
        for topic, n in counts.items():
            assert f'| `{topic}` | `{types[topic]}` | {n} |' in md


# -- locomotion -----------------------------------------------------------------------------


def _locomotion(lab_run: dict[str, Any]) -> dict[str, Any]:
    msgs = _messages(lab_run['dir'] / 'bags' / 'locomotion')
    odom = sorted((m for t, _, m in msgs if t == '/odom'), key=_stamp)
    cmds = [m for t, _, m in msgs if t == '/wheel_cmd']
    # drive_script: 10 commands at 20 Hz for each of the six 0.5 s actions, 20 for the 1 s one,
    # one zero at the end: 6 * 10 + 20 + 1.
    assert len(odom) == LOCOMOTION_SAMPLES and len(cmds) == 81
    stamps = np.array([_stamp(m) for m in odom])
    t0 = min(_stamp(m) for m in cmds)
    return {
        'odom': odom, 'cmds': cmds, 't0': t0, 't': (stamps - t0) / 1e9,
        'xy': np.array([[m.pose.pose.position.x, m.pose.pose.position.y] for m in odom]),
        'quats': [m.pose.pose.orientation for m in odom],
        'fast': _lab_actions() * [SPEEDUP, SPEEDUP, 1.0 / SPEEDUP],
        'pose0': _params('locomotion.yaml', 'diffdrive_sim')['initial_pose'],
        'sep': _params('robot.yaml', 'diffdrive_sim')['wheel_separation'],
    }


@LAB
def test_every_bag_holds_the_robot_model_and_its_wheels_turn_with_the_joints(
        lab_run: dict[str, Any]) -> None:
    sep = _params('robot.yaml', 'diffdrive_sim')['wheel_separation']
    radius = _params('robot.yaml', 'diffdrive_sim')['wheel_radius']
    for name in lab_run['report']['scenarios']:
        msgs = _messages(lab_run['dir'] / 'bags' / name)
        # once, though the recorder subscribed after the simulator published it (latched)
        (description,) = [m for t, _, m in msgs if t == '/robot_description']
        joints = {j.name: j for j in URDF.from_xml_string(description.data).joints}
        assert joints['left_wheel_joint'].origin.xyz == [0.0, sep / 2, radius]
        assert joints['right_wheel_joint'].origin.xyz == [0.0, -sep / 2, radius]
    msgs = _messages(lab_run['dir'] / 'bags' / 'locomotion')
    wheels = {(tr.child_frame_id, _stamp(tr)): tr.transform.rotation
              for t, _, m in msgs if t == '/tf' for tr in m.transforms
              if tr.child_frame_id.endswith('_wheel')}
    states = [m for t, _, m in msgs if t == '/joint_states']
    assert len(states) == LOCOMOTION_SAMPLES
    for m in states:  # the wheel link at each joint_states stamp: turned by its angle about y
        for side, angle in zip(('left', 'right'), m.position):
            q = wheels[(f'{side}_wheel', _stamp(m))]
            assert (q.x, q.z) == (0.0, 0.0)
            assert (q.y, q.w) == pytest.approx((math.sin(angle / 2), math.cos(angle / 2)),
                                               abs=1e-15)  # one formula, one double: ~1 ulp
    # The left wheel only rolls forward: its largest angle is its last, 7.8 m (the sum of
    # v_left * t over the lab's actions, sped up or not) over the 0.05 m radius, 156 rad.
    left = _lab_actions()[:, 0] @ _lab_actions()[:, 2] / radius
    assert left == pytest.approx(156.0, abs=1e-12)
    assert max(abs(m.position[0]) for m in states) == pytest.approx(left, abs=1e-12)


@LAB
def test_the_run_is_on_the_simulated_clock(lab_run: dict[str, Any]) -> None:
    """Each scenario ran on sim_clock: the report says so, the bag's log times are sim time."""
    s = lab_run['report']['scenarios']['locomotion']
    assert s['real_time_factor'] == FACTOR
    # The clock stops at start_delay + the drive (16 s / SPEEDUP) + settle + 0.1 s.
    end = 0.5 + 16.0 / SPEEDUP + 0.5 + 0.1
    assert s['sim_s'] == pytest.approx(end, abs=1e-9)
    assert f'{end:.2f} s of sim time in' in lab_run['markdown']
    bag = Path(s['bag'])
    late = []
    for path in sorted(bag.glob('*.mcap')):
        with path.open('rb') as fh:
            for _, channel, message in make_reader(fh).iter_messages():
                # log times from /clock (a run from 0 s to its end), not the wall clock
                assert 0 <= message.log_time <= round(end * 1e9), channel.topic
                if channel.topic == '/odom':
                    msg = STORE.deserialize_cdr(message.data, 'nav_msgs/msg/Odometry')
                    late.append((message.log_time - _stamp(msg)) / 1e9)
    # Each odometry is logged at the clock the recorder had seen when it was received. It is
    # published once the clock shows its stamp, and sim_clock's gate holds the clock within
    # ODOM_LEAD of the newest odometry (a clock step, the period below, may cross it): so the
    # clock at its receipt is its stamp up to ODOM_LEAD + a step later. (Not much less: in
    # lockstep the sim's tick waits for the driver's commands, so the clock runs ahead.)
    # DDS does not order two writers' samples and the processes share 2 cores with the
    # test's other workers: one odometry can come before the /clock message that caused it,
    # or after later ones; each is within a scheduling allowance (SCHED_S of wall time).
    period = FACTOR / clock_rate(FACTOR)
    assert len(late) == LOCOMOTION_SAMPLES
    assert 0.0 <= float(np.median(late)) <= ODOM_LEAD + period, np.percentile(late, [0, 50, 100])
    assert -SCHED_S * FACTOR <= min(late) and max(late) <= ODOM_LEAD + period + SCHED_S * FACTOR


@LAB
def test_trajectory_in_the_bag_is_the_lab_closed_form(lab_run: dict[str, Any]) -> None:
    loco = _locomotion(lab_run)
    t, fast = loco['t'], loco['fast']
    yaw = np.array([_yaw(q) for q in loco['quats']])
    expected = _lab_pose_at(loco['pose0'], fast, loco['sep'], t)
    assert t[0] < 0.0 < fast[:, 2].sum() < t[-1], 'the bag must cover rest, motion, rest'
    assert_allclose(loco['xy'], expected[:, :2], atol=EXACT, rtol=0)
    assert_allclose(_wrap(yaw - expected[:, 2]), 0.0, atol=EXACT, rtol=0)
    # Sped up or not, the arcs are the lab's: the end pose is the lab table's last row.
    final = _lab_boundaries(loco['pose0'], _lab_actions(), loco['sep'])[-1]
    assert_allclose([*loco['xy'][-1], yaw[-1]], final, atol=EXACT, rtol=0)
    assert_allclose(final, [0.30234, 0.11618, -2.53142], atol=1e-5)


@LAB
def test_locomotion_report_is_recomputed_from_the_bag(lab_run: dict[str, Any]) -> None:
    loco, s = _locomotion(lab_run), lab_run['report']['scenarios']['locomotion']
    t, fast, odom = loco['t'], loco['fast'], loco['odom']
    md = lab_run['markdown']
    assert s['speedup'] == SPEEDUP
    assert_allclose(s['actions'], fast, rtol=0, atol=0)
    assert s['initial_pose'] == loco['pose0'] and s['wheel_separation'] == loco['sep']
    assert_allclose(s['boundary_poses'], _lab_boundaries(loco['pose0'], fast, loco['sep']),
                    rtol=0, atol=SAME)
    # The last pose, as recorded, against the lab's end pose.
    last = odom[-1].pose.pose
    entry = s['final_pose']
    assert entry['measured'][:2] == [last.position.x, last.position.y]
    assert_allclose(entry['measured'][2], _yaw(last.orientation), rtol=0, atol=1e-15)
    assert_allclose(entry['closed_form'], _lab_boundaries(loco['pose0'], fast, loco['sep'])[-1],
                    rtol=0, atol=SAME)
    d = np.subtract(entry['measured'], entry['closed_form'])
    e = entry['error']
    assert_allclose([e['dx'], e['dy'], e['distance'], e['dtheta']],
                    [d[0], d[1], math.hypot(d[0], d[1]), _wrap(d[2])], rtol=1e-12, atol=0)
    assert f'{entry["error"]["distance"]:.3e} m | {entry["error"]["dtheta"]:.3e} rad |' in md
    # The trajectory figures: the same alignment and reference (kinematics.pose_at, as the
    # report says) on the poses read here; yaw decoded as the report's reader decodes it.
    tr = s['trajectory']
    assert tr['t0_ns'] == loco['t0'] and tr['poses'] == len(odom)
    assert tr['commands'] == len(loco['cmds'])
    assert s['final_pose_stamp_s'] == t[-1]
    assert s['at_rest_poses'] == int(np.sum(t >= fast[:, 2].sum()))
    yaw = np.array([se2.quaternion_to_yaw([q.x, q.y, q.z, q.w]) for q in loco['quats']])
    ref = kinematics.pose_at(loco['pose0'], fast, loco['sep'], t)
    position = np.hypot(*(loco['xy'] - ref[:, :2]).T).max()
    heading = np.abs(se2.wrap_angle(yaw - ref[:, 2])).max()
    assert_allclose([tr['max_position_error_m'], tr['max_heading_error_rad']],
                    [position, heading], rtol=1e-9, atol=0)
    assert (f'max position error {position:.3e} m, max heading error {heading:.3e} rad; '
            f'{s["at_rest_poses"]} poses after the last action') in md


# -- sensing --------------------------------------------------------------------------------


def _sensing(lab_run: dict[str, Any]) -> dict[str, Any]:
    msgs = _messages(lab_run['dir'] / 'bags' / 'sensing')
    sim = _params('sensing.yaml', 'diffdrive_sim')
    rep = _params('sensing.yaml', 'scan_replayer')
    laser2odom = _compose(sim['initial_pose'], rep['mount'])
    return {
        'scans': {_stamp(m): m for t, _, m in msgs if t == '/scan'},
        'clouds': [m for t, _, m in msgs if t == '/cloud'],
        'tf': [tr for t, _, m in msgs if t == '/tf' for tr in m.transforms],
        'tf_static': [tr for t, _, m in msgs if t == '/tf_static' for tr in m.transforms],
        'sim': sim, 'rep': rep, 'laser2odom': laser2odom,
    }


def _expected_cloud(laser2odom: np.ndarray, ranges: np.ndarray, angles: np.ndarray,
                    index: np.ndarray) -> np.ndarray:
    """Beam i at range r: (x_l + r cos(theta_l + a_i), y_l + r sin(theta_l + a_i)) in odom."""
    x, y, th = laser2odom
    r, a = ranges[index], angles[index]
    return np.stack([x + r * np.cos(th + a), y + r * np.sin(th + a)], axis=-1)


@LAB
def test_every_cloud_is_the_lab_projection_of_its_scan(lab_run: dict[str, Any]) -> None:
    sens = _sensing(lab_run)
    scans, clouds, rep = sens['scans'], sens['clouds'], sens['rep']
    # The replayer's one row (float32 on the wire) at the configured beam angles; a cloud
    # whose scan went out before the recorder listened is checked against it.
    row = np.loadtxt(ROOT / 'data' / 'laserscan.dat', ndmin=2)
    assert row.shape[0] == 1
    row = row[0].astype(np.float32).astype(float)
    increment = (rep['angle_max'] - rep['angle_min']) / (row.size - 1)
    for s in scans.values():
        assert_array_equal(np.asarray(s.ranges, float), row)
        assert s.header.frame_id == rep['frame_id']
        assert_allclose([s.angle_min, s.angle_increment, s.range_min, s.range_max],
                        [rep['angle_min'], increment, rep['range_min'], rep['range_max']],
                        rtol=0, atol=1e-7)  # float32 fields
    index, angles = _beams(row, rep['angle_min'], increment, rep['range_min'], rep['range_max'])
    # 361 beams (-pi/2 .. pi/2, 0.5 deg apart), every range (0.50 .. 11.32 m, the room's) within
    # [range_min, range_max] = [0.02, 30] m: all valid.
    assert index.size == row.size == 361
    with_scan = 0
    for cloud in clouds:
        stamp = _stamp(cloud)
        s = scans.get(stamp)
        if s is None:
            assert stamp < min(scans), 'only a cloud older than every recorded scan has none'
            ranges, own_index, own_angles = row, index, angles
        else:
            with_scan += 1
            ranges = np.asarray(s.ranges, float)
            own_index, own_angles = _beams(ranges, s.angle_min, s.angle_increment,
                                           s.range_min, s.range_max)
        xy, cloud_index = _cloud_xy_index(cloud)
        assert cloud.header.frame_id == 'odom'
        assert_array_equal(cloud_index, own_index)
        assert_allclose(xy, _expected_cloud(sens['laser2odom'], ranges, own_angles, own_index),
                        atol=FLOAT32_M, rtol=0)
    # The demo counted min_clouds clouds once the recorder listened to /scan and /cloud. At
    # least: it pauses the clock when it has seen them, on the wall clock; more may come.
    assert with_scan >= _params('sensing.yaml', 'lab_scenario')['min_clouds']


@LAB
def test_sensing_report_is_recomputed_from_the_bag(lab_run: dict[str, Any]) -> None:
    sens, s = _sensing(lab_run), lab_run['report']['scenarios']['sensing']
    md = lab_run['markdown']
    scans, sim, rep = sens['scans'], sens['sim'], sens['rep']
    # The scan the report looked at: the latest one that has its cloud in the bag.
    stamp = max(st for st in scans if any(_stamp(c) == st for c in sens['clouds']))
    scan = scans[stamp]
    cloud = next(c for c in reversed(sens['clouds']) if _stamp(c) == stamp)
    ranges = np.asarray(scan.ranges, float)
    index, angles = _beams(ranges, scan.angle_min, scan.angle_increment, scan.range_min,
                           scan.range_max)
    xy, _ = _cloud_xy_index(cloud)
    expected = _expected_cloud(sens['laser2odom'], ranges, angles, index)
    assert s['scan_stamp_ns'] == stamp
    assert s['beams'] == ranges.size and s['valid_beams'] == index.size
    assert s['cloud']['points'] == xy.shape[0] == index.size
    assert s['cloud']['frame_id'] == 'odom'
    max_error = float(np.max(np.abs(xy - expected)))
    assert max_error > 0.0  # float32 on the wire: not a single point is exact
    assert_allclose(s['cloud']['max_error_m'], max_error, rtol=0, atol=SAME)
    assert f'= {s["cloud"]["max_error_m"]:.3e} m.' in md
    # The robot and the laser as the bag's frames put them: the robot stands still, so every
    # odom -> base_link sample is one pose; the mount comes from /tf_static.
    base = [tr.transform for tr in sens['tf']
            if (tr.header.frame_id, tr.child_frame_id) == ('odom', rep['base_frame'])]
    mount = [tr.transform for tr in sens['tf_static']
             if (tr.header.frame_id, tr.child_frame_id) == (rep['base_frame'], rep['frame_id'])]
    # Not a fixed count: 50 Hz until the demo paused the clock, on the wall clock (min_clouds).
    assert len(base) > 10 and len(mount) == 1
    base_poses = np.array([[b.translation.x, b.translation.y, _yaw(b.rotation)] for b in base])
    assert_array_equal(base_poses, np.repeat(base_poses[:1], len(base_poses), axis=0))
    mount_pose = [mount[0].translation.x, mount[0].translation.y, _yaw(mount[0].rotation)]
    cases = [(s['robot_pose'], base_poses[0], sim['initial_pose']),
             (s['laser_pose'], _compose(base_poses[0], mount_pose), sens['laser2odom'])]
    for entry, measured, closed_form in cases:
        assert_allclose(entry['measured'], measured, rtol=0, atol=SAME)
        assert_allclose(entry['closed_form'], closed_form, rtol=0, atol=SAME)
        d = np.subtract(entry['measured'], entry['closed_form'])
        assert_allclose([entry['error']['distance'], entry['error']['dtheta']],
                        [math.hypot(d[0], d[1]), _wrap(d[2])], rtol=0, atol=1e-15)
        assert_allclose(measured, closed_form, rtol=0, atol=SAME)


# -- survey ---------------------------------------------------------------------------------


ROOM = load_room(ROOT / 'data' / 'room.yaml').segments
"""(K, 2, 2) the room laser_sim scans (the input of the scenario, not a result)."""
GOAL = 1e-5
"""m: every recorded cloud point (noise off) within this of a room segment."""


def _wall_distance(points: np.ndarray) -> np.ndarray:
    """(M,) distance of each point to the nearest room segment: the foot clipped to each."""
    best = np.full(points.shape[0], np.inf)
    for (ax, ay), (bx, by) in ROOM.tolist():
        ex, ey = bx - ax, by - ay
        s = np.clip(((points[:, 0] - ax) * ex + (points[:, 1] - ay) * ey) / (ex * ex + ey * ey),
                    0.0, 1.0)
        best = np.minimum(best, np.hypot(points[:, 0] - ax - s * ex, points[:, 1] - ay - s * ey))
    return best


def _ray_ranges(x: np.ndarray, y: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """(N,) first hit of each ray among the room's segments, Cramer's rule (inf: none)."""
    dx, dy = np.cos(heading), np.sin(heading)
    best = np.full(x.size, np.inf)
    for (ax, ay), (bx, by) in ROOM.tolist():
        ex, ey = bx - ax, by - ay
        det = -dx * ey + dy * ex
        rx, ry = ax - x, ay - y
        with np.errstate(divide='ignore', invalid='ignore'):
            t = (-rx * ey + ry * ex) / det
            u = (dx * ry - dy * rx) / det
        hit = (np.abs(det) > 1e-14) & (t > 0.0) & (u >= 0.0) & (u <= 1.0)
        best = np.where(hit & (t < best), t, best)
    return best


def _stats(d: np.ndarray) -> dict[str, float]:
    return {'points': d.size, 'max_m': float(d.max()), 'p99_m': float(np.percentile(d, 99.0)),
            'mean_m': float(d.mean())}


def _survey(lab_run: dict[str, Any]) -> dict[str, Any]:
    msgs = _messages(lab_run['dir'] / 'bags' / 'survey')
    tf = sorted(((_stamp(tr), tr.transform) for t, _, m in msgs if t == '/tf'
                 for tr in m.transforms
                 if (tr.header.frame_id, tr.child_frame_id) == ('odom', 'base_link')),
                key=lambda st: st[0])
    mount = next(tr.transform for t, _, m in msgs if t == '/tf_static' for tr in m.transforms
                 if (tr.header.frame_id, tr.child_frame_id) == ('base_link', 'laser'))
    doc = yaml.safe_load((CONFIG / 'survey_actions.yaml').read_text())
    actions = np.array(doc['drive_script']['ros__parameters']['actions'], dtype=float)
    odom = sorted((m for t, _, m in msgs if t == '/odom'), key=_stamp)
    return {
        'scans': {_stamp(m): m for t, _, m in msgs if t == '/scan'},
        'clouds': [m for t, _, m in msgs if t == '/cloud'],
        'tf_stamps': np.array([st for st, _ in tf]),
        'tf_poses': np.array([[tr.translation.x, tr.translation.y, _yaw(tr.rotation)]
                              for _, tr in tf]),
        'mount': (mount.translation.x, mount.translation.y, _yaw(mount.rotation)),
        't0': min(_stamp(m) for t, _, m in msgs if t == '/wheel_cmd'),
        'odom_stamps': np.array([_stamp(m) for m in odom]),
        'odom_xy': np.array([[m.pose.pose.position.x, m.pose.pose.position.y] for m in odom]),
        'fast': actions * [SPEEDUP, SPEEDUP, 1.0 / SPEEDUP],
        'pose0': _params('survey.yaml', 'diffdrive_sim')['initial_pose'],
        'sep': _params('robot.yaml', 'diffdrive_sim')['wheel_separation'],
    }


def _beam_times(scan: Any) -> np.ndarray:
    """Beam i at stamp + round(i * time_increment * 1e9) ns (the ns product, then rounded)."""
    i = np.arange(len(scan.ranges), dtype=float)
    return _stamp(scan) + np.rint(i * (scan.time_increment * 1e9)).astype(np.int64)


def _laser_at(base: np.ndarray, mount: tuple[float, float, float]) -> np.ndarray:
    """(N, 3) laser poses from (N, 3) base poses and the mount, composed by hand."""
    mx, my, mth = mount
    c, s = np.cos(base[:, 2]), np.sin(base[:, 2])
    return np.stack([base[:, 0] + c * mx - s * my, base[:, 1] + s * mx + c * my,
                     base[:, 2] + mth], axis=-1)


def _chord(stamps: np.ndarray, poses: np.ndarray, t: np.ndarray) -> np.ndarray:
    """tf2's rule at each ``t``: x, y along the chord, yaw along the shorter turn."""
    j = np.searchsorted(stamps, t, side='right') - 1
    j = np.minimum(j, stamps.size - 2)
    f = (t - stamps[j]) / (stamps[j + 1] - stamps[j])
    a, b = poses[j], poses[j + 1]
    turn = _wrap(b[:, 2] - a[:, 2])
    return np.stack([a[:, 0] + f * (b[:, 0] - a[:, 0]), a[:, 1] + f * (b[:, 1] - a[:, 1]),
                     a[:, 2] + f * turn], axis=-1)


@LAB
def test_survey_clouds_lie_on_the_walls_and_the_report_is_the_bags(
        lab_run: dict[str, Any]) -> None:
    sv, s = _survey(lab_run), lab_run['report']['scenarios']['survey']['survey']
    md = lab_run['markdown']
    scans, clouds = sv['scans'], sv['clouds']
    # Scan k is stamped k / 10 s and cast once the poses cover its last beam, k / 10 + 360 / 3610
    # s; the clock ends at 0.5 + 11 s / SPEEDUP + 1.5 + 0.1 = 4.85 s, the last pose at 4.84 s
    # (50 Hz): k = 1..47, a cloud each.
    assert len(scans) == len(clouds) == 47
    assert s['clouds'] == len(clouds) and s['scans'] == len(scans)
    assert s['noise'] == {'range_noise_stddev': 0.0, 'dropout_probability': 0.0}
    # The clouds as recorded: every point of every scan on a wall, while the robot drove.
    recorded = _wall_distance(np.concatenate([_cloud_xy_index(c)[0] for c in clouds]))
    assert recorded.max() <= GOAL
    want = _stats(recorded)
    assert s['distance']['recorded']['points'] == want['points']
    for key in ('max_m', 'p99_m', 'mean_m'):
        assert_allclose(s['distance']['recorded'][key], want[key], rtol=0, atol=1e-13)
    assert s['goal_met'] is True and 'a segment: met.' in md
    moving = [c for c in clouds if sv['t0'] <= _stamp(c) <= sv['t0'] + sv['fast'][:, 2].sum()
              * 1e9]
    assert len(moving) == 28  # stamped k / 10 s within [0.5, 0.5 + 11 s / SPEEDUP]: k = 5..32
    # The scans re-projected with tf2's rule, written here: farther off, by the chord error.
    stamps, poses = sv['tf_stamps'], sv['tf_poses']
    linear, used = [], 0
    with_cloud = {_stamp(c) for c in clouds}
    for stamp, scan in scans.items():
        if stamp not in with_cloud:
            continue
        t = _beam_times(scan)
        if t.min() < stamps[0] or t.max() > stamps[-1]:
            continue
        used += 1
        ranges = np.asarray(scan.ranges, float)
        index, angles = _beams(ranges, scan.angle_min, scan.angle_increment, scan.range_min,
                               scan.range_max)
        laser = _laser_at(_chord(stamps, poses, t[index]), sv['mount'])
        r, a = ranges[index], angles[index]
        linear.append(np.stack([laser[:, 0] + r * np.cos(laser[:, 2] + a),
                                laser[:, 1] + r * np.sin(laser[:, 2] + a)], axis=-1))
    assert used == s['reprojected_scans'] - s['not_covered']['linear']
    want = _stats(_wall_distance(np.concatenate(linear)))
    assert s['distance']['linear']['points'] == want['points']
    for key in ('max_m', 'p99_m', 'mean_m'):
        assert_allclose(s['distance']['linear'][key], want[key], rtol=0, atol=1e-10)
    ratio = s['distance']['linear']['max_m'] / s['distance']['recorded']['max_m']
    assert_allclose(s['ratio_linear_to_recorded']['max_m'], ratio, rtol=1e-12)
    assert ratio > 10.0  # at 4 m/s and 6.4 rad/s the chord is ~1e-3 m off the arc
    assert s['distance']['arc']['max_m'] <= GOAL
    for key, label in (('recorded', 'as recorded'), ('linear', 're-projected, linear rule')):
        e = s['distance'][key]
        assert f'{label}' in md and f'| {e["points"]} | {e["max_m"]:.3e} m | ' in md
    # Each scan against the closed-form robot, every beam from its true pose (written here).
    truth, fast, t0 = s['truth'], sv['fast'], sv['t0']
    assert truth['t0_ns'] == t0
    changes = t0 + np.rint(np.concatenate([[0.0], np.cumsum(fast[:, 2])]) * 1e9)
    tick = int(np.median(np.diff(sv['odom_stamps'])))
    worst, across = [], []
    for scan in scans.values():
        t = _beam_times(scan)
        base = _lab_pose_at(sv['pose0'], fast, sv['sep'], (t - t0) / 1e9)
        laser = _laser_at(base, sv['mount'])
        angles = scan.angle_min + np.arange(t.size) * scan.angle_increment
        exact = _ray_ranges(laser[:, 0], laser[:, 1], laser[:, 2] + angles)
        sent = exact.astype(np.float32).astype(float)
        sent[(sent > scan.range_max) | (sent < scan.range_min)] = np.nan
        got = np.asarray(scan.ranges, float)
        both = np.isfinite(sent) & np.isfinite(got)
        worst.append(np.max(np.abs(got[both] - sent[both]), initial=0.0))
        across.append(bool(np.any((changes > t.min() - tick) & (changes < t.max() + tick))))
    worst, across = np.array(worst), np.array(across)
    off = worst > GOAL
    assert truth['scans'] == len(scans) and truth['pose_sample_ns'] == tick
    assert truth['scans_across_a_change'] == int(across.sum())
    assert truth['scans_off'] == int(off.sum())
    assert truth['scans_off_across_a_change'] == int((off & across).sum())
    assert_allclose(truth['max_range_error_m'], worst.max(), rtol=0, atol=1e-6)
    # Away from the changes of wheel speed every scan is the true robot's view; across one
    # too once the simulator samples its pose at every change (a /tf stamp at each).
    assert truth['max_range_error_elsewhere_m'] <= GOAL and not np.any(off & ~across)
    if set(changes.astype(np.int64).tolist()) <= set(stamps.tolist()):
        assert truth['scans_off'] == 0
    # The route stays inside the room, clear of every wall and box.
    traj = s['trajectory']
    assert traj['inside'] is True and traj['poses'] == len(sv['odom_xy'])
    assert_allclose(traj['min_clearance_base_m'], _wall_distance(sv['odom_xy']).min(),
                    rtol=0, atol=1e-12)
    assert traj['min_clearance_base_m'] > 1.0


@LAB
def test_survey_map_is_the_bags_and_scores_on_the_room(lab_run: dict[str, Any]) -> None:
    """The report's map entry against the bag's last /map, scored here.

    Precision, and the recall over the cells of the true hit points: each beam of each scan
    the map holds, ray-cast in the room from the closed-form robot at the beam's time.
    """
    msgs = _messages(lab_run['dir'] / 'bags' / 'survey')
    maps = sorted((m for t, _, m in msgs if t == '/map'), key=_stamp)
    m = lab_run['report']['scenarios']['survey']['map']
    last = maps[-1]
    info = last.info
    assert (m['maps'], m['width'], m['height']) == (len(maps), info.width, info.height)
    assert (m['resolution'], m['stamp_ns'], m['frame_id']) == (
        info.resolution, _stamp(last), last.header.frame_id)
    assert last.header.frame_id == 'odom' and abs(info.resolution - 0.05) < 1e-7  # float32
    values = np.asarray(last.data, dtype=np.int8).reshape(info.height, info.width)
    res, ox, oy = info.resolution, info.origin.position.x, info.origin.position.y
    j, i = np.nonzero(values > 50)
    centres = np.stack([ox + (i + 0.5) * res, oy + (j + 0.5) * res], axis=-1)
    assert_allclose(m['precision'], np.mean(_wall_distance(centres) <= res), rtol=0,
                    atol=1e-12)
    sv = _survey(lab_run)
    hits = []
    for scan in sv['scans'].values():
        if _stamp(scan) > _stamp(last):
            continue
        t = _beam_times(scan)
        laser = _laser_at(_lab_pose_at(sv['pose0'], sv['fast'], sv['sep'], (t - sv['t0']) / 1e9),
                          sv['mount'])
        heading = laser[:, 2] + scan.angle_min + np.arange(t.size) * scan.angle_increment
        r = _ray_ranges(laser[:, 0], laser[:, 1], heading)
        ok = np.isfinite(r) & (r >= scan.range_min) & (r <= scan.range_max)
        hits.append(np.stack([laser[ok, 0] + r[ok] * np.cos(heading[ok]),
                              laser[ok, 1] + r[ok] * np.sin(heading[ok])], axis=-1))
    cells = np.unique(np.floor((np.concatenate(hits) - [ox, oy]) / res).astype(int), axis=0)
    inside = ((cells[:, 0] >= 0) & (cells[:, 0] < info.width) & (cells[:, 1] >= 0)
              & (cells[:, 1] < info.height))
    cells = cells[inside]
    recall = np.mean(values[cells[:, 1], cells[:, 0]] > 50)
    # A hit point within rounding of a cell border may fall in either cell: a few cells of
    # over a thousand.
    assert abs(m['hit_cells'] - len(cells)) <= 3
    assert abs(m['recall_hits'] - recall) <= 3 / len(cells)
    assert m['goals_met'] is (m['precision'] >= 0.98 and m['recall_hits'] >= 0.95)
    assert m['rebuilt']['noise_off']['cells_differing'] == 0
    assert f'| recorded `/map` (laser noise off) | {m["precision"]:.4f} |' in lab_run['markdown']


@LAB
def test_plot_bag_renders_a_demo_bag_again(lab_run: dict[str, Any], tmp_path: Path) -> None:
    bag = lab_run['dir'] / 'bags' / 'sensing'
    assert plot_bag.main([str(bag), '-o', str(tmp_path)]) == 0
    assert {p.name for p in tmp_path.iterdir()} == {'scan_laser.png', 'positions.png',
                                                     'scan_global.png'}
    survey = lab_run['dir'] / 'bags' / 'survey'
    assert plot_bag.main([str(survey), '-o', str(tmp_path / 's'), '--room',
                          str(ROOT / 'data' / 'room.yaml'), '--max-frames', '4']) == 0
    assert {'clouds.png', 'motion.gif'} <= {p.name for p in (tmp_path / 's').iterdir()}


# -- several robots: lab_demo --robots 2 (locomotion only, 16x) ---------------------------------


FLEET_SPEEDUP = 16.0
ROBOT_NAMES = ['robot1', 'robot2']


@pytest.fixture(scope='session')
def fleet_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    run_dir = tmp_path_factory.mktemp('fleet') / 'run'
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    proc = subprocess.run(
        [sys.executable, '-m', 'planar_robot.lab.demo', '--out', str(run_dir), '--scenario',
         'locomotion', '--robots', '2', '--locomotion-speedup', str(FLEET_SPEEDUP),
         '--real-time-factor', str(FACTOR),
         '--max-frames', '4'], env=env, capture_output=True, text=True, timeout=DEMO_TIMEOUT)
    assert proc.returncode == 0, f'demo failed:\n{proc.stdout}\n{proc.stderr}'
    return {'dir': run_dir, 'stdout': proc.stdout,
            'report': json.loads((run_dir / 'report.json').read_text()),
            'markdown': (run_dir / 'report.md').read_text(),
            'msgs': _messages(run_dir / 'bags' / 'locomotion')}


def _fleet() -> dict[str, tuple[list[float], np.ndarray]]:
    """Each robot's start pose and actions, as the README says.

    robot1 at the scenario's pose with its actions; robot2 1 m to its left, wheels swapped.
    """
    x, y, th = _params('locomotion.yaml', 'diffdrive_sim')['initial_pose']
    fast = _lab_actions() * [FLEET_SPEEDUP, FLEET_SPEEDUP, 1.0 / FLEET_SPEEDUP]
    return {'robot1': ([x, y, th], fast),
            'robot2': ([x - math.sin(th), y + math.cos(th), th], fast[:, [1, 0, 2]])}


@FLEET
def test_two_robots_share_one_bag_with_their_own_topics_and_frames(
        fleet_run: dict[str, Any]) -> None:
    msgs = fleet_run['msgs']
    topics = {t for t, _, _ in msgs}
    for name in ROBOT_NAMES:
        assert {f'/{name}/odom', f'/{name}/wheel_cmd', f'/{name}/joint_states'} <= topics
    assert '/tf' in topics and not {'/odom', '/wheel_cmd', '/joint_states'} & topics
    links = {(tr.header.frame_id, tr.child_frame_id)
             for t, _, m in msgs if t == '/tf' for tr in m.transforms}
    assert links == {(f'{n}/{parent}', f'{n}/{child}') for n in ROBOT_NAMES
                     for parent, child in (('odom', 'base_link'), ('base_link', 'left_wheel'),
                                           ('base_link', 'right_wheel'))}
    for name in ROBOT_NAMES:  # each robot's model in its namespace, its links prefixed
        (description,) = [m for t, _, m in msgs if t == f'/{name}/robot_description']
        robot = URDF.from_xml_string(description.data)
        assert sorted(link.name for link in robot.links) == sorted(
            f'{name}/{link}' for link in ('base_link', 'left_wheel', 'right_wheel', 'laser'))
    for name in ROBOT_NAMES:
        odom = [m for t, _, m in msgs if t == f'/{name}/odom']
        assert {(m.header.frame_id, m.child_frame_id) for m in odom} == {
            (f'{name}/odom', f'{name}/base_link')}
    # Each drove its own actions: robot2's wheel commands are robot1's, wheels swapped.
    first = {n: next(m for t, _, m in msgs if t == f'/{n}/wheel_cmd') for n in ROBOT_NAMES}
    assert list(first['robot1'].name) == list(first['robot2'].name)
    assert_allclose(first['robot2'].velocity, first['robot1'].velocity[::-1], rtol=0, atol=0)
    assert first['robot1'].velocity[0] != first['robot1'].velocity[1]
    assert fleet_run['report']['scenarios']['locomotion']['counts'] == dict(
        Counter(t for t, _, _ in msgs))


@pytest.mark.parametrize('name', ROBOT_NAMES)
@FLEET
def test_each_robot_ends_at_its_own_closed_form(fleet_run: dict[str, Any], name: str) -> None:
    msgs, pose0, actions = fleet_run['msgs'], *_fleet()[name]
    sep = _params('robot.yaml', 'diffdrive_sim')['wheel_separation']
    odom = sorted((m for t, _, m in msgs if t == f'/{name}/odom'), key=_stamp)
    t0 = min(_stamp(m) for t, _, m in msgs if t == f'/{name}/wheel_cmd')
    t = (np.array([_stamp(m) for m in odom]) - t0) / 1e9
    xy = np.array([[m.pose.pose.position.x, m.pose.pose.position.y] for m in odom])
    yaw = np.array([_yaw(m.pose.pose.orientation) for m in odom])
    assert t[0] < 0.0 < actions[:, 2].sum() < t[-1], 'the bag must cover rest, motion, rest'
    expected = _lab_pose_at(pose0, actions, sep, t)
    assert_allclose(xy, expected[:, :2], atol=EXACT, rtol=0)
    assert_allclose(_wrap(yaw - expected[:, 2]), 0.0, atol=EXACT, rtol=0)
    final = _lab_boundaries(pose0, actions, sep)[-1]
    assert_allclose([*xy[-1], yaw[-1]], final, atol=EXACT, rtol=0)
    # The report's entry for this robot: its namespace, pose, actions and final pose.
    entry = fleet_run['report']['scenarios']['locomotion']['robots'][name]
    assert (entry['namespace'], entry['frame_prefix']) == (f'/{name}', f'{name}/')
    assert_allclose(entry['initial_pose'], pose0, rtol=0, atol=0)
    assert entry['mirrored'] == (name == 'robot2')
    assert_allclose(entry['actions'], actions, rtol=0, atol=0)
    fp = entry['final_pose']
    last = odom[-1].pose.pose
    assert fp['measured'][:2] == [last.position.x, last.position.y]
    assert_allclose(fp['closed_form'], final, rtol=0, atol=SAME)
    assert fp['error']['distance'] <= EXACT and abs(fp['error']['dtheta']) <= EXACT
    assert entry['trajectory']['t0_ns'] == t0 and entry['trajectory']['poses'] == len(odom)
    assert (f'locomotion/{name}: final pose {report.fmt_pose(fp["measured"])}, closed form '
            f'{report.fmt_pose(fp["closed_form"])}') in fleet_run['stdout']
    assert f'### {name}' in fleet_run['markdown']


@FLEET
def test_two_robots_figures_each_and_all(fleet_run: dict[str, Any]) -> None:
    s = fleet_run['report']['scenarios']['locomotion']
    assert set(s['figures']) == {'trajectories'}
    figs = [Path(s['figures']['trajectories'])]
    for name in ROBOT_NAMES:
        entry = s['robots'][name]['figures']
        assert set(entry) == {'trajectory', 'motion'}
        assert {Path(p).name for p in entry.values()} == {f'{name}_trajectory.png',
                                                           f'{name}_motion.gif'}
        figs += [Path(p) for p in entry.values()]
    assert figs[0].name == 'trajectories.png'
    for path in figs:
        assert path.parent == fleet_run['dir'] / 'figures'
        assert f'`figures/{path.name}`' in fleet_run['markdown']
        with Image.open(path) as im:
            pixels = np.asarray(im.convert('RGB'))
        assert len(np.unique(pixels.reshape(-1, 3), axis=0)) > 20, f'{path.name} looks blank'


# -- live: lab_demo --live ---------------------------------------------------------------------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


def test_live_demo_serves_the_graph_to_a_foxglove_client(tmp_path: Path) -> None:
    port, run_dir = _free_port(), tmp_path / 'run'
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    proc = subprocess.Popen(
        [sys.executable, '-m', 'planar_robot.lab.demo', '--out', str(run_dir), '--scenario',
         'locomotion', '--locomotion-speedup', str(FLEET_SPEEDUP), '--max-frames', '2',
         '--live', '--live-port', str(port)],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    stdout = proc.stdout
    assert stdout is not None
    reader = threading.Thread(target=lambda: lines.extend(iter(stdout.readline, '')),
                              daemon=True)
    reader.start()
    url = f'ws://127.0.0.1:{port}'
    try:
        wait_for(lambda: any(f'open Foxglove -> {url}' in line for line in lines)
                 or proc.poll() is not None, DEMO_TIMEOUT)
        assert proc.poll() is None, ''.join(lines)
        with FoxgloveClient(url) as client:
            channel = client.channel('/odom')
            assert channel['schemaName'] == 'nav_msgs/msg/Odometry'
            client.subscribe(channel['id'])
            client.wait(lambda: len(client.received('/odom')) >= 10, 30.0)
            received = client.received('/odom')
        assert proc.wait(DEMO_TIMEOUT) == 0, ''.join(lines)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(5.0)
    out = ''.join(lines)
    assert 'foxglove_layout.json' in out
    # What the viewer got is what DDS carried: the bag's own bytes for the same stamps.
    bag: dict[int, bytes] = {}
    for path in sorted((run_dir / 'bags' / 'locomotion').glob('*.mcap')):
        with path.open('rb') as fh:
            for _, _, message in make_reader(fh).iter_messages(topics=['/odom']):
                bag[_stamp(STORE.deserialize_cdr(message.data, 'nav_msgs/msg/Odometry'))] = (
                    message.data)
    decoded = [(decode_with_schema(channel, m.data), m.data) for m in received]
    assert {(o.header.frame_id, o.child_frame_id) for o, _ in decoded} == {('odom', 'base_link')}
    shared = [(o, raw) for o, raw in decoded if _stamp(o) in bag]
    assert shared, 'no message the viewer got is in the bag'
    assert all(bag[_stamp(o)] == raw for o, raw in shared)
    # The server's wheel_cmd subscription took nothing from the bag: the closed form still holds.
    final = json.loads((run_dir / 'report.json').read_text())['scenarios']['locomotion'][
        'final_pose']
    assert final['error']['distance'] <= EXACT and abs(final['error']['dtheta']) <= EXACT
    assert 'serving /odom' in (run_dir / 'logs' / 'locomotion' / 'foxglove_server.log').read_text()


def test_live_port_in_use_exits_2_before_anything_starts(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert demo.main(['--live', '--live-port', str(port), '--out',
                          str(tmp_path / 'run')]) == 2
    assert capsys.readouterr().err == (
        f'lab_demo: error: --live-port {port} is in use on 127.0.0.1 (another foxglove_server '
        'or foxglove_bridge?); choose another with --live-port N\n')
    assert not (tmp_path / 'run').exists()


@pytest.mark.parametrize(('argv', 'needle'), [
    (['--robots', '0'], '--robots must be in 1..8, got 0'),
    (['--robots', '9'], '--robots must be in 1..8, got 9'),
    (['--live', '--live-port', '0'], '--live-port must be in 1..65535, got 0'),
    (['--locomotion-speedup', '0'], '--locomotion-speedup must be in (0, 16]'),
    (['--real-time-factor', '-1'], '--real-time-factor must be in [0, 1000]'),
    (['--real-time-factor', 'inf'], '--real-time-factor must be in [0, 1000]'),
    (['--locomotion-speedup', 'nan'], '--locomotion-speedup must be in (0, 16]'),
    (['--max-frames', '1'], '--max-frames must be >= 2'),
    (['--scenario', 'nope'],
     "--scenario must be one of sensing, locomotion, survey, localization, all, got 'nope'"),
])
def test_bad_options_exit_2(argv: list[str], needle: str, tmp_path: Path,
                            capsys: pytest.CaptureFixture[str]) -> None:
    assert demo.main([*argv, '--out', str(tmp_path / 'run')]) == 2
    assert f'lab_demo: error: {needle}' in capsys.readouterr().err
    assert not (tmp_path / 'run').exists()


def test_monitor_is_a_context_manager() -> None:
    with claim_domain_id() as did:
        monitor = Monitor(did)
        with pytest.raises(RuntimeError, match='not open'):
            monitor.now_ns()
        with monitor as m:
            assert m is monitor and m.now_ns() > 0
            m.spin(0.0)
            assert m.subscribed_topics('bag_record', ['/odom']) == set()
        with pytest.raises(RuntimeError, match='not open'):
            monitor.spin(0.0)
        monitor.close()  # a second close does nothing


# -- localization ---------------------------------------------------------------------------


def _pose_of(msg: Any) -> np.ndarray:
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    return np.array([p.x, p.y, _yaw(q)])


@LAB
def test_localization_is_the_bags_against_ground_truth(lab_run: dict[str, Any]) -> None:
    """The localized base against ground truth, from the bag by hand; the goals at 4x speed.

    Every map -> odom link on /tf, composed with /odom at its stamp, against /ground_truth
    at that stamp (the scans' 10 Hz grid is on the odometry's 50 Hz grid: no interpolation).
    """
    msgs = _messages(lab_run['dir'] / 'bags' / 'localization')
    odom = {_stamp(m): _pose_of(m) for t, _, m in msgs if t == '/odom'}
    truth = {_stamp(m): _pose_of(m) for t, _, m in msgs if t == '/ground_truth'}
    links = {}
    for t, _, m in msgs:
        if t == '/tf':
            for link in m.transforms:
                if (link.header.frame_id, link.child_frame_id) == ('map', 'odom'):
                    r = link.transform.rotation
                    links[_stamp(link)] = np.array([link.transform.translation.x,
                                                    link.transform.translation.y, _yaw(r)])
    # One link per scan: scan k (k / 10 s) is cast once the true poses cover its last beam, k /
    # 10 + 360 / 3610 s; the clock ends at 0.5 + 11 s / SPEEDUP + 0.5 + 0.1 = 3.85 s, the last
    # pose at 3.84 s (50 Hz): k = 1..37.
    assert len(links) == 37 and set(links) <= set(odom) and set(links) <= set(truth)
    errors = []
    for stamp, odom2map in sorted(links.items()):
        base = _compose(odom2map, odom[stamp])
        e = base - truth[stamp]
        errors.append((math.hypot(e[0], e[1]), abs(math.degrees(float(_wrap(e[2]))))))
    err = np.array(errors)
    loc = lab_run['report']['scenarios']['localization']['localization']
    assert loc['localized']['samples'] == len(links)
    assert loc['localized']['rms_m'] == pytest.approx(float(np.sqrt(np.mean(err[:, 0] ** 2))),
                                                      abs=SAME)
    assert loc['localized']['max_m'] == pytest.approx(float(err[:, 0].max()), abs=SAME)
    assert loc['localized']['max_deg'] == pytest.approx(float(err[:, 1].max()), abs=1e-9)
    drift = max(math.hypot(*(odom[k][:2] - truth[k][:2])) for k in odom if k in truth)
    assert loc['dead_reckoning']['max_m'] == pytest.approx(drift, abs=SAME)
    assert drift >= 0.3                              # there was something to correct
    assert err[:, 0].max() <= 0.05 and err[:, 1].max() <= 1.5
    assert np.sqrt(np.mean(err[:, 0] ** 2)) <= 0.02 and np.sqrt(np.mean(err[:, 1] ** 2)) <= 0.5
    assert loc['met'] is True and 'localization: localized RMS' in lab_run['stdout']
