"""Generate ``data/laserscan.dat``: ray-cast ``data/room.yaml`` from the lab's pose.

The lab's scene: the robot at (5, -7, -pi/4) in ``odom``, the laser mounted at (0.2, 0, pi)
on it, 361 beams over -pi/2..pi/2 in the laser frame; ranges in metres with two decimals,
one row. Deterministic (no noise): rerun it and ``git diff data/laserscan.dat`` is empty::

    source setup.bash && python tools/make_laserscan.py
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import math
from pathlib import Path
import sys

import numpy as np

from planar_robot.room import load_room
from planar_robot.scan import angle_increment_for, beam_angles, save_scan
from planar_robot.se2 import pose_to_matrix

ROOT = Path(__file__).resolve().parent.parent
LAB_POSE = (5.0, -7.0, -math.pi / 4)
LAB_MOUNT = (0.2, 0.0, math.pi)


def make_ranges(room_path: Path, pose: Sequence[float], mount: Sequence[float], beams: int,
                angle_min: float, angle_max: float) -> np.ndarray:
    """``(beams,)`` exact ranges (m) seen by the laser ``mount`` on a robot at ``pose``."""
    room = load_room(room_path)
    laser2odom = pose_to_matrix(*pose) @ pose_to_matrix(*mount)
    base_origin = np.asarray(pose[:2], dtype=np.float64)[None]
    if room.distance(base_origin)[0] < 1e-9 or room.distance(laser2odom[None, :2, 2])[0] < 1e-9:
        raise ValueError('the robot or its laser stands on a wall of the room')
    angles = beam_angles(beams, angle_min, angle_increment_for(beams, angle_min, angle_max))
    ranges = room.cast(laser2odom, angles)
    if not np.all(np.isfinite(ranges)):
        missing = np.flatnonzero(~np.isfinite(ranges)).tolist()
        raise ValueError(f'beams {missing} hit nothing: the room is not closed around the laser')
    return ranges


def main(argv: Sequence[str] | None = None) -> int:
    """Write the scan file; return the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--room', type=Path, default=ROOT / 'data' / 'room.yaml')
    parser.add_argument('--out', type=Path, default=ROOT / 'data' / 'laserscan.dat')
    parser.add_argument('--pose', type=float, nargs=3, default=LAB_POSE,
                        metavar=('X', 'Y', 'THETA'), help='robot pose in odom (m, m, rad)')
    parser.add_argument('--mount', type=float, nargs=3, default=LAB_MOUNT,
                        metavar=('X', 'Y', 'THETA'), help='laser pose in base_link')
    parser.add_argument('--beams', type=int, default=361)
    parser.add_argument('--angle-min', type=float, default=-math.pi / 2)
    parser.add_argument('--angle-max', type=float, default=math.pi / 2)
    parser.add_argument('--decimals', type=int, default=2)
    args = parser.parse_args(argv)
    try:
        ranges = make_ranges(args.room, args.pose, args.mount, args.beams, args.angle_min,
                             args.angle_max)
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    save_scan(args.out, ranges, decimals=args.decimals)
    print(f'{args.out}: {ranges.size} ranges, {ranges.min():.2f} .. {ranges.max():.2f} m')
    return 0


if __name__ == '__main__':
    sys.exit(main())
