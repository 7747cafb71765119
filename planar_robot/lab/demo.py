"""lab_demo: the lab end to end. Live nodes, one bag per scenario, figures and a report.

``python -m planar_robot.lab.demo`` (``make demo``) runs the two scenarios of
``config/sensing.yaml`` and ``config/locomotion.yaml`` one after the other. Each runs in a
ROS domain of its own (claimed with the test fixtures' lock files, so parallel test runs are
never disturbed) with DDS on loopback, as separate processes started from the installed
executables (``lib/planar_robot/<exe>``, found as ``ros2 run`` finds them):

1. ``bag_record`` into ``<run>/bags/<scenario>``; then the scenario's nodes, each given
   ``--params-file robot.yaml --params-file <scenario>.yaml``;
2. once the recorder is subscribed to the scenario's topics: sensing waits for
   ``min_clouds`` clouds; locomotion starts ``drive_script`` (it waits for two ``wheel_cmd``
   subscribers: the simulator and the recorder) and waits for it to finish, plus ``settle``
   seconds of odometry;
3. stops everything (SIGINT, the recorder first) and checks every exit status.

Then it reads the bags back (``bagdata``, an independent reader), renders the figures
(``plot_bag.render_bag``), compares with the closed form (the configured poses and mount,
``kinematics.simulate`` / ``pose_at`` from the actions, aligned on the first ``wheel_cmd``
stamp) and writes ``<run>/report.md`` and ``<run>/report.json``.

``--locomotion-speedup K`` drives every action K times faster for 1/K of its duration: the
same arcs, so the same path and end pose, in 16/K s.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass, field
import datetime
import json
import os
from pathlib import Path
import signal
import sys
import time
from typing import IO, Any

import numpy as np
import yaml

from planar_robot import se2
from planar_robot._typing import SECOND_NS, Array, stamp_to_ns
from planar_robot.bag.errors import BagError
from planar_robot.lab import bagdata, plot_bag
from planar_robot.lab.figures import GIF_MAX_FRAMES
from planar_robot.processes import (
    Process,
    claim_domain_ids,
    domain_env,
)

__all__ = ['DemoError', 'Scenario', 'main']

PACKAGE = 'planar_robot'
SCENARIOS = ('sensing', 'locomotion')
RECORDER = 'bag_record'
STARTUP_TIMEOUT = 30.0
"""s for the recorder to subscribe to a scenario's topics (process start + discovery)."""
DRIVER_SUBSCRIBERS = 2
"""wheel_cmd subscribers drive_script waits for: the simulator and the recorder."""


class DemoError(RuntimeError):
    """A scenario that could not run; the message says which step and shows the logs."""


# -- configuration ------------------------------------------------------------------------


