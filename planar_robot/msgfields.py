"""Message fields as arrays, for rclpy and rosbags messages alike (duck-typed, no rclpy import).

The nodes read them through ``adapters``, the offline analysis (``lab.bagdata``) here.
"""

from __future__ import annotations

import array
from collections.abc import Collection
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planar_robot._typing import Array, sec_nanosec, stamp_to_ns
from planar_robot.se2 import planar_yaw, quaternion_to_yaw

__all__ = ['POINT_FIELD_DTYPES', 'grid_arrays', 'odometry_to_pose', 'point_cloud_array',
           'scan_arrays', 'sec_nanosec', 'stamp_to_ns', 'transform_to_pose']

POINT_FIELD_DTYPES: dict[int, np.dtype] = {
    1: np.dtype(np.int8), 2: np.dtype(np.uint8), 3: np.dtype(np.int16), 4: np.dtype(np.uint16),
    5: np.dtype(np.int32), 6: np.dtype(np.uint32), 7: np.dtype(np.float32),
    8: np.dtype(np.float64),
}
"""``sensor_msgs/PointField`` datatypes (``INT8 = 1`` .. ``FLOAT64 = 8``) as numpy dtypes."""


def transform_to_pose(msg: Any) -> tuple[str, str, int, NDArray[np.float64]]:
    """``(parent, child, stamp_ns, pose)`` of a planar ``TransformStamped`` (z dropped).

    Raises ``ValueError`` (``se2.NonPlanarRotationError``) when the rotation is not a finite
    one about z alone (a wheel on its axle has no planar pose).
    """
    t, r = msg.transform.translation, msg.transform.rotation
    yaw = planar_yaw([r.x, r.y, r.z, r.w])
    return (msg.header.frame_id, msg.child_frame_id, stamp_to_ns(msg.header.stamp),
            np.array([t.x, t.y, yaw]))


def odometry_to_pose(msg: Any) -> tuple[int, NDArray[np.float64]]:
    """``(stamp_ns, [x, y, theta])`` of an ``Odometry`` message."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    return (stamp_to_ns(msg.header.stamp),
            np.array([p.x, p.y, float(quaternion_to_yaw([q.x, q.y, q.z, q.w]))]))


def scan_arrays(msg: Any) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """``(ranges, intensities)`` of a ``LaserScan``, float64; intensities None unless one each."""
    ranges = np.asarray(msg.ranges, dtype=np.float64)
    if len(msg.intensities) != ranges.size:
        return ranges, None
    return ranges, np.asarray(msg.intensities, dtype=np.float64)


def point_cloud_array(msg: Any, names: Collection[str] | None = None) -> np.ndarray:
    """The structured array of an unorganized ``PointCloud2`` (its fields in ``names``, or all).

    Raises ``ValueError`` for a field of a datatype ``sensor_msgs/PointField`` does not define.
    """
    fields = [f for f in msg.fields if names is None or f.name in names]
    order = '>' if msg.is_bigendian else '<'
    unknown = [f.name for f in fields if int(f.datatype) not in POINT_FIELD_DTYPES]
    if unknown:
        raise ValueError(f'PointCloud2 fields {unknown} have no PointField datatype')
    dtype = np.dtype({
        'names': [f.name for f in fields],
        'formats': [POINT_FIELD_DTYPES[int(f.datatype)].newbyteorder(order) for f in fields],
        'offsets': [int(f.offset) for f in fields],
        'itemsize': int(msg.point_step),
    })
    return np.frombuffer(bytes(msg.data), dtype=dtype, count=int(msg.width) * int(msg.height))


def grid_arrays(msg: Any) -> tuple[NDArray[np.int8], float, Array, float]:
    """``(values, resolution, origin, yaw)`` of an ``OccupancyGrid``.

    ``values`` ``(height, width)`` int8 (-1 unknown, 0..100), cell ``(i, j)`` at ``[j, i]``;
    ``resolution`` m; ``origin`` ``(2,)`` m, cell (0, 0)'s corner in the header's frame; ``yaw``
    rad. Raises ``ValueError`` when ``data`` does not hold ``width * height`` cells.
    """
    info = msg.info
    width, height = int(info.width), int(info.height)
    values = np.frombuffer(msg.data, dtype=np.int8) if isinstance(msg.data, array.array) \
        else np.asarray(msg.data, dtype=np.int8)
    if values.size != width * height:
        raise ValueError(f'OccupancyGrid data holds {values.size} cells, not width x height = '
                         f'{width} x {height}')
    q = info.origin.orientation
    yaw = float(quaternion_to_yaw([q.x, q.y, q.z, q.w])) if (q.x, q.y, q.z) != (0.0, 0.0, 0.0) \
        else 0.0
    origin = np.array([info.origin.position.x, info.origin.position.y])
    return values.reshape(height, width).copy(), float(info.resolution), origin, yaw
