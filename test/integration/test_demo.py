"""The lab end to end: ``lab_demo`` on the live nodes, checked from its bags.

One demo run (both scenarios, locomotion sped up 4x: the same arcs in 4 s) is shared by the
tests of this module. Every expectation is computed here, independently of the demo: the
bags are read with the mcap library and rosbags' CDR deserializer (not ``bagdata``), the
closed form with ``kinematics`` from the config files' numbers.
"""

from __future__ import annotations

from collections import Counter
import json
import os
from pathlib import Path
import subprocess
import sys
from typing import Any

from mcap.reader import make_reader
import numpy as np
from numpy.testing import assert_allclose
from PIL import Image
import pytest
from rosbags.typesys import Stores, get_typestore
import yaml

from planar_robot import kinematics, scan, se2
from planar_robot.lab import demo, plot_bag

SPEEDUP = 4.0
MAX_FRAMES = 12
DEMO_TIMEOUT = 150.0
# drive_script stamps every command on the schedule and diffdrive_sim integrates exact arcs
# between command stamps: the recorded odometry is the closed form up to float rounding and
# the integer-nanosecond stamps (< 1e-8 m here). 1e-6 m / 1e-6 rad still fails for any
# timing slip: one 20 ms odom tick of misalignment is > 1e-2 m at these speeds.
EXACT_M = 1e-6
EXACT_RAD = 1e-6
# Cloud points travel as float32 (x, y up to ~10 m): 10 m * 2^-24 ~ 6e-7 m per coordinate.
FLOAT32_M = 2e-6
STORE = get_typestore(Stores.ROS2_JAZZY)
CONFIG = Path(__file__).resolve().parents[2] / 'config'


@pytest.fixture(scope='module')
def lab_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    run_dir = tmp_path_factory.mktemp('lab') / 'run'
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    proc = subprocess.run(
        [sys.executable, '-m', 'planar_robot.lab.demo', '--out', str(run_dir),
         '--locomotion-speedup', str(SPEEDUP), '--max-frames', str(MAX_FRAMES)],
        env=env, capture_output=True, text=True, timeout=DEMO_TIMEOUT)
    assert proc.returncode == 0, f'demo failed:\n{proc.stdout}\n{proc.stderr}'
    report = json.loads((run_dir / 'report.json').read_text())
    return {'dir': run_dir, 'stdout': proc.stdout, 'report': report,
            'markdown': (run_dir / 'report.md').read_text()}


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
    return float(se2.quaternion_to_yaw([q.x, q.y, q.z, q.w]))


def _params(name: str, node: str) -> dict[str, Any]:
    doc = yaml.safe_load((CONFIG / name).read_text())
    return {**doc.get('/**', {}).get('ros__parameters', {}),
            **doc.get(node, {}).get('ros__parameters', {})}


def test_demo_says_where_everything_is(lab_run: dict[str, Any]) -> None:
    out, run_dir = lab_run['stdout'], lab_run['dir']
    for name in ('sensing', 'locomotion'):
        bag = run_dir / 'bags' / name
        assert (bag / 'metadata.yaml').is_file() and list(bag.glob('*.mcap'))
        assert f'bag {bag}' in out
        assert f'{name}: reading {bag} back' in out
    assert f'report: {run_dir / "report.md"}' in out
    assert 'ROS_DOMAIN_ID=' in out
    ids = {s['domain_id'] for s in lab_run['report']['scenarios'].values()}
    assert len(ids) == 2 and ids <= set(range(1, 101))


def test_figures_are_rendered_and_not_empty(lab_run: dict[str, Any]) -> None:
    figs = {k: Path(v) for s in lab_run['report']['scenarios'].values()
            for k, v in s['figures'].items()}
    assert set(figs) == {'scan_laser', 'positions', 'scan_global', 'trajectory', 'motion'}
    for name, path in figs.items():
        assert path.parent == lab_run['dir'] / 'figures'
        assert f'`figures/{path.name}`' in lab_run['markdown']
        with Image.open(path) as im:
            if name == 'motion':
                assert im.format == 'GIF' and im.n_frames == MAX_FRAMES
            else:
                assert im.format == 'PNG'
            pixels = np.asarray(im.convert('RGB'))
        assert pixels.shape[0] >= 300 and pixels.shape[1] >= 300
        assert len(np.unique(pixels.reshape(-1, 3), axis=0)) > 20, f'{name} looks blank'


