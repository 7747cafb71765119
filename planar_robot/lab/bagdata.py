"""Read a project bag back into arrays: poses, scans, clouds, maps, links, commands.

No rclpy. Topics are found by type (remapped recordings work); of several, the conventional
name wins (``PREFERRED``). Stamps are int ns from the headers; poses ``[x, y, theta]``.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
import os
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from planar_robot import msgfields
from planar_robot import scan as scan_core
from planar_robot._typing import SECOND_NS, Array, stamp_to_ns
from planar_robot.bag.errors import BagError
from planar_robot.bag.reader import BagReader
from planar_robot.frames import FrameError, FrameGraph
from planar_robot.msgtypes import decode
from planar_robot.scan_chain import lookup_scan
from planar_robot.se2 import NonPlanarRotationError

__all__ = [
    'CLOUD', 'JOINT_STATE', 'MAP', 'ODOMETRY', 'SCAN', 'TF', 'TRANSFORM', 'BagData',
    'BagDataError', 'Cloud', 'Commands', 'GridMap', 'Link', 'Poses', 'Scan', 'load',
    'pick_topic', 'scan_frames',
]


ODOMETRY = 'nav_msgs/msg/Odometry'
SCAN = 'sensor_msgs/msg/LaserScan'
CLOUD = 'sensor_msgs/msg/PointCloud2'
TRANSFORM = 'geometry_msgs/msg/TransformStamped'
TF = 'tf2_msgs/msg/TFMessage'
JOINT_STATE = 'sensor_msgs/msg/JointState'
MAP = 'nav_msgs/msg/OccupancyGrid'
PREFERRED = {ODOMETRY: '/odom', SCAN: '/scan', CLOUD: '/cloud', MAP: '/map'}


class BagDataError(BagError, ValueError):
    """A bag whose content cannot be read as asked; the message names the bag or topic."""


class Poses(NamedTuple):
    """Odometry read back: ``stamps_ns`` (M,) int64, ``poses`` (M, 3) in ``frame_id``."""

    stamps_ns: NDArray[np.int64]
    poses: Array
    frame_id: str
    child_frame_id: str

    def times(self) -> Array:
        """(M,) s since the first stamp."""
        return (self.stamps_ns - self.stamps_ns[0]).astype(np.float64) / SECOND_NS


class Scan(NamedTuple):
    """One ``LaserScan``: ranges (N,) m in ``frame_id`` and its beam geometry."""

    stamp_ns: int
    frame_id: str
    ranges: Array
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    time_increment: float = 0.0
    """s between beams: beam i was measured at ``stamp + i * time_increment``."""

    def points(self) -> Array:
        """(N, 2) points in the laser frame, m; NaN rows for invalid beams."""
        pts, _ = scan_core.scan_points(self.ranges, self.angle_min, self.angle_increment,
                                       self.range_min, self.range_max)
        return pts


class Cloud(NamedTuple):
    """One ``PointCloud2``: (N, 2) points (m) in ``frame_id``; (N,) beam ``index`` or None."""

    stamp_ns: int
    frame_id: str
    points: Array
    index: NDArray[np.int64] | None = None


class GridMap(NamedTuple):
    """One ``OccupancyGrid``: ``values`` (height, width) int8 (-1 unknown, 0..100), row-major.

    Cell ``(i, j)`` is ``values[j, i]``; the grid's corner is at ``origin`` (m), turned by
    ``yaw`` (rad), in ``frame_id``.
    """

    stamp_ns: int
    frame_id: str
    values: NDArray[np.int8]
    resolution: float
    origin: Array
    yaw: float = 0.0


class Commands(NamedTuple):
    """Stamped wheel commands (``JointState`` on ``wheel_cmd``): (M,) stamps, (M, J) rad/s."""

    stamps_ns: NDArray[np.int64]
    velocities: Array
    names: list[str]


class Link(NamedTuple):
    """One frame link: ``child``'s pose in ``parent`` at ``stamp_ns``."""

    stamp_ns: int
    parent: str
    child: str
    pose: Array
    static: bool


