"""laser_sim: a simulated laser scanner in a known room, each beam cast from its own time's pose.

Topics and parameters: README.md ("laser_sim"). The laser's pose comes from a ``FrameGraph``
(the mount ``base_frame -> frame_id`` in it from the start) fed by ``/tf`` or, with
``pose_source`` ``ground_truth``, by the simulator's true pose, so the room stays put when the
odometry drifts. Scans are stamped on a grid of ``1 / scan_rate`` (``laser.ScanGrid``) from the
first tick the chain exists, not at the timer's jitter; a scan waits in a ``FrameQueue`` until
the chain covers its last beam (as a real laser publishes after its sweep). A clock jumping
back or changing source restarts the grid, empties the queue and forgets the dynamic links.
Scan k's noise is drawn from ``default_rng([seed, k])``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
import math
import time
from typing import Any

from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import LaserScan

from planar_robot import PACKAGE, adapters
from planar_robot._typing import SECOND_NS
from planar_robot.frames import ExtrapolationError, FrameError, FrameGraph
from planar_robot.laser import (
    MAX_BEAMS,
    LaserSpec,
    LaserSpecError,
    ScanGrid,
    cast_scan,
    measure,
    scan_intensities,
    scan_rng,
)
from planar_robot.nodes.clock_jumps import on_jump_back
from planar_robot.nodes.common import (
    ConfigError,
    ThrottledWarnings,
    declare,
    installed_file,
    require,
    run,
)
from planar_robot.nodes.laser_mount import declare_laser_mount
from planar_robot.nodes.tf import FrameListener, StaticFrameBroadcaster
from planar_robot.qos import SENSOR, STATE
from planar_robot.room import load_room
from planar_robot.scan_chain import EXPIRED, FULL, TOO_OLD, FrameQueue, lookup_scan

DEFAULT_ROOM = 'data/room.yaml'
MAX_RATE = 1000.0
WALL_TICK = 0.02
"""s of wall time between two looks at what is due besides the node clock's timer."""
POSE_SOURCES = ('tf', 'ground_truth')
RUNTIME = ('range_noise_stddev', 'dropout_probability')
"""The parameters that may change while the node runs."""


@dataclass(frozen=True)
class _Pending:
    index: int
    """k: the scan's number on the grid (its noise stream)."""
    stamp_ns: int


