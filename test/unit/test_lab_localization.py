"""The localization scenario's check on a synthetic bag: errors against a known truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.testing import assert_allclose
import pytest

from planar_robot import kinematics
from planar_robot._typing import SECOND_NS
from planar_robot.lab import bagdata, report
from planar_robot.lab.localization import poses_at, tracks
from planar_robot.se2 import invert, matrix_to_pose, pose_to_matrix

START = np.array([3.2, -6.6, 2.4])
STEP = SECOND_NS // 50
ODOM2MAP = np.array([0.12, -0.07, 0.03])


def arc(t: np.ndarray, v_left: float = 0.6, v_right: float = 1.4) -> np.ndarray:
    return kinematics.diffdrive(START, v_left, v_right, t, 0.5)


def bag(truth_poses: np.ndarray, odom_poses: np.ndarray, links: list[bagdata.Link]
        ) -> bagdata.BagData:
    stamps = np.arange(truth_poses.shape[0], dtype=np.int64) * STEP
    truth = bagdata.Poses(stamps, truth_poses, 'map', 'base_link')
    odom = bagdata.Poses(stamps, odom_poses, 'odom', 'base_link')
    return bagdata.BagData(Path('synthetic'), {}, {}, 0, int(stamps[-1]), odom=odom,
                           odoms={'/odom': odom, '/ground_truth': truth}, links=links)


def test_poses_between_samples_follow_the_arc() -> None:
    t = np.arange(11) * 0.1
    samples = bagdata.Poses((t * SECOND_NS).astype(np.int64), arc(t), 'map', 'base_link')
    mid = (t[:-1] + 0.05)
    got = poses_at(samples, (mid * SECOND_NS).astype(np.int64))
    assert_allclose(got, arc(mid), rtol=0, atol=1e-12)
    ends = poses_at(samples, np.array([-10**9, 5 * 10**9]))
    assert_allclose(ends, samples.poses[[0, -1]], rtol=0, atol=0)


def test_localized_is_the_link_composed_with_odometry_against_the_truth() -> None:
    t = np.arange(101) * (STEP / SECOND_NS)
    truth = arc(t)
    # dead reckoning: the truth seen through a constant odom error, then a slowly growing one
    drift = np.stack([0.01 * t, -0.02 * t, 0.005 * t], axis=1)
    odom = np.stack([matrix_to_pose(invert(pose_to_matrix(*ODOM2MAP)) @ pose_to_matrix(*p)
                                    @ pose_to_matrix(*d)) for p, d in zip(truth, drift)])
    # the localizer's links every 5th stamp: exactly the correction of that stamp
    links = []
    for k in range(0, 101, 5):
        base2map = pose_to_matrix(*truth[k])
        odom2map = base2map @ invert(pose_to_matrix(*odom[k]))
        links.append(bagdata.Link(k * STEP, 'map', 'odom', matrix_to_pose(odom2map), False))
    localized, reckoned = tracks(bag(truth, odom, links), 'map', 'odom', 'base_link')
    assert localized.stamps_ns.size == 21
    assert localized.stats()['max_m'] < 1e-12 and localized.stats()['max_deg'] < 1e-9
    assert reckoned.stats()['samples'] == 101
    # the dead-reckoning error at the end: the constant offset and the drift, composed
    expected = matrix_to_pose(invert(pose_to_matrix(*ODOM2MAP)) @ pose_to_matrix(*truth[-1])
                              @ pose_to_matrix(*drift[-1]))
    assert reckoned.position_m[-1] == pytest.approx(
        float(np.hypot(*(expected[:2] - truth[-1, :2]))), abs=1e-12)
    assert reckoned.heading_deg[-1] == pytest.approx(
        abs(np.degrees(ODOM2MAP[2] - 0.005 * t[-1])), abs=1e-9)


def test_a_bag_without_the_truth_or_the_links_is_refused() -> None:
    t = np.arange(5) * 0.02
    data = bag(arc(t), arc(t), [])
    with pytest.raises(bagdata.BagDataError, match="no 'map' -> 'odom' link"):
        tracks(data, 'map', 'odom', 'base_link')
    with pytest.raises(bagdata.BagDataError, match='no /truth'):
        tracks(data, 'map', 'odom', 'base_link', truth_topic='/truth')


def test_report_section_says_whether_the_goals_are_met() -> None:
    row = {'samples': 3, 'rms_m': 0.002, 'max_m': 0.006, 'final_m': 0.001, 'rms_deg': 0.1,
           'max_deg': 0.3, 'final_deg': 0.0}
    entry = {'localization': {
        'map_frame': 'map', 'odom_frame': 'odom', 'localized': row,
        'dead_reckoning': {**row, 'max_m': 0.9}, 'settle_s': 3.0,
        'localized_after_settle': row, 'first_correction': {'position_m': 0.0005,
                                                            'heading_deg': 0.01},
        'goals': {'rms_m': 0.02, 'rms_deg': 0.5, 'max_m': 0.05, 'max_deg': 1.5,
                  'drift_m': 0.3}, 'met': True}}
    lines = report.SECTIONS['localization'](entry)
    assert '| localized, whole run | 3 | 0.0020 | 0.0060 | 0.0010 | 0.100 | 0.300 | 0.000 |' \
        in lines
    assert any(line.endswith(': met.') for line in lines)
    assert report.SUMMARIES['localization']('localization', entry) == [
        'localization: localized RMS 0.0020 m 0.100 deg, worst 0.0060 m 0.300 deg; dead '
        'reckoning worst 0.900 m, final 0.001 m (goals met)']