def share_dir() -> Path:
    """The installed ``share/planar_robot`` (``make setup`` / ``colcon build``)."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        return Path(get_package_share_directory(PACKAGE))
    except PackageNotFoundError:
        raise DemoError(f'{PACKAGE} is not installed: run `make setup` and '
                        '`source setup.bash`') from None


@dataclass(frozen=True)
class Scenario:
    """One scenario as its params file describes it (section ``lab_scenario``)."""

    name: str
    params_file: Path
    robot_file: Path
    description: str
    nodes: list[str]
    driver: str
    topics: list[str]
    min_clouds: int
    settle: float

    @classmethod
    def load(cls, config_dir: Path, name: str) -> Scenario:
        """Read ``<config_dir>/<name>.yaml`` (and check ``robot.yaml`` is there)."""
        params_file = config_dir / f'{name}.yaml'
        robot_file = config_dir / 'robot.yaml'
        for path in (params_file, robot_file):
            if not path.is_file():
                raise DemoError(f'{path}: no such file (run `make setup`)')
        try:
            p = plot_bag.node_params(params_file, 'lab_scenario')
        except (OSError, yaml.YAMLError, ValueError) as exc:
            raise DemoError(f'{params_file}: {exc}') from None
        if not p.get('nodes'):
            raise DemoError(f'{params_file}: lab_scenario.ros__parameters.nodes is missing')
        return cls(name, params_file, robot_file, str(p.get('description', name)),
                   [str(n) for n in p['nodes']], str(p.get('driver') or ''),
                   [str(t) for t in p.get('topics') or []], int(p.get('min_clouds', 0)),
                   float(p.get('settle', 0.0)))

    def node_params(self, node: str) -> dict[str, Any]:
        """Parameters of ``node`` from robot.yaml then this file (later entries win)."""
        params = plot_bag.node_params(self.robot_file, node)
        params.update(plot_bag.node_params(self.params_file, node))
        return params

    def ros_args(self) -> list[str]:
        """``--ros-args --params-file robot.yaml --params-file <scenario>.yaml``."""
        return ['--ros-args', '--params-file', str(self.robot_file),
                '--params-file', str(self.params_file)]


def speed_up(actions: Array, factor: float) -> Array:
    """Each action ``factor`` times faster for ``1/factor`` of its time: the same arcs."""
    out = np.array(actions, dtype=np.float64)
    out[:, :2] *= factor
    out[:, 2] /= factor
    return out


def write_actions(path: Path, actions: Array, note: str) -> Path:
    """An actions file drive_script reads (``drive_script: ros__parameters: actions:``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = [[float(v) for v in row] for row in actions]
    text = f'# {note}\n' + yaml.safe_dump(
        {'drive_script': {'ros__parameters': {'actions': rows}}}, default_flow_style=None)
    path.write_text(text, encoding='utf-8')
    return path


# -- domains and processes ----------------------------------------------------------------


class Monitor:
    """A small rclpy node in the scenario's domain: graph queries, odom stamps, cloud count."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        from planar_robot.qos import SENSOR, STATE

        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('lab_demo_monitor', context=self.context,
                                      enable_rosout=False, start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.clouds = 0
        self.last_odom_ns: int | None = None
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import PointCloud2

        self.node.create_subscription(Odometry, 'odom', self._on_odom, STATE)
        self.node.create_subscription(PointCloud2, 'cloud', self._on_cloud, SENSOR, raw=True)

    def _on_odom(self, msg: Any) -> None:
        self.last_odom_ns = stamp_to_ns(msg.header.stamp)

    def _on_cloud(self, raw: bytes) -> None:
        self.clouds += 1

    def now_ns(self) -> int:
        """The node clock's now, ns (the nodes' clock too: system time)."""
        return self.node.get_clock().now().nanoseconds

    def recorded_topics(self, topics: Sequence[str]) -> set[str]:
        """Which of ``topics`` the recorder is subscribed to now."""
        info = self.node.get_subscriptions_info_by_topic
        return {t for t in topics if any(i.node_name == RECORDER for i in info(t))}

    def spin(self, seconds: float) -> None:
        """Process callbacks for up to ``seconds``."""
        self.executor.spin_once(timeout_sec=seconds)

    def close(self) -> None:
        """Destroy the node and shut its context down."""
        self.executor.shutdown(timeout_sec=0)
        self.node.destroy_node()
        self.context.try_shutdown()


@dataclass
class Run:
    """One scenario's run: where its bag and logs went, what it drove."""

    scenario: Scenario
    domain_id: int
    bag: Path
    log_dir: Path
    wall_s: float = 0.0
    speedup: float = 1.0
    actions: Array | None = None
    actions_file: Path | None = None
    exits: dict[str, int] = field(default_factory=dict)


class Progress:
    """Timestamped progress lines on stdout."""

    def __init__(self, stream: IO[str] = sys.stdout) -> None:
        self.t0 = time.monotonic()
        self.stream = stream

    def __call__(self, msg: str) -> None:
        print(f'[{time.monotonic() - self.t0:5.1f} s] {msg}', file=self.stream, flush=True)


