"""The only place that converts between core values (numpy) and ROS messages."""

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

from planar_robot._typing import SECOND_NS, Array, stamp_to_ns
from planar_robot.se2 import planar_yaw, quaternion_to_yaw, yaw_to_quaternion


def ns_to_stamp(ns: int) -> TimeMsg:
    """Integer nanoseconds as a ``builtin_interfaces/Time``."""
    sec, nanosec = divmod(int(ns), SECOND_NS)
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


def transform_to_pose(msg: TransformStamped) -> tuple[str, str, int, NDArray[np.float64]]:
    """``(parent, child, stamp_ns, pose)`` of a planar ``TransformStamped`` (z dropped).

    Raises ``ValueError`` when the rotation is not about z alone (a 3D link such as a wheel
    on its axle has no planar pose) or not a finite quaternion.
    """
    t, r = msg.transform.translation, msg.transform.rotation
    yaw = planar_yaw([r.x, r.y, r.z, r.w])
    return (msg.header.frame_id, msg.child_frame_id, stamp_to_ns(msg.header.stamp),
            np.array([t.x, t.y, yaw]))


def tf_message(transforms: Iterable[TransformStamped]) -> TFMessage:
    """A ``tf2_msgs/TFMessage`` carrying ``transforms``."""
    return TFMessage(transforms=list(transforms))


def odometry(pose: NDArray[np.float64], v: float, w: float, frame_id: str, child_frame_id: str,
             stamp_ns: int, pose_variance: NDArray[np.float64],
             twist_variance: NDArray[np.float64]) -> Odometry:
    """``nav_msgs/Odometry``: pose in ``frame_id``, twist (v, w) in ``child_frame_id``.

    ``pose_variance``/``twist_variance`` are the 6 diagonal entries (x y z roll pitch yaw).
    """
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


def odometry_to_pose(msg: Odometry) -> tuple[int, NDArray[np.float64]]:
    """``(stamp_ns, [x, y, theta])`` of an ``Odometry`` message."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    return (stamp_to_ns(msg.header.stamp),
            np.array([p.x, p.y, float(quaternion_to_yaw([q.x, q.y, q.z, q.w]))]))


PLANAR_COVARIANCE = (0, 1, 5)
"""Rows (and columns) of x, y and yaw in a message's 6 x 6 covariance (x y z roll pitch yaw)."""


def pose_with_covariance(pose: NDArray[np.float64], covariance: NDArray[np.float64],
                         frame_id: str, stamp_ns: int) -> PoseWithCovarianceStamped:
    """``geometry_msgs/PoseWithCovarianceStamped`` of a planar pose and its ``(3, 3)`` covariance.

    ``covariance`` over ``[x, y, theta]`` goes to the 6 x 6 matrix's x, y and yaw rows and
    columns; z, roll and pitch stay 0, as AMCL sends them.
    """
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

    Raises ``ValueError`` when the orientation is not a rotation about z alone or a value is
    not finite (RViz's and Foxglove's initial poses are planar).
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
    """Velocities (rad/s) of joints ``names`` in a ``JointState``, in that order.

    Raises ``ValueError`` if a joint is missing or the message has no velocity for it.
    """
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


def scan_arrays(msg: LaserScan) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """``(ranges, intensities or None)`` of a ``LaserScan`` as float64 arrays.

    Intensities are None unless there is one per range (REP-117 allows none at all).
    """
    ranges = np.asarray(msg.ranges, dtype=np.float64)
    if len(msg.intensities) != ranges.size:
        return ranges, None
    return ranges, np.asarray(msg.intensities, dtype=np.float64)


_NP_TO_FIELD = {
    np.dtype(np.int8): PointField.INT8, np.dtype(np.uint8): PointField.UINT8,
    np.dtype(np.int16): PointField.INT16, np.dtype(np.uint16): PointField.UINT16,
    np.dtype(np.int32): PointField.INT32, np.dtype(np.uint32): PointField.UINT32,
    np.dtype(np.float32): PointField.FLOAT32, np.dtype(np.float64): PointField.FLOAT64,
}
_FIELD_TO_NP = {v: k for k, v in _NP_TO_FIELD.items()}


