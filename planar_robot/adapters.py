"""The only place that converts between core values (numpy) and ROS messages.

The readers of message fields live in ``msgfields`` (no rclpy) and are re-exported here.
"""

from __future__ import annotations

import array
from collections.abc import Iterable
import functools

from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import PoseWithCovarianceStamped, TransformStamped, Twist
from nav_msgs.msg import MapMetaData, OccupancyGrid, Odometry
import numpy as np
from numpy.typing import ArrayLike, NDArray
from sensor_msgs.msg import JointState, LaserScan, PointCloud2, PointField
from std_msgs.msg import Header
from tf2_msgs.msg import TFMessage

from planar_robot._typing import stamp_to_ns
from planar_robot.msgfields import (  # noqa: F401 (re-exported: the readers of message fields)
    POINT_FIELD_DTYPES,
    odometry_to_pose,
    point_cloud_array,
    scan_arrays,
    sec_nanosec,
    transform_to_pose,
)
from planar_robot.se2 import planar_yaw, yaw_to_quaternion


def ns_to_stamp(ns: int) -> TimeMsg:
    """Integer nanoseconds as a ``builtin_interfaces/Time``."""
    sec, nanosec = sec_nanosec(ns)
    return TimeMsg(sec=sec, nanosec=nanosec)


def header(frame_id: str, stamp_ns: int) -> Header:
    """A header for ``frame_id`` at ``stamp_ns``."""
    return Header(frame_id=frame_id, stamp=ns_to_stamp(stamp_ns))


def pose_to_transform(pose: NDArray[np.float64], parent: str, child: str,
                      stamp_ns: int) -> TransformStamped:
    """``child``'s pose [x, y, theta] in ``parent`` as a ``TransformStamped``."""
    msg = TransformStamped()
    msg.header = header(parent, stamp_ns)
    msg.child_frame_id = child
    msg.transform.translation.x = float(pose[0])
    msg.transform.translation.y = float(pose[1])
    q = yaw_to_quaternion(pose[2])
    msg.transform.rotation.z = float(q[2])
    msg.transform.rotation.w = float(q[3])
    return msg


def transform(translation: ArrayLike, rotation: ArrayLike, parent: str, child: str,
              stamp_ns: int) -> TransformStamped:
    """A 3D link: ``translation`` (3,) m and ``rotation`` (4,) quaternion [x, y, z, w]."""
    msg = TransformStamped()
    msg.header = header(parent, stamp_ns)
    msg.child_frame_id = child
    t, q = msg.transform.translation, msg.transform.rotation
    t.x, t.y, t.z = np.asarray(translation, dtype=np.float64).tolist()
    q.x, q.y, q.z, q.w = np.asarray(rotation, dtype=np.float64).tolist()
    return msg


def tf_message(transforms: Iterable[TransformStamped]) -> TFMessage:
    """A ``tf2_msgs/TFMessage`` carrying ``transforms``."""
    return TFMessage(transforms=list(transforms))


def odometry(pose: NDArray[np.float64], v: float, w: float, frame_id: str, child_frame_id: str,
             stamp_ns: int, pose_variance: NDArray[np.float64],
             twist_variance: NDArray[np.float64]) -> Odometry:
    """``nav_msgs/Odometry``: pose in ``frame_id``, twist in ``child_frame_id``; 6 variances."""
    msg = Odometry()
    msg.header = header(frame_id, stamp_ns)
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = float(pose[0])
    msg.pose.pose.position.y = float(pose[1])
    q = yaw_to_quaternion(pose[2])
    msg.pose.pose.orientation.z = float(q[2])
    msg.pose.pose.orientation.w = float(q[3])
    msg.pose.covariance = np.diag(np.asarray(pose_variance, dtype=np.float64)).ravel()
    msg.twist.twist.linear.x = float(v)
    msg.twist.twist.angular.z = float(w)
    msg.twist.covariance = np.diag(np.asarray(twist_variance, dtype=np.float64)).ravel()
    return msg