def _wait(monitor: Monitor, children: list[Process], done: Any, timeout: float,
          what: str, allowed_exits: Sequence[str] = ()) -> None:
    """Spin until ``done()`` is true; fail if a child dies or ``timeout`` s pass."""
    deadline = time.monotonic() + timeout
    while not done():
        for child in children:
            status = child.exited()
            if status is not None and not (child.name in allowed_exits and status == 0):
                raise DemoError(f'{child.name} exited with status {status} while waiting for '
                                f'{what}; its log ({child.log_path}):\n{child.tail()}')
        if time.monotonic() > deadline:
            logs = '\n'.join(f'  {c.name} ({c.log_path}):\n{c.tail(8)}' for c in children)
            raise DemoError(f'timed out after {timeout:g} s waiting for {what}\n{logs}')
        monitor.spin(0.05)


def run_scenario(scenario: Scenario, run_dir: Path, domain_id: int, say: Progress,
                 speedup: float = 1.0) -> Run:
    """Record one scenario through the live nodes; return where everything went."""
    tag = scenario.name
    run = Run(scenario, domain_id, run_dir / 'bags' / tag, run_dir / 'logs' / tag,
              speedup=speedup)
    run.bag.parent.mkdir(parents=True, exist_ok=True)
    env = domain_env(domain_id)
    started = time.monotonic()
    say(f'{tag}: {scenario.description} (ROS_DOMAIN_ID={domain_id}, loopback only)')
    monitor = Monitor(domain_id)
    children: list[Process] = []
    try:
        recorder = Process(RECORDER, ['-o', str(run.bag), '--polling-interval', '0.1',
                                    '--status-interval', '60', '-x', '^/parameter_events$'],
                         env, run.log_dir, log_name=f'{RECORDER}.log')
        children.append(recorder)
        for name in scenario.nodes:
            children.append(Process(name, scenario.ros_args(), env, run.log_dir,
                                    log_name=f'{name}.log'))
        say(f'{tag}: started {", ".join(c.name for c in children)}; logs in {run.log_dir}')
        _wait(monitor, children,
              lambda: monitor.recorded_topics(scenario.topics) == set(scenario.topics),
              STARTUP_TIMEOUT, f'the recorder to subscribe to {" ".join(scenario.topics)}')
        say(f'{tag}: recording {" ".join(scenario.topics)} to {run.bag}')
        if scenario.driver:
            _drive(scenario, run, monitor, children, env, say, speedup)
        if scenario.min_clouds:
            first = monitor.clouds
            _wait(monitor, children, lambda: monitor.clouds - first >= scenario.min_clouds,
                  STARTUP_TIMEOUT, f'{scenario.min_clouds} clouds')
            say(f'{tag}: {monitor.clouds - first} clouds published while recording')
    finally:
        # The recorder first, while everything is live; then the nodes.
        for child in children:
            run.exits[child.name] = child.stop()
        monitor.close()
    run.wall_s = time.monotonic() - started
    bad = {name: code for name, code in run.exits.items()
           if code not in (0, -signal.SIGINT)}
    if bad:
        raise DemoError(f'{tag}: processes exited badly {bad}; logs in {run.log_dir}')
    if not (run.bag / 'metadata.yaml').is_file():
        raise DemoError(f'{tag}: the recorder left no {run.bag / "metadata.yaml"}; see '
                        f'{run.log_dir / (RECORDER + ".log")}')
    say(f'{tag}: done in {run.wall_s:.1f} s, bag {run.bag}')
    return run