def test_trajectory_in_the_bag_is_the_closed_form(lab_run: dict[str, Any]) -> None:
    msgs = _messages(lab_run['dir'] / 'bags' / 'locomotion')
    odom = [m for t, _, m in msgs if t == '/odom']
    cmds = [m for t, _, m in msgs if t == '/wheel_cmd']
    assert len(odom) > 100 and cmds
    stamps = np.array([_stamp(m) for m in odom])
    order = np.argsort(stamps)
    poses = np.array([[m.pose.pose.position.x, m.pose.pose.position.y,
                       _yaw(m.pose.pose.orientation)] for m in odom])[order]
    t0 = min(_stamp(m) for m in cmds)
    t = (stamps[order] - t0) / 1e9
    lab = np.array(yaml.safe_load((CONFIG / 'lab_actions.yaml').read_text())
                   ['drive_script']['ros__parameters']['actions'], dtype=float)
    fast = lab * [SPEEDUP, SPEEDUP, 1.0 / SPEEDUP]
    pose0 = _params('locomotion.yaml', 'diffdrive_sim')['initial_pose']
    sep = _params('robot.yaml', 'diffdrive_sim')['wheel_separation']
    expected = kinematics.pose_at(pose0, fast, sep, t)
    assert t[0] < 0.0 < fast[:, 2].sum() < t[-1], 'the bag must cover rest, motion, rest'
    assert_allclose(poses[:, :2], expected[:, :2], atol=EXACT_M, rtol=0)
    assert np.max(np.abs(se2.wrap_angle(poses[:, 2] - expected[:, 2]))) < EXACT_RAD
    # Sped up or not, the arcs are the lab's: the end pose is the lab table's last row.
    final = kinematics.simulate(pose0, lab, sep).poses[-1]
    assert_allclose(poses[-1], final, atol=EXACT_M, rtol=0)
    assert_allclose(final, [0.30234, 0.11618, -2.53142], atol=1e-5)


def test_report_numbers_come_from_the_bags(lab_run: dict[str, Any]) -> None:
    report, md = lab_run['report'], lab_run['markdown']
    for name, s in report['scenarios'].items():
        msgs = _messages(lab_run['dir'] / 'bags' / name)
        counts = Counter(t for t, _, _ in msgs)
        assert s['counts'] == dict(counts)
        for topic, n in counts.items():
            assert f'| `{topic}` | `{s["types"][topic]}` | {n} |' in md
    loco = report['scenarios']['locomotion']
    odom = [m for t, _, m in _messages(lab_run['dir'] / 'bags' / 'locomotion') if t == '/odom']
    last = max(odom, key=_stamp)
    measured = [last.pose.pose.position.x, last.pose.pose.position.y,
                _yaw(last.pose.pose.orientation)]
    assert loco['final_pose']['measured'] == measured
    err = loco['final_pose']['error']
    assert err['distance'] == pytest.approx(
        np.hypot(*(np.array(measured[:2]) - loco['final_pose']['closed_form'][:2])), abs=1e-15)
    assert f'{err["distance"]:.3e} m' in md
    assert loco['trajectory']['poses'] == len(odom)
    assert loco['trajectory']['max_position_error_m'] < EXACT_M
    assert loco['speedup'] == SPEEDUP


def test_sensing_cloud_is_the_closed_form_projection(lab_run: dict[str, Any]) -> None:
    msgs = _messages(lab_run['dir'] / 'bags' / 'sensing')
    scans = {_stamp(m): m for t, _, m in msgs if t == '/scan'}
    clouds = [m for t, _, m in msgs if t == '/cloud' and _stamp(m) in scans]
    # A cloud without its scan in the bag is one of a scan sent before the recorder listened.
    orphans = [_stamp(m) for t, _, m in msgs if t == '/cloud' and _stamp(m) not in scans]
    assert all(stamp < min(scans) for stamp in orphans)
    assert len(clouds) >= _params('sensing.yaml', 'lab_scenario')['min_clouds'] // 2
    sim = _params('sensing.yaml', 'diffdrive_sim')
    rep = _params('sensing.yaml', 'scan_replayer')
    laser2odom = se2.pose_to_matrix(*sim['initial_pose']) @ se2.pose_to_matrix(*rep['mount'])
    worst = 0.0
    for cloud in clouds:
        s = scans[_stamp(cloud)]
        arr = np.frombuffer(bytes(cloud.data), dtype=[('x', '<f4'), ('y', '<f4'), ('z', '<f4'),
                                                      ('index', '<u4')])
        pts, mask = scan.scan_points(np.asarray(s.ranges, float), s.angle_min,
                                     s.angle_increment, s.range_min, s.range_max)
        assert_allclose(arr['index'], np.flatnonzero(mask), atol=0)
        expected = se2.transform_points(laser2odom, pts[arr['index']])
        got = np.stack([arr['x'], arr['y']], axis=-1).astype(float)
        assert cloud.header.frame_id == 'odom'
        assert_allclose(got, expected, atol=FLOAT32_M, rtol=0)
        worst = max(worst, float(np.max(np.abs(got - expected))))
    sensing = lab_run['report']['scenarios']['sensing']
    assert sensing['cloud']['max_error_m'] <= worst + 1e-12
    assert_allclose(sensing['robot_pose']['measured'], sim['initial_pose'], atol=1e-12)
    assert_allclose(sensing['laser_pose']['measured'], se2.matrix_to_pose(laser2odom),
                    atol=1e-12)


def test_plot_bag_renders_a_demo_bag_again(lab_run: dict[str, Any], tmp_path: Path) -> None:
    bag = lab_run['dir'] / 'bags' / 'sensing'
    assert plot_bag.main([str(bag), '-o', str(tmp_path)]) == 0
    assert {p.name for p in tmp_path.iterdir()} == {'scan_laser.png', 'positions.png',
                                                     'scan_global.png'}


@pytest.mark.parametrize('argv', [['--locomotion-speedup', '0'], ['--max-frames', '1']])
def test_bad_options_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert demo.main(argv) == 2
    assert 'lab_demo: error:' in capsys.readouterr().err
