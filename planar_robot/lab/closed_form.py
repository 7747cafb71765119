"""The closed forms a run is compared with: what its driver drove, the room its laser saw."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from planar_robot.lab import plot_bag
from planar_robot.lab.errors import DemoError
from planar_robot.lab.run import Run
from planar_robot.lab.scenario import Scenario, share_dir
from planar_robot.room import Room, load_room

__all__ = ['DEFAULT_MOUNT', 'LASER', 'motion_of', 'room_file_of', 'room_of']

LASER = 'laser_sim'
DEFAULT_MOUNT = (0.2, 0.0, float(np.pi))


def motion_of(run: Run) -> plot_bag.Motion | None:
    """The closed form of what the run (its first robot) drove (None when nothing drove)."""
    if run.actions is None:
        return None
    sim = run.scenario.node_params('diffdrive_sim')
    return plot_bag.Motion(np.asarray(run.robot.pose, dtype=np.float64), run.actions,
                           float(sim.get('wheel_separation', 0.5)))


def room_file_of(scenario: Scenario) -> Path | None:
    """The room file laser_sim scans in ``scenario`` (default the installed); None: no laser."""
    if LASER not in scenario.nodes:
        return None
    return Path(scenario.node_params(LASER).get('room_file')
                or share_dir() / 'data' / 'room.yaml')


def room_of(scenario: Scenario) -> Room | None:
    """The room of ``room_file_of``; ``DemoError`` for a bad file."""
    path = room_file_of(scenario)
    if path is None:
        return None
    try:
        return load_room(path)
    except ValueError as exc:
        raise DemoError(f'{scenario.params_file}: {LASER} room_file: {exc}') from None