def _drive(scenario: Scenario, run: Run, monitor: Monitor, children: list[Process],
           env: dict[str, str], say: Progress, speedup: float) -> None:
    """Start the driver with the (sped-up) actions; wait for it and ``settle`` s of odom."""
    source = Path(str(scenario.node_params('drive_script').get(
        'actions_file', share_dir() / 'config' / 'lab_actions.yaml')))
    actions = plot_bag.load_actions(source)
    if speedup != 1.0:
        actions = speed_up(actions, speedup)
    run.actions = actions
    run.actions_file = write_actions(
        run.bag.parent.parent / 'params' / f'{scenario.name}_actions.yaml', actions,
        f'{source} sped up {speedup:g}x (the same arcs in 1/{speedup:g} of the time)')
    total = float(actions[:, 2].sum())
    driver = Process(scenario.driver, [*scenario.ros_args(), '-p',
                                     f'actions_file:={run.actions_file}', '-p',
                                     f'min_subscribers:={DRIVER_SUBSCRIBERS}'],
                   env, run.log_dir, log_name=f'{scenario.driver}.log')
    children.append(driver)
    say(f'{scenario.name}: {scenario.driver} drives {len(actions)} actions, {total:g} s '
        f'(speedup {speedup:g}x) from {run.actions_file}')
    _wait(monitor, children, lambda: driver.exited() is not None,
          total + STARTUP_TIMEOUT, f'{scenario.driver} to finish', (scenario.driver,))
    until = monitor.now_ns() + round(scenario.settle * SECOND_NS)
    _wait(monitor, children,
          lambda: monitor.last_odom_ns is not None and monitor.last_odom_ns >= until,
          STARTUP_TIMEOUT, f'{scenario.settle:g} s of odometry after the last action',
          (scenario.driver,))
    say(f'{scenario.name}: {scenario.driver} finished; robot at rest')


# -- analysis -----------------------------------------------------------------------------


def pose_error(measured: Array, expected: Array) -> dict[str, float]:
    """Components and norms of ``measured - expected`` (heading wrapped to (-pi, pi])."""
    d = np.asarray(measured, dtype=np.float64) - np.asarray(expected, dtype=np.float64)
    dtheta = float(se2.wrap_angle(d[2]))
    return {'dx': float(d[0]), 'dy': float(d[1]), 'distance': float(np.hypot(d[0], d[1])),
            'dtheta': dtheta}


def _pose_entry(measured: Array, expected: Array) -> dict[str, Any]:
    return {'measured': [float(v) for v in measured],
            'closed_form': [float(v) for v in expected],
            'error': pose_error(measured, expected)}


def analyse_sensing(data: bagdata.BagData, scenario: Scenario) -> dict[str, Any]:
    """Robot, laser and cloud from the bag against the configured pose and mount."""
    if not data.scans:
        raise DemoError(f'{data.path}: no LaserScan recorded')
    sim = scenario.node_params('diffdrive_sim')
    rep = scenario.node_params('scan_replayer')
    world = str(scenario.node_params('scan_to_world').get('global_frame', 'odom'))
    base = str(rep.get('base_frame', 'base_link'))
    base2world = np.asarray(sim['initial_pose'], dtype=np.float64)
    laser2base = np.asarray(rep['mount'], dtype=np.float64)
    laser2world_T = se2.pose_to_matrix(*base2world) @ se2.pose_to_matrix(*laser2base)
    graph = data.frame_graph()
    scan = next((s for s in reversed(data.scans)
                 if any(c.stamp_ns == s.stamp_ns for c in data.clouds)), data.scans[-1])
    try:
        measured_base = se2.matrix_to_pose(graph.lookup(world, base, scan.stamp_ns))
        measured_laser = se2.matrix_to_pose(graph.lookup(world, scan.frame_id, scan.stamp_ns))
    except ValueError as exc:
        raise DemoError(f'{data.path}: frames at the last scan: {exc}') from None
    out: dict[str, Any] = {
        'scan_stamp_ns': scan.stamp_ns,
        'beams': int(scan.ranges.size),
        'valid_beams': int(np.isfinite(scan.points()[:, 0]).sum()),
        'robot_pose': _pose_entry(measured_base, base2world),
        'laser_pose': _pose_entry(measured_laser, se2.matrix_to_pose(laser2world_T)),
    }
    cloud = next((c for c in reversed(data.clouds) if c.stamp_ns == scan.stamp_ns), None)
    if cloud is None:
        out['cloud'] = None
        return out
    pts = scan.points()
    index = cloud.index if cloud.index is not None else np.flatnonzero(np.isfinite(pts[:, 0]))
    expected = se2.transform_points(laser2world_T, pts[index])
    out['cloud'] = {
        'points': int(cloud.points.shape[0]),
        'frame_id': cloud.frame_id,
        'max_error_m': float(np.max(np.abs(cloud.points - expected))) if index.size else 0.0,
    }
    return out


