"""plot_bag: the lab's figures from any bag the project records.

``plot_bag BAG -o DIR`` writes every figure the bag's data allows (the README lists them)
and says why it skipped the others.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass, field
import os
from pathlib import Path
import sys
from typing import Any

import numpy as np

from planar_robot import kinematics, se2
from planar_robot._typing import SECOND_NS, Array
from planar_robot.actions import load_actions
from planar_robot.bag.errors import BagError, UnknownTypeError
from planar_robot.frames import FrameError
from planar_robot.lab import animation, figures, map_figures
from planar_robot.lab.bagdata import BagData, GridMap, load
from planar_robot.lab.errors import ScenarioError
from planar_robot.lab.scenario import share_dir
from planar_robot.room import Room, load_room

__all__ = ['ROOM_AUTO', 'ROOM_NONE', 'Motion', 'Rendered', 'installed_room', 'main',
           'render_bag', 'render_mapping', 'room_for']

MOVED_M = 1e-3
"""A recording whose odometry spans less than this (m, and rad) shows no trajectory."""
ROOM_AUTO = 'auto'
ROOM_NONE = 'none'
INSTALLED_ROOM = 'data/room.yaml'


@dataclass(frozen=True)
class Motion:
    """The closed form a recorded trajectory is compared with: start pose, actions, geometry."""

    pose0: Array
    """[x, y, theta] at the start of the first action (m, m, rad, global frame)."""
    actions: Array
    """(K, 3) rows (v_left m/s, v_right m/s, duration s)."""
    wheel_separation: float  # m

    def boundary_poses(self) -> Array:
        """(K + 1, 3) closed-form poses at the action boundaries."""
        return kinematics.simulate(self.pose0, self.actions, self.wheel_separation).poses

    def pose_at(self, t: Any) -> Array:
        """Closed-form poses at ``t`` s from the start of the first action."""
        return kinematics.pose_at(self.pose0, self.actions, self.wheel_separation, t)

    @property
    def duration(self) -> float:
        """Total duration of the actions, s."""
        return float(np.sum(self.actions[:, 2]))


@dataclass
class Rendered:
    """The files written, why each other figure was skipped, notes (the room drawn)."""

    files: dict[str, Path] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    notes: dict[str, str] = field(default_factory=dict)


def render_sensing(data: BagData, out_dir: Path, rendered: Rendered, prefix: str = '') -> None:
    """Scan in the laser frame; robot, laser and scan in the global frame."""
    if not data.scans:
        several = [n for n in data.notes if 'LaserScan' in n]
        rendered.skipped.update(dict.fromkeys(
            ('scan_laser', 'positions', 'scan_global'),
            f'{several[0]} (--namespace)' if several else 'no LaserScan in the bag'))
        return
    scan = data.scans[-1]
    laser = scan.frame_id
    pts_laser = scan.points()
    rendered.files['scan_laser'] = figures.render_scan_laser(
        pts_laser, out_dir / f'{prefix}scan_laser.png', laser_frame=laser)
    graph = data.frame_graph()
    base = graph.parent_of(laser)
    world = (data.clouds[-1].frame_id if data.clouds
             else 'odom' if data.odom is None else data.odom.frame_id)
    if base is None:
        rendered.skipped.update(dict.fromkeys(('positions', 'scan_global'),
                                              f'no frame link to {laser!r} in the bag'))
        return
    try:
        laser2world = graph.lookup(world, laser, scan.stamp_ns)
        base2world = graph.lookup(world, base, scan.stamp_ns)
    except FrameError as exc:
        rendered.skipped.update(dict.fromkeys(('positions', 'scan_global'), f'frames: {exc}'))
        return
    laser_pose, base_pose = se2.matrix_to_pose(laser2world), se2.matrix_to_pose(base2world)
    names = {'global_frame': world, 'base_frame': base, 'laser_frame': laser}
    rendered.files['positions'] = figures.render_positions(
        base_pose, laser_pose, out_dir / f'{prefix}positions.png', **names)
    cloud = next((c.points for c in reversed(data.clouds) if c.stamp_ns == scan.stamp_ns), None)
    if cloud is not None:
        pts_world, label = cloud, 'cloud'
        title = f'Scan in the global frame ({world}): the recorded cloud'
    else:
        pts_world, label = se2.transform_points(laser2world, pts_laser), 'scan'
        title = f'Scan projected into {world} through the recorded frames'
    rendered.files['scan_global'] = figures.render_scan_global(
        pts_world, base_pose, laser_pose, out_dir / f'{prefix}scan_global.png', points_label=label,
        title=title, **names)


def render_motion(data: BagData, out_dir: Path, rendered: Rendered,
                  motion: Motion | None = None,
                  max_frames: int = animation.GIF_MAX_FRAMES, segments: Array | None = None,
                  prefix: str = '') -> None:
    """Trajectory (with the closed-form boundary poses), clouds, animation; ``trajectories``."""
    moved = {topic: o for topic, o in data.odoms.items()
             if o.poses.shape[0] >= 2 and np.any(np.ptp(o.poses, axis=0) >= MOVED_M)}
    if len(data.odoms) > 1:
        if moved:
            rendered.files['trajectories'] = figures.render_trajectories(
                {topic.rsplit('/', 1)[0].lstrip('/') or topic: o.poses
                 for topic, o in moved.items()}, out_dir / f'{prefix}trajectories.png',
                global_frame=' / '.join(sorted({o.frame_id for o in moved.values()})))
        else:
            rendered.skipped['trajectories'] = 'no robot moved'
    odom = data.odom
    names = ('trajectory', 'motion', 'clouds')
    if odom is None or odom.poses.shape[0] < 2:
        reason = ('no Odometry in the bag' if not data.odoms else
                  f'{len(data.odoms)} robots: choose one with --namespace'
                  if odom is None else 'a single Odometry message')
        rendered.skipped.update(dict.fromkeys(names, reason))
        return
    if np.all(np.ptp(odom.poses, axis=0) < MOVED_M):
        rendered.skipped.update(dict.fromkeys(
            names, f'the robot did not move (odometry spans < {MOVED_M} m)'))
        return
    boundary = None if motion is None else motion.boundary_poses()
    rendered.files['trajectory'] = figures.render_trajectory(
        odom.poses, out_dir / f'{prefix}trajectory.png', boundary_poses=boundary,
        global_frame=odom.frame_id)
    # Clouds on the odometry's clock (s since its first stamp), in time order.
    scans = [((c.stamp_ns - int(odom.stamps_ns[0])) / SECOND_NS, c.points)
             for c in sorted(data.clouds, key=lambda c: c.stamp_ns)]
    if scans:
        rendered.files['clouds'] = figures.render_clouds(
            scans, odom.poses, out_dir / f'{prefix}clouds.png', segments=segments,
            global_frame=odom.frame_id)
    else:
        rendered.skipped['clouds'] = 'no PointCloud2 in the bag'
    moving = moving_span(odom.poses, odom.times())
    rendered.files['motion'] = animation.render_animation(
        odom.times()[moving], odom.poses[moving], out_dir / f'{prefix}motion.gif',
        boundary_poses=boundary, global_frame=odom.frame_id, max_frames=max_frames,
        scans=scans or None, segments=segments)


def moving_span(poses: Array, times: Array, pad: float = 0.5) -> slice:
    """The samples from ``pad`` s before the robot first moves to ``pad`` s after it stops."""
    away = np.any(np.abs(poses - poses[0]) > 1e-9, axis=1)
    still_at_end = np.all(np.abs(poses - poses[-1]) <= 1e-9, axis=1)
    if not away.any():
        return slice(0, poses.shape[0])
    first = int(np.argmax(away)) - 1
    last = int(poses.shape[0] - np.argmin(still_at_end[::-1]))
    lo = int(np.searchsorted(times, times[max(first, 0)] - pad))
    hi = int(np.searchsorted(times, times[min(last, poses.shape[0] - 1)] + pad, side='right'))
    return slice(lo, hi)


def _image(grid: GridMap) -> map_figures.MapImage:
    return map_figures.MapImage(grid.values, grid.resolution, grid.origin, grid.yaw,
                            grid.stamp_ns / SECOND_NS)


def render_mapping(data: BagData, out_dir: Path, rendered: Rendered, room: Room | None = None,
                   room_source: str = '', max_frames: int = animation.GIF_MAX_FRAMES,
                   prefix: str = '') -> None:
    """The last map (with the room's segments) and, given maps of 2 stamps or more, its growth."""
    if not data.maps:
        rendered.skipped['map'] = rendered.skipped['map_growth'] = 'no OccupancyGrid in the bag'
        return
    last = data.maps[-1]
    segments = None if room is None else room.segments
    label = 'room walls' if room is None else f'room walls ({room.name})'
    rendered.files['map'] = map_figures.render_map(
        _image(last), out_dir / f'{prefix}map.png', segments=segments, global_frame=last.frame_id,
        room_label=label)
    if room is not None:
        rendered.notes['map'] = f'room: {room_source or room.name}'
    if len({m.stamp_ns for m in data.maps}) < 2:
        rendered.skipped['map_growth'] = 'maps of a single stamp'
        return
    rendered.files['map_growth'] = map_figures.render_map_growth(
        [_image(m) for m in data.maps], out_dir / f'{prefix}map_growth.gif', segments=segments,
        global_frame=last.frame_id, room_label=label, max_frames=max_frames)


def installed_room() -> Path | None:
    """The installed ``share/planar_robot/data/room.yaml``, or None if not installed."""
    try:
        path = share_dir() / INSTALLED_ROOM
    except (ImportError, ScenarioError):
        return None
    return path if path.is_file() else None


def room_for(choice: str, data: BagData) -> tuple[Room | None, str]:
    """The room ``--room`` asks for, and where it came from ('' for none).

    ``auto``: the installed room if the bag's last map is in its frame; ``ValueError`` for a
    bad room file.
    """
    if choice == ROOM_NONE:
        return None, ''
    if choice != ROOM_AUTO:
        return load_room(choice), choice
    path = installed_room()
    if path is None or not data.maps:
        return None, ''
    room = load_room(path)
    if room.frame != data.maps[-1].frame_id:
        return None, ''
    return room, str(path)


def render_bag(data: BagData, out_dir: str | os.PathLike[str], motion: Motion | None = None,
               max_frames: int = animation.GIF_MAX_FRAMES, room: Room | None = None,
               room_source: str = '', prefix: str = '') -> Rendered:
    """Every figure ``data`` allows, written under ``out_dir`` (file names after ``prefix``)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rendered = Rendered()
    segments = None if room is None else room.segments
    render_sensing(data, out, rendered, prefix)
    render_motion(data, out, rendered, motion, max_frames, segments, prefix)
    render_mapping(data, out, rendered, room, room_source, max_frames, prefix)
    return rendered


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='plot_bag', description="The lab's figures (PNG, GIF) from a project bag.")
    p.add_argument('bag', type=Path, help='rosbag2 directory (metadata.yaml + .mcap)')
    p.add_argument('-o', '--out', type=Path, required=True, help='folder for the figures')
    p.add_argument('--actions', type=Path,
                   help='actions file (as drive_script reads it): overlay the closed form')
    p.add_argument('--initial-pose', type=float, nargs=3, metavar=('X', 'Y', 'THETA'),
                   help='start pose of the closed form (default: the first recorded pose)')
    p.add_argument('--wheel-separation', type=float, default=0.5, help='m (default 0.5)')
    p.add_argument('--max-frames', type=int, default=animation.GIF_MAX_FRAMES,
                   help=f'animation frames at most (default {animation.GIF_MAX_FRAMES})')
    p.add_argument('--room', default=ROOM_AUTO, metavar='FILE|auto|none',
                   help='room YAML drawn under the clouds and the animation and over the maps; '
                        "auto (default): the installed data/room.yaml when its frame is the "
                        "bag's map's; none: no room")
    p.add_argument('--prefix', default='', help='put before every file name (default none)')
    p.add_argument('--namespace', default='', metavar='NS',
                   help="one robot's topics of a bag of several (e.g. /robot1: its odom, scan, "
                        'cloud, map and wheel_cmd)')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: ``plot_bag BAG -o DIR [--actions FILE]``; returns the exit status."""
    args = _parser().parse_args(argv)
    try:
        data = load(args.bag, namespace=args.namespace)
        motion = None
        if args.actions is not None:
            if args.initial_pose is not None:
                pose0 = np.asarray(args.initial_pose, dtype=np.float64)
            elif data.odom is not None:
                pose0 = data.odom.poses[0]
            else:
                raise ValueError('--actions needs --initial-pose: the bag has no odometry')
            motion = Motion(se2.check_pose(pose0, '--initial-pose'),
                            load_actions(args.actions), args.wheel_separation)
        if args.max_frames < 2:
            raise ValueError(f'--max-frames must be >= 2, got {args.max_frames}')
        room, room_source = room_for(args.room, data)
        rendered = render_bag(data, args.out, motion, args.max_frames, room, room_source,
                              args.prefix)
    except (BagError, UnknownTypeError, OSError, ValueError) as exc:
        print(f'plot_bag: error: {exc}', file=sys.stderr)
        return 1
    print(f'{args.bag}: {sum(data.counts.values())} messages on {len(data.counts)} topics, '
          f'{data.duration_s:.2f} s')
    for name, path in rendered.files.items():
        note = rendered.notes.get(name)
        print(f'  {name:12s} {path}' + (f' ({note})' if note else ''))
    for name, why in rendered.skipped.items():
        print(f'  {name:12s} skipped: {why}')
    return 0 if rendered.files else 1


if __name__ == '__main__':
    raise SystemExit(main())