def point_cloud(points: np.ndarray, frame_id: str, stamp_ns: int) -> PointCloud2:
    """An unorganized ``PointCloud2`` (height 1) from a structured numpy array, one field each.

    The ``PointField``s are made once per record layout and shared by the clouds of that
    layout (each cloud gets its own list): treat them as read-only. ``data`` is set as an
    ``array.array('B')``: the generated setter copies it at C speed in every mode, where it
    walks ``bytes`` element by element in Python under ``ROS_PYTHON_CHECK_FIELDS=1`` (and a
    memoryview or a numpy array always), a thousand times slower (docs/performance.md).
    """
    if points.dtype.names is None or points.ndim != 1:
        raise ValueError('points must be a 1-D structured array (one named field per '
                         f'PointField), got dtype {points.dtype} and shape {points.shape}')
    msg = PointCloud2()
    stamp = msg.header.stamp  # filled in place: cheaper than a new Header and Time
    stamp.sec, stamp.nanosec = divmod(int(stamp_ns), SECOND_NS)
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


def point_cloud_array(msg: PointCloud2) -> np.ndarray:
    """The structured numpy array of an unorganized little-endian ``PointCloud2``."""
    dtype = np.dtype({
        'names': [f.name for f in msg.fields],
        'formats': [_FIELD_TO_NP[f.datatype].newbyteorder('>' if msg.is_bigendian else '<')
                    for f in msg.fields],
        'offsets': [f.offset for f in msg.fields],
        'itemsize': msg.point_step,
    })
    return np.frombuffer(bytes(msg.data), dtype=dtype, count=msg.width * msg.height)


def map_metadata(resolution: float, width: int, height: int, origin: NDArray[np.float64],
                 stamp_ns: int) -> MapMetaData:
    """``nav_msgs/MapMetaData`` of a ``width`` x ``height`` grid of ``resolution`` m cells.

    ``origin``: ``(2,)`` world position (m) of cell (0, 0)'s lower-left corner (the grid is
    not rotated: identity orientation); ``map_load_time``: ``stamp_ns``.
    """
    info = MapMetaData()
    info.map_load_time.sec, info.map_load_time.nanosec = divmod(int(stamp_ns), SECOND_NS)
    info.resolution = float(resolution)
    info.width = int(width)
    info.height = int(height)
    info.origin.position.x = float(origin[0])
    info.origin.position.y = float(origin[1])
    return info


def occupancy_grid(values: NDArray[np.int8], resolution: float, origin: NDArray[np.float64],
                   frame_id: str, stamp_ns: int) -> OccupancyGrid:
    """A ``nav_msgs/OccupancyGrid`` of ``(height, width)`` int8 values (-1, 0..100).

    ``values[j, i]`` is cell ``(i, j)`` (row-major, x fastest, as the message's ``data``);
    ``origin`` and the stamp as in ``map_metadata`` (the header and ``map_load_time`` both get
    ``stamp_ns``). ``data`` is set as an ``array.array('b')`` filled from the array's buffer:
    the generated setter takes it as it is when ``ROS_PYTHON_CHECK_FIELDS=1`` and copies it
    at C speed otherwise, where it walks a numpy array element by element in Python (and
    refuses it, and ``bytes``, under the checks; docs/performance.md).
    """
    grid = np.asarray(values)
    if grid.dtype != np.int8 or grid.ndim != 2:
        raise ValueError(f'values must be a (height, width) int8 array, got {grid.dtype} '
                         f'{grid.shape}')
    height, width = grid.shape
    msg = OccupancyGrid()
    stamp = msg.header.stamp
    stamp.sec, stamp.nanosec = divmod(int(stamp_ns), SECOND_NS)
    msg.header.frame_id = frame_id
    msg.info = map_metadata(resolution, width, height, origin, stamp_ns)
    data = array.array('b')
    data.frombytes(np.ascontiguousarray(grid))
    msg.data = data
    return msg


def occupancy_grid_arrays(msg: OccupancyGrid) -> tuple[NDArray[np.int8], float, Array]:
    """``(values (height, width) int8, resolution m, origin (2,) m)`` of an ``OccupancyGrid``.

    Raises ``ValueError`` when ``data`` does not hold ``width * height`` cells or the grid's
    origin is rotated (the project's grids never are).
    """
    info = msg.info
    width, height = int(info.width), int(info.height)
    values = np.frombuffer(msg.data, dtype=np.int8) if isinstance(msg.data, array.array) \
        else np.asarray(msg.data, dtype=np.int8)
    if values.size != width * height:
        raise ValueError(f'OccupancyGrid data holds {values.size} cells, not width x height = '
                         f'{width} x {height}')
    q = info.origin.orientation
    if (q.x, q.y, q.z) != (0.0, 0.0, 0.0):
        raise ValueError(f'OccupancyGrid origin is rotated ({q.x}, {q.y}, {q.z}, {q.w})')
    origin = np.array([info.origin.position.x, info.origin.position.y])
    return values.reshape(height, width).copy(), float(info.resolution), origin
