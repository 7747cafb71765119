"""Message readers only the tests need (the product reads these messages through msgfields)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from planar_robot._typing import Array
from planar_robot.msgfields import grid_arrays

__all__ = ['occupancy_grid_arrays']


def occupancy_grid_arrays(msg: Any) -> tuple[NDArray[np.int8], float, Array]:
    """``(values (H, W) int8, resolution m, origin (2,) m)``; ``ValueError`` if bad or rotated."""
    values, resolution, origin, yaw = grid_arrays(msg)
    if yaw != 0.0:
        q = msg.info.origin.orientation
        raise ValueError(f'OccupancyGrid origin is rotated ({q.x}, {q.y}, {q.z}, {q.w})')
    return values, resolution, origin