@dataclass
class BagData:
    """Everything the figures and the report need from one bag."""

    path: Path
    counts: dict[str, int]
    types: dict[str, str]
    start_ns: int
    end_ns: int
    odom: Poses | None = None
    """The robot's odometry (``/odom`` or the only Odometry topic; None when several)."""
    odoms: dict[str, Poses] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    """Choices the reader could not make (several topics of one type, none named)."""
    scans: list[Scan] = field(default_factory=list)
    clouds: list[Cloud] = field(default_factory=list)
    maps: list[GridMap] = field(default_factory=list)
    links: list[Link] = field(default_factory=list)
    link_topics: list[str] = field(default_factory=list)
    commands: Commands | None = None
    problems: list[str] = field(default_factory=list)
    """What could not be read (only with ``load(..., allow_damaged=True)``)."""

    @property
    def duration_s(self) -> float:
        """Time between the first and the last message (bag receive times), s."""
        return (self.end_ns - self.start_ns) / SECOND_NS

    def frame_graph(self, tolerance_ns: int = SECOND_NS // 10,
                    interpolation: str = 'arc') -> FrameGraph:
        """A ``FrameGraph`` holding every link; ``interpolation``: ``'arc'`` or ``'linear'``.

        ``tolerance_ns``: how far outside a link's samples a lookup holds the nearest one.
        """
        stamps = [link.stamp_ns for link in self.links] or [0]
        graph = FrameGraph(history_ns=max(stamps) - min(stamps) + SECOND_NS,
                           tolerance_ns=tolerance_ns, interpolation=interpolation)
        for k in sorted(self.links, key=lambda k: k.stamp_ns):
            graph.set_transform(k.parent, k.child, k.stamp_ns, k.pose, static=k.static)
        return graph


def _check_whole(reader: BagReader, path: str | os.PathLike[str], allow_damaged: bool) -> None:
    """``BagDataError`` when reading met damage and ``allow_damaged`` is false."""
    if reader.problems and not allow_damaged:
        raise BagDataError(f'{path} is damaged ({"; ".join(reader.problems)}); '
                           f'run `bag_repair {path}`, or read it with allow_damaged=True')


def _open(path: str | os.PathLike[str], allow_damaged: bool) -> BagReader:
    """The open reader of ``path``; ``BagDataError`` for a damaged bag unless allowed."""
    reader = BagReader(path).open()
    try:
        _check_whole(reader, path, allow_damaged)
    except BagDataError:
        reader.close()
        raise
    return reader


def pick_topic(types: dict[str, str], msgtype: str, topic: str | None = None,
               notes: list[str] | None = None) -> str | None:
    """The topic carrying ``msgtype``: ``topic`` if given, else the preferred or only one.

    None when no topic has that type. ``BagDataError`` when ``topic`` has another type, or
    several qualify and none is preferred (with ``notes``: None, the reason appended).
    """
    if topic is not None:
        if types.get(topic) != msgtype:
            raise BagDataError(f'topic {topic!r} is not {msgtype} '
                               f'(it is {types.get(topic, "absent")})')
        return topic
    candidates = sorted(t for t, ty in types.items() if ty == msgtype)
    if not candidates:
        return None
    if len(candidates) == 1:
        return candidates[0]
    if PREFERRED.get(msgtype) in candidates:
        return PREFERRED[msgtype]
    why = f'several {msgtype} topics ({", ".join(candidates)}): choose one'
    if notes is None:
        raise BagDataError(why)
    notes.append(why)
    return None


def _stamp(header: Any) -> int:
    return stamp_to_ns(header.stamp)


def _scan(msg: Any) -> Scan:
    return Scan(_stamp(msg.header), msg.header.frame_id, msgfields.scan_arrays(msg)[0],
                float(msg.angle_min), float(msg.angle_increment), float(msg.range_min),
                float(msg.range_max), float(msg.time_increment))


def _cloud(msg: Any) -> Cloud:
    names = [f.name for f in msg.fields]
    if 'x' not in names or 'y' not in names:
        raise BagDataError(f'PointCloud2 without x and y fields (fields: {names})')
    try:
        arr = msgfields.point_cloud_array(msg, ('x', 'y', 'index'))
    except ValueError as exc:
        raise BagDataError(f'PointCloud2 stamped {_stamp(msg.header)} ns: {exc}') from None
    xy = np.stack([arr['x'], arr['y']], axis=-1).astype(np.float64)
    index = arr['index'].astype(np.int64) if 'index' in arr.dtype.names else None
    return Cloud(_stamp(msg.header), msg.header.frame_id, xy, index)


def _grid_map(msg: Any) -> GridMap:
    try:
        values, resolution, origin, yaw = msgfields.grid_arrays(msg)
    except ValueError as exc:
        raise BagDataError(f'OccupancyGrid stamped {_stamp(msg.header)} ns: {exc}') from None
    return GridMap(_stamp(msg.header), msg.header.frame_id, values, resolution, origin, yaw)


def _links(transforms: list[Any], static: bool) -> list[Link]:
    """The planar links of ``TransformStamped`` messages; 3D ones (wheels on axles) left out."""
    out = []
    for msg in transforms:
        try:
            parent, child, stamp_ns, pose = msgfields.transform_to_pose(msg)
        except NonPlanarRotationError:
            continue
        out.append(Link(stamp_ns, parent, child, pose, static))
    return out


def _is_static(topic: str) -> bool:
    return topic.rstrip('/').endswith('_static')