PLANAR_COVARIANCE = (0, 1, 5)
"""Rows (and columns) of x, y and yaw in a message's 6 x 6 covariance (x y z roll pitch yaw)."""


def pose_with_covariance(pose: NDArray[np.float64], covariance: NDArray[np.float64],
                         frame_id: str, stamp_ns: int) -> PoseWithCovarianceStamped:
    """``PoseWithCovarianceStamped`` of a pose and its ``(3, 3)`` covariance (z, roll, pitch 0)."""
    msg = PoseWithCovarianceStamped()
    msg.header = header(frame_id, stamp_ns)
    msg.pose.pose.position.x = float(pose[0])
    msg.pose.pose.position.y = float(pose[1])
    q = yaw_to_quaternion(pose[2])
    msg.pose.pose.orientation.z = float(q[2])
    msg.pose.pose.orientation.w = float(q[3])
    full = np.zeros((6, 6))
    full[np.ix_(PLANAR_COVARIANCE, PLANAR_COVARIANCE)] = np.asarray(covariance, dtype=np.float64)
    msg.pose.covariance = full.ravel()
    return msg


def pose_with_covariance_to_pose(msg: PoseWithCovarianceStamped) -> tuple[
        str, int, NDArray[np.float64], NDArray[np.float64]]:
    """``(frame_id, stamp_ns, [x, y, theta], (3, 3) covariance)`` of a planar pose message.

    Raises ``ValueError`` when the orientation is not about z alone or a value is not finite.
    """
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    yaw = planar_yaw([q.x, q.y, q.z, q.w])
    pose = np.array([p.x, p.y, yaw])
    if not np.all(np.isfinite(pose)):
        raise ValueError(f'the pose is not finite: {pose.tolist()}')
    cov = np.asarray(msg.pose.covariance, dtype=np.float64).reshape(6, 6)
    return (msg.header.frame_id, stamp_to_ns(msg.header.stamp), pose,
            cov[np.ix_(PLANAR_COVARIANCE, PLANAR_COVARIANCE)].copy())


def joint_state(names: list[str], positions: NDArray[np.float64],
                velocities: NDArray[np.float64], stamp_ns: int) -> JointState:
    """``sensor_msgs/JointState`` of joints ``names``: positions (rad), velocities (rad/s)."""
    msg = JointState()
    msg.header = header('', stamp_ns)
    msg.name = list(names)
    msg.position = [float(p) for p in positions]
    msg.velocity = [float(v) for v in velocities]
    return msg


def joint_velocities(msg: JointState, names: list[str]) -> NDArray[np.float64]:
    """Velocities (rad/s) of joints ``names`` in a ``JointState``; ``ValueError`` if one lacks."""
    if len(msg.velocity) != len(msg.name):
        raise ValueError(f'JointState has {len(msg.name)} names but {len(msg.velocity)} '
                         'velocities')
    index = {name: i for i, name in enumerate(msg.name)}
    missing = [name for name in names if name not in index]
    if missing:
        raise ValueError(f'JointState lacks joints {missing} (has {list(msg.name)})')
    return np.array([msg.velocity[index[name]] for name in names], dtype=np.float64)


def twist_to_body(msg: Twist) -> tuple[float, float]:
    """Planar body twist ``(v, w)`` (m/s, rad/s) of a ``Twist``: linear.x and angular.z."""
    return float(msg.linear.x), float(msg.angular.z)


def laser_scan(ranges: NDArray[np.float64], frame_id: str, stamp_ns: int, angle_min: float,
               angle_increment: float, range_min: float, range_max: float,
               scan_time: float = 0.0, time_increment: float = 0.0,
               intensities: NDArray[np.float64] | None = None) -> LaserScan:
    """A ``sensor_msgs/LaserScan`` of ``(N,)`` ranges (m); invalid beams kept as they are."""
    msg = LaserScan()
    msg.header = header(frame_id, stamp_ns)
    msg.angle_min = float(angle_min)
    msg.angle_increment = float(angle_increment)
    msg.angle_max = float(angle_min + (len(ranges) - 1) * angle_increment)
    msg.range_min = float(range_min)
    msg.range_max = float(range_max)
    msg.scan_time = float(scan_time)
    msg.time_increment = float(time_increment)
    msg.ranges = np.asarray(ranges, dtype=np.float32)
    if intensities is not None:
        msg.intensities = np.asarray(intensities, dtype=np.float32)
    return msg