def analyse_locomotion(data: bagdata.BagData, motion: plot_bag.Motion,
                       speedup: float) -> dict[str, Any]:
    """Final pose and trajectory from the bag against the closed form."""
    if data.odom is None:
        raise DemoError(f'{data.path}: no Odometry recorded')
    if data.commands is None:
        raise DemoError(f'{data.path}: no wheel_cmd recorded (drive_script started before '
                        'the recorder subscribed?)')
    boundary = motion.boundary_poses()
    t0_ns = int(data.commands.stamps_ns[0])
    t = (data.odom.stamps_ns - t0_ns).astype(np.float64) / SECOND_NS
    expected = motion.pose_at(t)
    d = data.odom.poses - expected
    position = np.hypot(d[:, 0], d[:, 1])
    heading = np.abs(se2.wrap_angle(d[:, 2]))
    after = t >= motion.duration
    return {
        'speedup': speedup,
        'actions': motion.actions.tolist(),
        'wheel_separation': motion.wheel_separation,
        'initial_pose': motion.pose0.tolist(),
        'boundary_poses': boundary.tolist(),
        'final_pose': _pose_entry(data.odom.poses[-1], boundary[-1]),
        'final_pose_stamp_s': float(t[-1]),
        'at_rest_poses': int(after.sum()),
        'trajectory': {
            't0_ns': t0_ns,
            'poses': int(t.size),
            'commands': int(data.commands.stamps_ns.size),
            'max_position_error_m': float(position.max()),
            'max_heading_error_rad': float(heading.max()),
        },
    }


def analyse(run: Run, max_frames: int, figures_dir: Path) -> dict[str, Any]:
    """Read the run's bag back, render its figures, compare with the closed form."""
    data = bagdata.load(run.bag)
    result: dict[str, Any] = {
        'description': run.scenario.description,
        'bag': str(run.bag),
        'domain_id': run.domain_id,
        'wall_s': run.wall_s,
        'logs': str(run.log_dir),
        'duration_s': data.duration_s,
        'counts': data.counts,
        'types': data.types,
    }
    motion = None
    if run.actions is not None:
        sim = run.scenario.node_params('diffdrive_sim')
        motion = plot_bag.Motion(np.asarray(sim['initial_pose'], dtype=np.float64),
                                 run.actions, float(sim.get('wheel_separation', 0.5)))
        result['actions_file'] = str(run.actions_file)
        result.update(analyse_locomotion(data, motion, run.speedup))
    if run.scenario.min_clouds:
        result.update(analyse_sensing(data, run.scenario))
    rendered = plot_bag.render_bag(data, figures_dir, motion, max_frames)
    result['figures'] = {name: str(path) for name, path in rendered.files.items()}
    return result


# -- report -------------------------------------------------------------------------------


def _fmt_pose(p: Sequence[float]) -> str:
    return f'({p[0]:.6f} m, {p[1]:.6f} m, {p[2]:.6f} rad)'


def _pose_rows(name: str, entry: dict[str, Any]) -> list[str]:
    e = entry['error']
    return [f'| {name} | {_fmt_pose(entry["measured"])} | {_fmt_pose(entry["closed_form"])} | '
            f'{e["distance"]:.3e} m | {e["dtheta"]:.3e} rad |']


def _rel(path: str, root: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(root.resolve()))
    except ValueError:
        return path


