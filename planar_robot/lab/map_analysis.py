"""The recorded map against the room the laser saw, and the same map rebuilt offline.

Scored (``map_score``) over the true hit points: each beam ray-cast in the room from the
laser's recorded pose, independent of the map and of the recorded ranges.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planar_robot._typing import Array
from planar_robot.lab import bagdata
from planar_robot.lab.closed_form import LASER, room_file_of, room_of
from planar_robot.lab.errors import DemoError
from planar_robot.lab.map_score import score_map
from planar_robot.lab.run import Run
from planar_robot.occupancy import MapConfig, OccupancyMap, config_from, scan_rays
from planar_robot.room import Room
from planar_robot.scan import beam_angles

__all__ = ['MAP_GOALS', 'REBUILD_NOISE_M', 'analyse_map', 'map_room', 'rebuild_map',
           'score_final_map', 'true_hit_points']

MAP_GOALS = {'precision': 0.98, 'recall_hits': 0.95}
"""Issue 12's goals for the survey's final map, noise off."""


def true_hit_points(data: bagdata.BagData, room: Room, global_frame: str,
                    until_ns: int | None = None) -> tuple[Array, int, int]:
    """Where the beams of the scans stamped up to ``until_ns`` met the walls (m, ``global_frame``).

    Each beam ray-cast from the laser's recorded pose at its time. Returns ``(M, 2)`` points
    (NaN rows: no wall in range), the scans used and those left out for want of frames.
    """
    graph = data.frame_graph(tolerance_ns=0)   # the true pose: no holding
    points: list[Array] = []
    used = skipped = 0
    scans = (s for s in data.scans if until_ns is None or s.stamp_ns <= until_ns)
    for scan, laser2global in bagdata.scan_frames(graph, scans, global_frame):
        if laser2global is None:
            skipped += 1
            continue
        angles = beam_angles(scan.ranges.size, scan.angle_min, scan.angle_increment)
        points.append(room.hit_points(laser2global, angles, scan.range_min, scan.range_max))
        used += 1
    return (np.concatenate(points) if points else np.zeros((0, 2))), used, skipped


def score_final_map(data: bagdata.BagData, room: Room) -> dict[str, Any]:
    """The ``map`` entry of the report: the bag's last map scored against ``room``."""
    if not data.maps:
        raise DemoError(f'{data.path}: no OccupancyGrid recorded')
    final = data.maps[-1]
    if final.yaw != 0.0:
        raise DemoError(f'{data.path}: the last map is rotated ({final.yaw} rad): '
                        'score_map needs a grid aligned with its frame')
    seen, used, skipped = true_hit_points(data, room, final.frame_id, final.stamp_ns)
    s = score_map(final.values, final.resolution, final.origin, room, seen_points=seen)
    height, width = final.values.shape
    return {'map': {
        'stamp_ns': final.stamp_ns, 'frame_id': final.frame_id, 'maps': len(data.maps),
        'width': width, 'height': height, 'resolution': final.resolution,
        'origin': [float(v) for v in final.origin],
        'room': room.name, 'scans_scored': used, 'scans_without_frames': skipped,
        'precision': s.precision, 'recall_hits': s.recall_hits, 'recall': s.recall,
        'recall_one_cell': s.recall_one_cell, 'occupied': s.occupied,
        'occupied_on_walls': s.occupied_on_walls, 'hit_cells': s.hit_cells,
        'hit_cells_occupied': s.hit_cells_occupied, 'boundary': s.boundary,
        'boundary_seen': s.boundary_seen, 'boundary_seen_occupied': s.boundary_seen_occupied,
        'goals': dict(MAP_GOALS),
        'goals_met': bool(s.precision >= MAP_GOALS['precision']
                          and s.recall_hits >= MAP_GOALS['recall_hits']),
    }}


def map_room(run: Run) -> tuple[Room, str]:
    """The room the run's laser saw (``laser_sim``'s ``room_file``) and its path."""
    path = room_file_of(run.scenario)
    room = room_of(run.scenario)
    if room is None or path is None:
        raise DemoError(f'{run.scenario.name}: no room: the map analysis needs {LASER}')
    return room, str(path)


REBUILD_NOISE_M = 0.01
"""Range noise (m, Gaussian) of the offline rebuild that scores a noisy map."""
REBUILD_SEED = 12


def rebuild_map(data: bagdata.BagData, config: MapConfig, global_frame: str, until_ns: int,
                noise_m: float = 0.0, seed: int = REBUILD_SEED) -> OccupancyMap:
    """The map the scans up to ``until_ns`` make through the bag's links (``scan_to_map``'s core).

    ``noise_m``: seeded Gaussian noise on the finite ranges (as ``range_noise_stddev``).
    """
    graph = data.frame_graph(tolerance_ns=0)
    grid = OccupancyMap(config)
    rng = np.random.default_rng(seed)
    scans = (s for s in data.scans if s.stamp_ns <= until_ns)
    for scan, laser2global in bagdata.scan_frames(graph, scans, global_frame):
        if laser2global is None:
            continue
        ranges = scan.ranges
        if noise_m > 0.0:
            finite = np.isfinite(ranges)
            ranges = np.where(finite, ranges + rng.normal(0.0, noise_m, ranges.size), ranges)
        grid.integrate(*scan_rays(ranges, scan.angle_min, scan.angle_increment, scan.range_min,
                                  scan.range_max, laser2global, check=False))
    return grid


def analyse_map(data: bagdata.BagData, run: Run) -> dict[str, Any]:
    """The last ``/map`` against the room the laser saw; the same map rebuilt offline.

    Rebuilt without noise it must be the recorded map (``cells_differing``: scans the recorder
    and the node did not both get); with ``REBUILD_NOISE_M`` it scores a noisy laser's.
    """
    room, path = map_room(run)
    out = score_final_map(data, room)
    entry = out['map']
    entry['room_file'] = path
    final = data.maps[-1]
    config = config_from(run.scenario.node_params('scan_to_map'))
    seen, _, _ = true_hit_points(data, room, final.frame_id, final.stamp_ns)
    rebuilt: dict[str, Any] = {}
    for label, noise in (('noise_off', 0.0), ('noise', REBUILD_NOISE_M)):
        grid = rebuild_map(data, config, final.frame_id, final.stamp_ns, noise)
        values = grid.occupancy()
        score = score_map(values, grid.resolution, grid.origin, room, seen_points=seen)
        rebuilt[label] = {'range_noise_stddev': noise, 'precision': score.precision,
                          'recall_hits': score.recall_hits, 'recall': score.recall,
                          'recall_one_cell': score.recall_one_cell}
        if noise == 0.0:
            same = (values.shape == final.values.shape
                    and np.allclose(grid.origin, final.origin, rtol=0.0, atol=1e-9))
            rebuilt[label]['cells_differing'] = (
                int(np.count_nonzero(values != final.values)) if same else None)
    entry['rebuilt'] = rebuilt
    entry['config'] = {'resolution': config.resolution, 'hit': config.hit, 'miss': config.miss,
                       'min_logodds': config.min_logodds, 'max_logodds': config.max_logodds}
    return out
