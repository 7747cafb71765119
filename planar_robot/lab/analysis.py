"""A recorded scenario against its closed form: read the bag back, analyse, render figures.

Every analysis is ``(BagData, Run) -> dict``; its keys go into the scenario's report entry.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from planar_robot.lab import bagdata, localization, plot_bag
from planar_robot.lab.closed_form import LASER, motion_of, room_file_of, room_of
from planar_robot.lab.errors import ScenarioError
from planar_robot.lab.map_analysis import analyse_map
from planar_robot.lab.pose_analysis import analyse_locomotion, analyse_sensing
from planar_robot.lab.run import Run
from planar_robot.lab.scenario import Scenario
from planar_robot.lab.survey import analyse_survey

__all__ = ['ANALYSES', 'Analysis', 'analyse', 'check']

Analysis = Callable[[bagdata.BagData, Run], dict[str, Any]]

ANALYSES: dict[str, Analysis] = {
    'localization': localization.analyse_localization, 'locomotion': analyse_locomotion,
    'map': analyse_map, 'sensing': analyse_sensing, 'survey': analyse_survey}
"""The analyses a scenario's ``lab_scenario.analyses`` may name."""
NEEDS_DRIVER = frozenset({'locomotion'})
NEEDS_NODE = {'survey': LASER, 'localization': 'localizer'}


def check(scenario: Scenario) -> None:
    """Raise ``ScenarioError`` unless every analysis the scenario names can run on it."""
    for name in scenario.analyses:
        if name not in ANALYSES:
            raise ScenarioError(f'{scenario.params_file}: lab_scenario.analyses: unknown '
                                f'{name!r} (known: {", ".join(sorted(ANALYSES))})')
        if name in NEEDS_DRIVER and not scenario.driver:
            raise ScenarioError(f'{scenario.params_file}: lab_scenario.analyses: {name!r} '
                                'needs a driver')
        if name in NEEDS_NODE and NEEDS_NODE[name] not in scenario.nodes:
            raise ScenarioError(f'{scenario.params_file}: lab_scenario.analyses: {name!r} '
                                f'needs {NEEDS_NODE[name]} among the nodes')


def analyse(run: Run, max_frames: int, figures_dir: Path) -> dict[str, Any]:
    """Read the run's bag back, run its analyses, render its figures: its report entry.

    Several robots: each one's entry under ``robots`` (figures ``<prefix><robot>_*``), and
    ``trajectories`` (every robot's path) from the whole bag.
    """
    check(run.scenario)
    data = bagdata.load(run.bag)
    result: dict[str, Any] = {
        'description': run.scenario.description, 'bag': str(run.bag),
        'domain_id': run.domain_id, 'wall_s': run.wall_s,
        'real_time_factor': run.real_time_factor, 'sim_s': run.sim_s,
        'drive_wall_s': run.drive_wall_s, 'logs': str(run.log_dir),
        'duration_s': data.duration_s, 'counts': data.counts, 'types': data.types,
        'analyses': list(run.scenario.analyses)}
    if len(run.robots) <= 1:
        if run.actions_file is not None:
            result['actions_file'] = str(run.actions_file)
            result['speedup'] = run.speedup
        result.update(_analyse_robot(data, run, max_frames, figures_dir,
                                     run.scenario.figure_prefix))
        return result
    result['robots'] = {}
    for r in run.robots:
        one = bagdata.load(run.bag, namespace=r.robot.namespace)
        own = replace(one, odoms={} if one.odom is None else {
            f'{r.robot.namespace}/odom': one.odom})  # its figures, not everyone's
        entry: dict[str, Any] = {
            'namespace': r.robot.namespace, 'frame_prefix': r.robot.frame_prefix,
            'initial_pose': list(r.robot.pose), 'mirrored': r.robot.mirrored}
        if r.actions_file is not None:
            entry['actions_file'] = str(r.actions_file)
        if r.params_file is not None:
            entry['params_file'] = str(r.params_file)
        entry.update(_analyse_robot(own, run.for_robot(r), max_frames, figures_dir,
                                    f'{run.scenario.figure_prefix}{r.robot.name}_'))
        result['robots'][r.robot.name] = entry
    rendered = plot_bag.Rendered()
    figures_dir.mkdir(parents=True, exist_ok=True)
    plot_bag.render_motion(replace(data, odom=None), figures_dir, rendered,
                           prefix=run.scenario.figure_prefix)
    result['figures'] = {name: str(path) for name, path in rendered.files.items()}
    return result


def _analyse_robot(data: bagdata.BagData, run: Run, max_frames: int, figures_dir: Path,
                   prefix: str) -> dict[str, Any]:
    """The scenario's analyses and figures of ``run``'s (first) robot."""
    result: dict[str, Any] = {}
    for name in run.scenario.analyses:
        result.update(ANALYSES[name](data, run))
    room = room_of(run.scenario)
    room_file = room_file_of(run.scenario)
    rendered = plot_bag.render_bag(data, figures_dir, motion_of(run), max_frames, room,
                                   '' if room_file is None else str(room_file), prefix)
    files = dict(rendered.files)
    if 'localization' in run.scenario.analyses:
        files.update(localization.render(data, run, figures_dir, prefix, room))
    result['figures'] = {name: str(path) for name, path in files.items()}
    return result