class LaserSim(Node):
    """Scans of a room from the laser's pose in the frame chain; the mount on /tf_static."""

    def __init__(self) -> None:
        super().__init__('laser_sim')
        room_file = declare(self, 'room_file', installed_file(DEFAULT_ROOM),
                            'room YAML (walls and boxes) the laser sees', read_only=True)
        global_frame = declare(self, 'global_frame', '',
                               "frame the room is placed in; '' = the room file's frame "
                               "(pose_source tf) or ground truth's (ground_truth)",
                               read_only=True)
        self.pose_source = declare(self, 'pose_source', 'tf',
                                   "where the laser's pose comes from: 'tf' (/tf, /tf_static) "
                                   "or 'ground_truth' (the true pose on ground_truth)",
                                   read_only=True)
        require(self.pose_source in POSE_SOURCES, 'pose_source',
                f'must be one of {list(POSE_SOURCES)}, got {self.pose_source!r}')
        laser = declare_laser_mount(self)
        self.frame_id, base_frame, mount_pose = laser.frame_id, laser.base_frame, laser.pose
        prefix = laser.prefix
        rate = declare(self, 'scan_rate', 10.0, 'scans per second (Hz)', read_only=True,
                       min_value=0.0, max_value=MAX_RATE)
        beams = declare(self, 'beams', 361, 'beams per scan', read_only=True, min_value=2,
                        max_value=MAX_BEAMS, integer=True)
        angle_min = declare(self, 'angle_min', -math.pi / 2,
                            'angle of the first beam (rad, laser frame)', read_only=True)
        angle_max = declare(self, 'angle_max', math.pi / 2,
                            'angle of the last beam (rad, laser frame)', read_only=True)
        range_min = declare(self, 'range_min', 0.02,
                            'shortest range (m): a closer hit reports -inf', read_only=True,
                            min_value=0.0)
        range_max = declare(self, 'range_max', 30.0,
                            'longest range (m): nothing within it reports +inf',
                            read_only=True, min_value=0.0)
        require(rate > 0.0, 'scan_rate', f'must be > 0 Hz, got {rate}')
        time_increment = declare(
            self, 'time_increment', 1.0 / (rate * beams),
            's between beams (default 1 / (scan_rate * beams), a rotating mirror); 0: every '
            'beam at the stamp; negative: beam N-1 first', read_only=True)
        scan_time = declare(self, 'scan_time', 1.0 / rate,
                            'time between scans (s), as sent (default 1 / scan_rate)',
                            read_only=True, min_value=0.0)
        noise = declare(self, 'range_noise_stddev', 0.0,
                        'Gaussian range noise (m, standard deviation) on every hit',
                        min_value=0.0, max_value=10.0)
        dropout = declare(self, 'dropout_probability', 0.0,
                          'chance of each beam to be dropped (reported NaN)',
                          min_value=0.0, max_value=1.0)
        self.seed = declare(self, 'seed', 0, 'seed of the noise: scan k draws from '
                            'default_rng([seed, k])', read_only=True, min_value=0,
                            max_value=2**62, integer=True)
        intensities = declare(self, 'intensities', False,
                              'send intensities (hit_intensity per return, 0 elsewhere)',
                              read_only=True)
        hit_intensity = declare(self, 'hit_intensity', 1.0, 'intensity of every return',
                                read_only=True)
        wait = declare(self, 'wait_timeout', 0.5,
                       's a scan may wait for its frames after its sweep before it is dropped',
                       read_only=True, min_value=0.0, max_value=60.0)
        queue_size = declare(self, 'queue_size', 20, 'scans waiting for frames, at most',
                             read_only=True, min_value=1, max_value=10000, integer=True)
        history = declare(self, 'buffer_length', 10.0, 'frame history kept (s)',
                          read_only=True, min_value=0.1, max_value=3600.0)

        self.base_frame = base_frame
        require(math.isfinite(time_increment), 'time_increment', 'must be finite')
        sweep = (beams - 1) * abs(time_increment)
        require(sweep <= 1.0 / rate + 1e-12, 'time_increment',
                f'{beams - 1} x {abs(time_increment):g} s = {sweep:g} s exceeds the scan '
                f'period 1 / scan_rate = {1.0 / rate:g} s: the sweeps would overlap')
        try:
            spec = LaserSpec.spanning(
                beams, angle_min, angle_max, range_min=range_min, range_max=range_max,
                time_increment=time_increment, scan_time=scan_time, range_noise_stddev=noise,
                dropout_probability=dropout,
                hit_intensity=hit_intensity if intensities else None)
        except LaserSpecError as exc:
            raise ConfigError(f'parameter {exc.field!r}: {exc.detail}') from None
        require(bool(room_file), 'room_file',
                f'no default: {PACKAGE} is not installed (run `make setup`); set it')
        try:
            room = load_room(room_file)
        except ValueError as exc:
            raise ConfigError(f"parameter 'room_file': {exc}") from None
        self._truth = self.pose_source == 'ground_truth'
        self.global_frame = (prefix + global_frame if global_frame
                             else '' if self._truth else prefix + room.frame)
        """'' until the first ground truth names it (ground_truth, no global_frame)."""
        require(self.global_frame not in (self.frame_id, base_frame), 'global_frame',
                f'must differ from frame_id and base_frame, got {self.global_frame!r}')

        self.spec = spec.as_sent()
        """What goes on the wire (float32 fields), so the beams cast are the beams sent."""
        self.caster = room.caster
        self._sweep = self.spec.sweep_ns()
        self.wait_ns = int(round(wait * SECOND_NS))
        self.graph = FrameGraph(history_ns=int(round(history * SECOND_NS)))
        self.graph.set_transform(base_frame, self.frame_id, 0, mount_pose, static=True)
        self.grid = ScanGrid(rate)
        self._queue: FrameQueue[_Pending] = FrameQueue(queue_size, self.wait_ns)
        self._cleared_ns = 0
        """System time (ns) of the last clock jump: ground truth received before it is void."""
        self._dropped = 0
        self._warn = ThrottledWarnings(self.get_logger())
        self._chain_started = False
        self._started_ns = self._now_ns()

        self._scan_pub = self.create_publisher(LaserScan, 'scan', SENSOR)
        self._static_tf = StaticFrameBroadcaster(self)
        self._static_tf.send([adapters.pose_to_transform(mount_pose, base_frame, self.frame_id,
                                                         self._started_ns)])
        if self._truth:
            self._truth_sub = self.create_subscription(Odometry, 'ground_truth',
                                                       self.on_truth, STATE)
        else:
            self.frames = FrameListener(self, self.graph, on_update=self.process)
        self._timer = self.create_timer(1.0 / rate, self.tick)
        self._jump_handle = on_jump_back(self, self._on_time_jump)
        # and on the wall clock: a clock held until these scans come out fires no timer
        self._wall_timer = self.create_timer(WALL_TICK, self.tick,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        s = self.spec
        where = repr(self.global_frame) if self.global_frame else "ground truth's frame"
        self.get_logger().info(
            f'{room_file}: {room.segments.shape[0]} segments in {where}; '
            f'{s.beams} beams {s.angle_min:.4f} .. {s.angle_max:.4f} rad, '
            f'{s.range_min:g} .. {s.range_max:g} m, {rate:g} Hz, time_increment '
            f'{s.time_increment:.6g} s; mount {base_frame} -> {self.frame_id} = '
            f'{mount_pose.tolist()}; noise {s.range_noise_stddev:g} m, dropout '
            f'{s.dropout_probability:g} (seed {self.seed})')

    def tick(self) -> None:
        """Issue the scans due on the grid (starting it once the chain exists); cast them."""
        now = self._now_ns()
        if now <= 0:
            return  # use_sim_time and no /clock yet
        last = self.grid.last_ns
        if last is not None and now < last:  # the system clock stepped back: rcl reports no jump
            self._on_time_jump(f'time jumped back {(last - now) / SECOND_NS:.3f} s')
        if not self.grid.started:
            if not self._connected(now):
                return
            # k / scan_rate s from the chain's first sample (or a wait_timeout ago): the same
            # stamps whenever this node saw it (a simulated clock at any pace)
            period = round(SECOND_NS / self.grid.rate_hz)
            span = self.graph.time_range(self.base_frame)
            first = now if span is None else max(span[0], now - self.wait_ns)
            self.grid.start(-(-first // period) * period)
            self._chain_started = True
        due, skipped = self.grid.due(now, self._queue.size)
        if skipped:
            self._warn('skipped', f'the clock leapt {skipped} scan periods ahead: those '
                       'scans are skipped')
        for index, stamp in due:
            pushed = self._queue.push(_Pending(index, stamp), stamp + self._sweep[1])
            if pushed is not None:
                self._drop(pushed[0], FULL, f'the queue is full ({self._queue.size} scans '
                           'waiting for frames)')
        self.process()

    def _on_time_jump(self, what: str) -> None:
        """The clock went back or changed source (``what``): restart the grid, drop the rest."""
        self._warn('time', f'{what}: the scan grid restarts, waiting scans and dynamic links '
                   'are dropped')
        self.grid.reset()
        self._queue.clear()
        if self._truth:
            self.graph.clear(keep_static=True)  # the mount stays
            self._cleared_ns = time.time_ns()
        else:
            self.frames.clear()  # the mount stays; /tf received before the jump is dropped

    def on_truth(self, msg: Odometry, info: Mapping[str, Any]) -> None:
        """A true pose of the base into the graph; one received before the last jump is dropped."""
        if 0 < info['received_timestamp'] < self._cleared_ns:
            return
        world, child = msg.header.frame_id, msg.child_frame_id
        try:
            stamp_ns, pose = adapters.odometry_to_pose(msg)
            restarted = self.graph.set_transform(world, child, stamp_ns, pose)
        except (FrameError, ValueError) as exc:
            self._warn('bad truth', f'ignored ground truth {world!r} -> {child!r}: {exc}')
            return
        if restarted:
            self._warn('restart', f'time went backwards on ground truth {world!r} -> '
                       f'{child!r}: its history restarts')
        if not self.global_frame:
            self.global_frame = world
        self.process()

    def _connected(self, now: int) -> bool:
        """Whether the chain ``global_frame <- frame_id`` exists (at some time)."""
        if not self.global_frame:
            if now - self._started_ns >= self.wait_ns:
                self._warn('no chain', 'no scans yet: no ground truth on '
                           f'{self._truth_sub.topic_name!r}')
            return False
        try:
            self.graph.lookup(self.global_frame, self.frame_id, now)
        except ExtrapolationError:
            return True
        except FrameError as exc:
            if now - self._started_ns >= self.wait_ns:
                self._warn('no chain', f'no scans yet: no transform {self.global_frame!r} <- '
                           f'{self.frame_id!r}: {exc}', warn=self._chain_started)
            return False
        return True

    def process(self) -> None:
        """Publish the waiting scans the chain covers, oldest first; drop the expired ones."""
        self._queue.process(self._now_ns(), self.scan, self._publish, self._dropped_by_queue)

    def _publish(self, item: _Pending, msg: LaserScan) -> None:
        self._scan_pub.publish(msg)

    def _dropped_by_queue(self, item: _Pending, kind: str, exc: Exception) -> None:
        if kind == TOO_OLD:
            self._drop(item, kind, f'older than every sample: {exc}')
        elif kind == EXPIRED:
            self._drop(item, kind, f'no transform {self.global_frame!r} <- {self.frame_id!r} '
                       f'{self.wait_ns / SECOND_NS:g} s after its sweep: {exc}')
        else:
            self._drop(item, kind, str(exc))

    def scan(self, item: _Pending) -> LaserScan:
        """The scan ``item``: each beam cast from its time's pose; ``FrameError`` until then."""
        s = self.spec
        laser2world = lookup_scan(self.graph, self.global_frame, self.frame_id, item.stamp_ns,
                                  s.beams, s.time_increment)
        rng = (scan_rng(self.seed, item.index)
               if s.range_noise_stddev > 0.0 or s.dropout_probability > 0.0 else None)
        ranges = measure(cast_scan(self.caster, laser2world, s), s, rng)
        return adapters.laser_scan(ranges, self.frame_id, item.stamp_ns, s.angle_min,
                                   s.angle_increment, s.range_min, s.range_max, s.scan_time,
                                   s.time_increment, scan_intensities(ranges, s))

    def _drop(self, item: _Pending, kind: str, reason: str) -> None:
        self._dropped += 1
        self._warn(kind, f'dropped the scan stamped {item.stamp_ns / SECOND_NS:.3f} s '
                   f'({self._dropped} dropped so far): {reason}')

    def _candidate(self, params: list[Parameter]) -> LaserSpec:
        values = {name: self.get_parameter(name).value for name in RUNTIME}
        values.update({p.name: p.value for p in params if p.name in RUNTIME})
        return replace(self.spec, **{k: float(v) for k, v in values.items()})

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        try:
            self._candidate(params)
        except (LaserSpecError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        self.spec = self._candidate(params)
        self.get_logger().info('parameters set: ' + ', '.join(
            f'{p.name}={p.value}' for p in params))

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds


def main(args: Sequence[str] | None = None) -> int:
    """Entry point: ``laser_sim --ros-args -p room_file:=... -p beams:=361``."""
    return run(LaserSim, args)


if __name__ == '__main__':
    raise SystemExit(main())
