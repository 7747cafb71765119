"""The locomotion scenario on sim_clock at factors 1, 10 and 50: the same odometry, exactly."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from numpy.testing import assert_allclose

from planar_robot.actions import load_actions
from planar_robot.domains import claim_domain_id
from planar_robot.lab import bagdata
from planar_robot.lab.runner import Progress, RunOptions, run_scenario
from planar_robot.lab.scenario import Scenario, default_config_dir
from planar_robot.testing.reference import lab_pose_at

FACTORS = (1.0, 10.0, 50.0)


def test_locomotion_gives_the_same_odometry_at_every_factor(tmp_path: Path) -> None:
    scenario = Scenario.load(default_config_dir(), 'locomotion')
    runs = {}
    for factor in FACTORS:
        with claim_domain_id() as did:
            run = run_scenario(scenario, tmp_path / f'x{factor:g}', did, Progress(io.StringIO()),
                               RunOptions(real_time_factor=factor))
        data = bagdata.load(run.bag)
        assert data.odom is not None and data.commands is not None
        runs[factor] = (data.odom.stamps_ns, data.odom.poses, int(data.commands.stamps_ns[0]))
    stamps, poses, t0 = runs[1.0]
    actions = load_actions(scenario.actions_file)
    end_ns = t0 + round(float(actions[:, 2].sum()) * 1e9)
    assert stamps[0] < t0 and stamps[-1] > end_ns  # at rest before, the drive, at rest after
    for factor in FACTORS[1:]:
        other_stamps, other_poses, other_t0 = runs[factor]
        assert other_t0 == t0
        # The same samples (the runs stop at different times: compare the common span)
        n = min(len(stamps), len(other_stamps))
        assert other_stamps[n - 1] > end_ns
        np.testing.assert_array_equal(other_stamps[:n], stamps[:n])
        assert_allclose(other_poses[:n], poses[:n], rtol=0, atol=1e-12)
    # ... and the exact motion: the closed form at every stamp.
    pose0 = scenario.node_params('diffdrive_sim')['initial_pose']
    expected = lab_pose_at(pose0, actions, 0.5, (stamps - t0) / 1e9)
    d = poses - expected
    d[:, 2] = np.arctan2(np.sin(d[:, 2]), np.cos(d[:, 2]))
    assert_allclose(d, 0.0, rtol=0, atol=1e-9)