def render_report(report: dict[str, Any], run_dir: Path) -> str:
    """``report.md`` from the report dictionary (every number from the bags)."""
    lines = [f'# planar_robot lab run {report["created"]}', '',
             f'Run folder: `{run_dir}`. Every number below was read back from the bags '
             '(rosbags AnyReader, Jazzy types), not taken from the running nodes.', '']
    for name, s in report['scenarios'].items():
        lines += [f'## {name}', '', s['description'] + '.', '',
                  f'- bag: `{_rel(s["bag"], run_dir)}` ({sum(s["counts"].values())} messages, '
                  f'{s["duration_s"]:.2f} s; ROS_DOMAIN_ID {s["domain_id"]}; '
                  f'ran in {s["wall_s"]:.1f} s wall time)',
                  f'- logs: `{_rel(s["logs"], run_dir)}`']
        if 'actions_file' in s:
            lines.append(f'- actions: `{_rel(s["actions_file"], run_dir)}` '
                         f'(speedup {s["speedup"]:g}x)')
        lines.append('')
        if 'final_pose' in s:
            tr = s['trajectory']
            lines += ['| pose | measured (bag) | closed form | position error | heading error |',
                      '|---|---|---|---|---|']
            lines += _pose_rows('final (last /odom)', s['final_pose'])
            lines += ['', f'Trajectory: {tr["poses"]} /odom poses against `kinematics.pose_at` '
                      f'(t = stamp - first /wheel_cmd stamp, {tr["t0_ns"]} ns): max position '
                      f'error {tr["max_position_error_m"]:.3e} m, max heading error '
                      f'{tr["max_heading_error_rad"]:.3e} rad; {s["at_rest_poses"]} poses '
                      'after the last action.', '',
                      'Closed-form poses at the action boundaries (`kinematics.simulate`):', '',
                      '| k | x [m] | y [m] | theta [rad] |', '|---|---|---|---|']
            lines += [f'| {k} | {p[0]:.6f} | {p[1]:.6f} | {p[2]:.6f} |'
                      for k, p in enumerate(s['boundary_poses'])]
            lines.append('')
        if 'robot_pose' in s:
            lines += ['| pose in the global frame | measured (bag /tf) | closed form | '
                      'position error | heading error |', '|---|---|---|---|---|']
            lines += _pose_rows('robot base_link', s['robot_pose'])
            lines += _pose_rows('laser', s['laser_pose'])
            lines.append('')
            c = s.get('cloud')
            if c:
                lines += [f'Cloud (frame `{c["frame_id"]}`): {c["points"]} points of '
                          f'{s["valid_beams"]} valid beams ({s["beams"]} in the scan); max '
                          f'|cloud - T_closed_form * scan| = {c["max_error_m"]:.3e} m.', '']
        lines += ['| topic | type | messages |', '|---|---|---:|']
        lines += [f'| `{t}` | `{s["types"][t]}` | {n} |' for t, n in s['counts'].items()]
        lines += ['', 'Figures:', '']
        lines += [f'- {fig}: `{_rel(p, run_dir)}`' for fig, p in s['figures'].items()]
        lines.append('')
    bag = next(iter(report['scenarios'].values()))['bag']
    lines += ['## Look at the bags', '',
              f'- `bag_info {bag}` (after `source setup.bash`), or `ros2 bag info {bag}` on a '
              'ROS install; `bag_play` / `ros2 bag play` publish it again',
              f'- `plot_bag {bag} -o <folder>` renders these figures again',
              '- Foxglove: open the `.mcap` file inside a bag folder', '']
    return '\n'.join(lines)