def load(path: str | os.PathLike[str], odom_topic: str | None = None,
         scan_topic: str | None = None, cloud_topic: str | None = None,
         command_topic: str = '/wheel_cmd', map_topic: str | None = None,
         allow_damaged: bool = False, namespace: str = '') -> BagData:
    """Read the whole bag once: counts, types, odometry, scans, clouds, links, commands.

    ``command_topic`` is by name (``joint_states`` has its type). ``namespace`` (``/robot1``):
    that robot's topics where not given. A damaged bag raises ``BagDataError`` unless
    ``allow_damaged`` (then ``BagData.problems`` says what was not read).
    """
    reader = _open(path, allow_damaged)
    with reader:
        types = {topic: info.type for topic, info in reader.topics.items()}
        ns = namespace.rstrip('/')
        if ns:
            if not ns.startswith('/'):
                ns = '/' + ns
            odom_topic, scan_topic, cloud_topic, map_topic = (
                given if given is not None
                else f'{ns}/{name}' if types.get(f'{ns}/{name}') == msgtype else None
                for given, name, msgtype in ((odom_topic, 'odom', ODOMETRY),
                                             (scan_topic, 'scan', SCAN),
                                             (cloud_topic, 'cloud', CLOUD),
                                             (map_topic, 'map', MAP)))
            if command_topic == '/wheel_cmd':
                command_topic = f'{ns}/wheel_cmd'
            if odom_topic is None:
                raise BagDataError(f'{path}: no Odometry on {ns}/odom (namespace {ns!r})')
        notes: list[str] = []
        topics = {key: pick_topic(types, msgtype, given, notes) for key, msgtype, given in (
            ('odom', ODOMETRY, odom_topic), ('scan', SCAN, scan_topic),
            ('cloud', CLOUD, cloud_topic), ('map', MAP, map_topic))}
        odom_topics = sorted(t for t, ty in types.items() if ty == ODOMETRY)
        # TransformStamped topics if any, else /tf*: older bags carry the links both ways.
        link_topics = (sorted(t for t, ty in types.items() if ty == TRANSFORM)
                       or sorted(t for t, ty in types.items() if ty == TF))
        if types.get(command_topic) == JOINT_STATE:
            topics['commands'] = command_topic
        wanted = ({t for t in topics.values() if t is not None} | set(link_topics)
                  | set(odom_topics))
        cmd_stamps: list[int] = []
        cmd_velocities: list[Array] = []
        cmd_names: list[str] = []
        counts = dict.fromkeys(sorted(types), 0)
        odom_samples: dict[str, list[tuple[int, Array]]] = {t: [] for t in odom_topics}
        odom_frames: dict[str, tuple[str, str]] = {}
        data = BagData(Path(path), counts, types, reader.start_ns, reader.end_ns,
                       link_topics=link_topics, problems=reader.problems, notes=notes)
        for message in reader.messages():
            topic = message.topic
            counts[topic] += 1
            if topic not in wanted:
                continue
            msg = decode(message.data, types[topic])
            if topic in odom_samples:
                odom_samples[topic].append(msgfields.odometry_to_pose(msg))
                odom_frames[topic] = (msg.header.frame_id, msg.child_frame_id)
            elif topic == topics['scan']:
                data.scans.append(_scan(msg))
            elif topic == topics['cloud']:
                data.clouds.append(_cloud(msg))
            elif topic == topics['map']:
                data.maps.append(_grid_map(msg))
            elif topic == topics.get('commands'):
                cmd_stamps.append(_stamp(msg.header))
                cmd_velocities.append(np.asarray(msg.velocity, dtype=np.float64))
                cmd_names = list(msg.name)
            elif types[topic] == TF:
                data.links.extend(_links(msg.transforms, _is_static(topic)))
            else:
                data.links.extend(_links([msg], _is_static(topic)))
        _check_whole(reader, path, allow_damaged)
    for topic, samples in odom_samples.items():
        if samples:
            stamps = np.array([stamp for stamp, _ in samples], dtype=np.int64)
            order = np.argsort(stamps, kind='stable')
            data.odoms[topic] = Poses(stamps[order], np.vstack([p for _, p in samples])[order],
                                      *odom_frames[topic])
    data.odom = data.odoms.get(topics['odom']) if topics['odom'] else None
    if cmd_stamps:
        width = max(v.size for v in cmd_velocities)
        velocities = np.full((len(cmd_stamps), width), np.nan)
        for i, v in enumerate(cmd_velocities):
            velocities[i, :v.size] = v
        data.commands = Commands(np.asarray(cmd_stamps, dtype=np.int64), velocities, cmd_names)
    return data


def scan_frames(graph: FrameGraph, scans: Iterable[Scan],
                target: str) -> Iterator[tuple[Scan, Array | None]]:
    """Each scan with its ``laser2target``: (3, 3), (N, 3, 3) per beam, or None if not covered."""
    for scan in scans:
        try:
            laser2target = lookup_scan(graph, target, scan.frame_id, scan.stamp_ns,
                                       scan.ranges.size, scan.time_increment)
        except FrameError:
            laser2target = None
        yield scan, laser2target
