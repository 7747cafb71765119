"""One scenario's run as its analyses see it: the scenario, its bag and logs, what it drove."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from planar_robot._typing import Array
from planar_robot.lab.fleet import Robot, fleet
from planar_robot.lab.scenario import Scenario


@dataclass
class RobotRun:
    """One robot of a run: what it drove and the files it was given."""

    robot: Robot
    actions: Array | None = None
    """(K, 3) actions its driver was given (sped up), None without a driver."""
    actions_file: Path | None = None
    params_file: Path | None = None
    """None: the scenario's files (one robot)."""


@dataclass
class Run:
    """One scenario's run: where its bag and logs went, what it drove."""

    scenario: Scenario
    domain_id: int
    bag: Path
    log_dir: Path
    wall_s: float = 0.0
    speedup: float = 1.0
    real_time_factor: float = 1.0
    sim_s: float = 0.0
    drive_wall_s: float | None = None
    """Wall time from the first to the last wheel command the monitor saw, s."""
    actions: Array | None = None
    actions_file: Path | None = None
    exits: dict[str, int] = field(default_factory=dict)
    robots: list[RobotRun] = field(default_factory=list)
    """Every robot (one when alone); ``actions`` / ``actions_file`` are the first's."""
    live_url: str = ''

    @property
    def robot(self) -> Robot:
        """The (first) robot: the one of a ``for_robot`` view, the scenario's when alone."""
        return self.robots[0].robot if self.robots else fleet(self.scenario)[0]

    def for_robot(self, robot: RobotRun) -> Run:
        """This run seen as ``robot``'s alone: what an analysis of it gets."""
        return replace(self, actions=robot.actions, actions_file=robot.actions_file,
                       robots=[robot])
