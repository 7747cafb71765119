"""The laser nodes' mount parameters: the scans' frame, the frame it is mounted on, the pose."""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from rclpy.node import Node

from planar_robot._typing import Array
from planar_robot.nodes.common import declare, declare_frame_prefix, require


@dataclass(frozen=True)
class LaserMount:
    """``base_frame -> frame_id`` at ``pose``, both ids with the node's ``frame_prefix``."""

    frame_id: str
    base_frame: str
    pose: Array
    """``[x m, y m, yaw rad]`` of the laser in ``base_frame``."""
    prefix: str


def declare_laser_mount(node: Node) -> LaserMount:
    """Declare ``frame_id``, ``base_frame``, ``mount``, ``frame_prefix`` (read-only), checked."""
    frame_id = declare(node, 'frame_id', 'laser', 'frame of the scans (the laser)',
                       read_only=True)
    base_frame = declare(node, 'base_frame', 'base_link', 'frame the laser is mounted on',
                         read_only=True)
    mount = declare(node, 'mount', [0.2, 0.0, math.pi],
                    'laser pose [x m, y m, yaw rad] in base_frame', read_only=True)
    require(bool(frame_id), 'frame_id', 'must be a frame id, got an empty one')
    require(bool(base_frame) and base_frame != frame_id, 'base_frame',
            f'must be a frame id other than frame_id ({frame_id!r}), got {base_frame!r}')
    pose = np.asarray(mount, dtype=np.float64)
    require(pose.shape == (3,) and bool(np.all(np.isfinite(pose))), 'mount',
            f'expected [x, y, yaw], three finite numbers, got {list(mount)}')
    prefix = declare_frame_prefix(node)
    return LaserMount(prefix + frame_id, prefix + base_frame, pose, prefix)