_NP_TO_FIELD = {dtype: datatype for datatype, dtype in POINT_FIELD_DTYPES.items()}


def point_cloud(points: np.ndarray, frame_id: str, stamp_ns: int) -> PointCloud2:
    """An unorganized ``PointCloud2`` (height 1) from a structured numpy array, one field each.

    The ``PointField``s are shared by the clouds of one layout: treat them as read-only.
    ``data`` is an ``array.array('B')``, which the generated setter copies at C speed in every
    mode (``bytes`` it walks in Python under ``ROS_PYTHON_CHECK_FIELDS=1``; docs/performance.md).
    """
    if points.dtype.names is None or points.ndim != 1:
        raise ValueError('points must be a 1-D structured array (one named field per '
                         f'PointField), got dtype {points.dtype} and shape {points.shape}')
    msg = PointCloud2()
    stamp = msg.header.stamp  # filled in place: cheaper than a new Header and Time
    stamp.sec, stamp.nanosec = sec_nanosec(stamp_ns)
    msg.header.frame_id = frame_id
    msg.height = 1
    msg.width = width = points.shape[0]
    msg.fields = list(_point_fields(points.dtype))
    msg.is_bigendian = False
    msg.point_step = step = points.dtype.itemsize
    msg.row_step = step * width
    msg.is_dense = True
    msg.data = array.array('B', points.tobytes())
    return msg


@functools.lru_cache(maxsize=16)
def _point_fields(dtype: np.dtype) -> tuple[PointField, ...]:
    """The ``PointField``s of a record layout (one per named field, count 1)."""
    return tuple(PointField(name=name, offset=int(dtype.fields[name][1]),
                            datatype=_NP_TO_FIELD[dtype.fields[name][0]], count=1)
                 for name in dtype.names)


def map_metadata(resolution: float, width: int, height: int, origin: NDArray[np.float64],
                 stamp_ns: int) -> MapMetaData:
    """``nav_msgs/MapMetaData``, not rotated; ``origin`` ``(2,)`` m: cell (0, 0)'s lower left."""
    info = MapMetaData()
    info.map_load_time.sec, info.map_load_time.nanosec = sec_nanosec(stamp_ns)
    info.resolution = float(resolution)
    info.width = int(width)
    info.height = int(height)
    info.origin.position.x = float(origin[0])
    info.origin.position.y = float(origin[1])
    return info


def occupancy_grid(values: NDArray[np.int8], resolution: float, origin: NDArray[np.float64],
                   frame_id: str, stamp_ns: int) -> OccupancyGrid:
    """A ``nav_msgs/OccupancyGrid`` of ``(height, width)`` int8 values (-1, 0..100), ``[j, i]``.

    ``origin`` as in ``map_metadata``. ``data`` is an ``array.array('b')``: the generated setter
    copies it at C speed, where it walks a numpy array in Python (docs/performance.md).
    """
    grid = np.asarray(values)
    if grid.dtype != np.int8 or grid.ndim != 2:
        raise ValueError(f'values must be a (height, width) int8 array, got {grid.dtype} '
                         f'{grid.shape}')
    height, width = grid.shape
    msg = OccupancyGrid()
    stamp = msg.header.stamp
    stamp.sec, stamp.nanosec = sec_nanosec(stamp_ns)
    msg.header.frame_id = frame_id
    msg.info = map_metadata(resolution, width, height, origin, stamp_ns)
    data = array.array('b')
    data.frombytes(np.ascontiguousarray(grid))
    msg.data = data
    return msg