# -- main ---------------------------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='lab_demo', description='Run the lab end to end: live nodes, bags, figures and '
                                     'a report under runs/<timestamp>/.')
    p.add_argument('--out', type=Path,
                   help='run folder (default runs/<timestamp> in the current directory)')
    p.add_argument('--scenario', choices=(*SCENARIOS, 'all'), default='all',
                   help='which scenario to run (default: both)')
    p.add_argument('--locomotion-speedup', type=float, default=1.0, metavar='K',
                   help='drive each action K times faster for 1/K of its time: the same '
                        'path in 16/K s (default 1)')
    p.add_argument('--max-frames', type=int, default=GIF_MAX_FRAMES,
                   help=f'animation frames at most (default {GIF_MAX_FRAMES})')
    p.add_argument('--config-dir', type=Path,
                   help='folder with robot.yaml and the scenario files '
                        '(default: the installed share/planar_robot/config)')
    return p


def _run_dir(out: Path | None) -> Path:
    if out is not None:
        return out
    base = Path('runs') / datetime.datetime.now().strftime('%Y%m%d-%H%M%S')
    path, i = base, 1
    while path.exists():
        path, i = base.with_name(f'{base.name}-{i}'), i + 1
    return path


def _terminate(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt(f'signal {signum}')


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``lab_demo`` / ``python -m planar_robot.lab.demo``; the exit status."""
    args = _parser().parse_args(argv)
    if not (np.isfinite(args.locomotion_speedup) and 0.0 < args.locomotion_speedup <= 16.0):
        print('lab_demo: error: --locomotion-speedup must be in (0, 16]', file=sys.stderr)
        return 2
    if args.max_frames < 2:
        print('lab_demo: error: --max-frames must be >= 2', file=sys.stderr)
        return 2
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # this process's monitor too
    signal.signal(signal.SIGTERM, _terminate)  # stop the children as Ctrl-C does
    names = SCENARIOS if args.scenario == 'all' else (args.scenario,)
    run_dir = _run_dir(args.out)
    say = Progress()
    try:
        config_dir = args.config_dir or share_dir() / 'config'
        scenarios = [Scenario.load(config_dir, name) for name in names]
        run_dir.mkdir(parents=True, exist_ok=True)
        say(f'lab demo: {", ".join(names)} -> {run_dir} (config {config_dir})')
        runs: list[Run] = []
        with claim_domain_ids(len(scenarios)) as ids:
            for scenario, did in zip(scenarios, ids):
                speedup = args.locomotion_speedup if scenario.driver else 1.0
                runs.append(run_scenario(scenario, run_dir, did, say, speedup))
        report: dict[str, Any] = {
            'created': datetime.datetime.now().isoformat(timespec='seconds'),
            'run_dir': str(run_dir), 'scenarios': {}}
        figures_dir = run_dir / 'figures'
        for run in runs:
            say(f'{run.scenario.name}: reading {run.bag} back, rendering figures')
            report['scenarios'][run.scenario.name] = analyse(run, args.max_frames, figures_dir)
    except (DemoError, BagError, OSError, ValueError) as exc:
        say(f'error: {exc}')
        return 1
    except KeyboardInterrupt:
        say(f'interrupted: every process stopped; partial results in {run_dir}')
        return 130
    (run_dir / 'report.json').write_text(json.dumps(report, indent=2) + '\n', encoding='utf-8')
    (run_dir / 'report.md').write_text(render_report(report, run_dir), encoding='utf-8')
    for name, s in report['scenarios'].items():
        if 'final_pose' in s:
            e = s['final_pose']['error']
            say(f'{name}: final pose {_fmt_pose(s["final_pose"]["measured"])}, closed form '
                f'{_fmt_pose(s["final_pose"]["closed_form"])}: error {e["distance"]:.2e} m, '
                f'{e["dtheta"]:.2e} rad')
        if s.get('cloud'):
            say(f'{name}: cloud of {s["cloud"]["points"]} points, max error vs closed form '
                f'{s["cloud"]["max_error_m"]:.2e} m')
        say(f'{name}: bag {s["bag"]}')
    say(f'figures: {figures_dir}')
    for path in sorted({p for s in report['scenarios'].values() for p in s['figures'].values()}):
        print(f'    {path}', flush=True)
    say(f'report: {run_dir / "report.md"}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
