"""Load (issue 7): 1 kHz wheel commands, 10k msg/s into bag_record, two systems side by side.

Every case is ``slow`` (``make reliability``); together they take about 3 minutes. The load
comes from ``load_publisher.py`` in a process of its own, so this process is never the
bottleneck. The figures are printed (shown even without ``-s``) and the goals asserted with
stated bounds. The timing goals (odom rate and gaps) hold on a machine the suite has to
itself: each case measures the CPU other processes took meanwhile and a failure says it.
Run: ``source setup.bash && python -m pytest -m slow test/reliability/test_load.py``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
import contextlib
import json
import os
from pathlib import Path
import re
import signal
import struct
import subprocess
import sys
import time
from typing import Any

from load_publisher import speeds, step_lags  # beside this file, on pytest's path
from mcap.reader import make_reader
from nav_msgs.msg import Odometry
import numpy as np
import psutil
import pytest
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import PointCloud2

from planar_robot import adapters
from planar_robot.bag.reader import BagReader
from planar_robot.domains import claim_domain_ids
from planar_robot.processes import Process, domain_env
from planar_robot.qos import SENSOR, STATE
from planar_robot.testing.fixtures import collect, wait_for

pytestmark = pytest.mark.slow

PUBLISHER = Path(__file__).with_name('load_publisher.py')
STARTUP = 20.0
"""Seconds for processes to start and discover each other (discovery alone: up to 2.5 s)."""
S = 1_000_000_000
MB = 2**20
SEPARATION = 0.5
EXACT = 1e-9


@pytest.fixture
def show(capsys: pytest.CaptureFixture[str]) -> Callable[[str], None]:
    """``show(text)``: print a figure past pytest's capture."""

    def _show(text: str) -> None:
        with capsys.disabled():
            print(f'\n{text}', flush=True)

    return _show


class LoadPublisher:
    """``load_publisher.py`` as a process; its JSON events parsed from its output."""

    def __init__(self, args: list[str], env: dict[str, str], log: Path) -> None:
        self.log = log
        self._fh = open(log, 'w', encoding='utf-8')  # noqa: SIM115 (closed in stop)
        self.popen = subprocess.Popen([sys.executable, str(PUBLISHER), *args], env=env,
                                      stdout=self._fh, stderr=subprocess.STDOUT, text=True)

    def events(self) -> dict[str, dict[str, Any]]:
        self._fh.flush()
        out = {}
        for line in self.log.read_text(encoding='utf-8').splitlines():
            if line.startswith('{'):
                event = json.loads(line)
                out[event['event']] = event
        return out

    def output(self) -> str:
        self._fh.flush()
        return self.log.read_text(encoding='utf-8')

    def stop(self) -> None:
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(10)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait()
        self._fh.close()


@pytest.fixture
def publisher(ros_env: dict[str, str], tmp_path: Path) -> Iterator[Callable[..., LoadPublisher]]:
    """Start ``load_publisher.py ARGS`` in this test's domain; stopped after the test."""
    started: list[LoadPublisher] = []

    def _start(*args: str, env: dict[str, str] | None = None) -> LoadPublisher:
        pub = LoadPublisher(list(args), env or ros_env,
                            tmp_path / f'load_publisher_{len(started)}.log')
        started.append(pub)
        return pub

    yield _start
    for pub in started:
        pub.stop()


def finished(pub: LoadPublisher, timeout: float, spin: Callable[[float], None],
             every: Callable[[], None] | None = None) -> dict[str, dict[str, Any]]:
    """Spin until the publisher exits 0 (``every()`` between spins); its events."""
    deadline = time.monotonic() + timeout
    while pub.popen.poll() is None:
        assert time.monotonic() < deadline, f'publisher still running:\n{pub.output()}'
        spin(0.02)
        if every is not None:
            every()
    assert pub.popen.returncode == 0, pub.output()
    return pub.events()


def segment_twist(k: Any, left: float, right: float, step: float,
                  cycle: int = 4) -> tuple[Any, Any]:
    """Body (v m/s, w rad/s) of load_publisher's segment ``k`` speeds (arrays or ints)."""
    vl, vr = speeds(k, left, right, step, cycle)
    return (vl + vr) / 2.0, (vr - vl) / SEPARATION


def rss(proc: psutil.Process) -> int:
    return proc.memory_info().rss


def _cpu_s(proc: psutil.Process) -> float:
    times = proc.cpu_times()
    return times.user + times.system


class Meter:
    """Once a second: the target's RSS and CPU time, and the machine's CPU time not ours.

    "Others" is the machine's busy CPU time less that of the target, the load publisher and
    this process: other processes competing for the CPUs (other test runs, builds). The
    timing goals hold on a machine the load suite has to itself; a failure says how busy it
    was.
    """

    def __init__(self, target: psutil.Process, *ours: psutil.Process) -> None:
        self.target = target
        self.ours = [target, psutil.Process(), *ours]
        self.samples: list[tuple[int, int, float, float, float]] = []
        self._next = 0.0

    def add(self, proc: psutil.Process) -> None:
        self.ours.append(proc)

    def sample(self, force: bool = False) -> None:
        if not force and time.monotonic() < self._next:
            return
        self._next = time.monotonic() + 1.0
        machine = psutil.cpu_times()
        busy = sum(machine) - machine.idle - getattr(machine, 'iowait', 0.0)
        ours = 0.0
        for proc in self.ours:
            with contextlib.suppress(psutil.Error):
                ours += _cpu_s(proc)
        self.samples.append((time.time_ns(), rss(self.target), _cpu_s(self.target), ours,
                             busy))

    def window(self, t0: int, t1: int) -> dict[str, float]:
        """Figures over the samples taken between wall times ``t0`` and ``t1`` (ns)."""
        inside = [x for x in self.samples if t0 <= x[0] <= t1]
        (w0, r0, c0, o0, b0), (w1, r1, c1, o1, b1) = inside[0], inside[-1]
        wall = (w1 - w0) / S
        return {'rss_start': r0, 'rss_end': r1, 'rss_peak': max(x[1] for x in inside),
                'cpu': (c1 - c0) / wall, 'others': max(0.0, (b1 - b0) - (o1 - o0)) / wall}


def busy_note(figures: dict[str, float]) -> str:
    return (f'other processes used {figures["others"]:.2f} of {os.cpu_count()} CPUs '
            f'(load average {os.getloadavg()[0]:.2f})')


# -- 1. 1 kHz wheel commands for 60 s ------------------------------------------------------

COMMAND_RATE = 1000.0
COMMAND_DURATION = 60.0
ODOM_RATE = 50.0
RATE_SHORTFALL = 0.01
"""Odom may run at most this fraction below its rate (ticks skipped by a late timer)."""
MAX_GAP_TICKS = 10
"""Largest odom stamp gap allowed between the timer's ticks, in periods (200 ms; the
receive gap, the observer's, is printed). Measured on 2 otherwise idle CPUs: 27 ms
(wheel_cmd), 40 ms (Float64 pairs); see docs/reliability.md for runs under contention."""
SEGMENT = 0.1
"""Seconds between speed steps: 600 steps a minute, each a delivery lag sample."""
CYCLE = 50
"""Segments before the speeds repeat (5 s): a stall of up to that is still told apart."""
MAX_LAG = 0.05
"""Longest a speed step may take from its first command's stamp to being applied by the sim:
50 ms, two and a half odom ticks (the sim's GC pauses reach 25 ms). A command up to
``cmd_timeout`` (0.5 s) late would still be applied, on arrival (``look_back`` 0), with a
warning past one tick (20 ms) saying how late; one later is dropped. The goal: none dropped,
every step applied, none later than ``MAX_LAG`` (the stall of issue 15 was 334 ms)."""
LATE = re.compile(r'applied on arrival, ([0-9.]+) s after its stamp')
"""The sim's warning for a command applied more than a tick after its stamp."""
RSS_GROWTH = 20 * MB
"""Generous bound on the sim's RSS growth over the minute (goal: flat)."""


@pytest.mark.parametrize('kind', ['wheel_cmd', 'float64'])
def test_1khz_wheel_commands_for_60s_keep_odom_rate_and_memory_flat(
        kind: str, spawn: Any, node: Any, spin: Any, publisher: Any, show: Any) -> None:
    """1 kHz stamped ``wheel_cmd`` (JointState), or 1 kHz ``wheel_*/velocity`` pairs.

    The speeds step every ``SEGMENT`` s; from the odom samples the sim publishes at each
    speed change, the lag of every step (command stamp -> applied) is measured.
    """
    odoms: list[tuple[int, int, float, float]] = []  # stamp, received, v, w

    def on_odom(msg: Odometry) -> None:
        odoms.append((adapters.stamp_to_ns(msg.header.stamp), time.time_ns(),
                      msg.twist.twist.linear.x, msg.twist.twist.angular.z))

    node.create_subscription(Odometry, 'odom', on_odom, STATE)
    sim = spawn('diffdrive_sim', '--ros-args', '-p', f'publish_rate:={ODOM_RATE}',
                '-p', f'wheel_separation:={SEPARATION}')
    wait_for(lambda: len(odoms) > 5, STARTUP, spin=spin)
    ps = psutil.Process(sim.popen.pid)
    idle_rss = rss(ps)
    left, right, step = 0.2, 0.1, 0.002
    pub = publisher('commands', '--rate', str(COMMAND_RATE), '--duration',
                    str(COMMAND_DURATION), '--kinds', kind, '--left', str(left),
                    '--right', str(right), '--step', str(step), '--segment', str(SEGMENT),
                    '--cycle', str(CYCLE))
    meter = Meter(ps, psutil.Process(pub.popen.pid))
    events = finished(pub, COMMAND_DURATION + 2 * STARTUP, spin, meter.sample)
    start, done = events['start'], events['done']
    # t1: the last command was sent (the robot stops cmd_timeout later)
    t0, t1 = start['t0_ns'], start['t0_ns'] + round(done['elapsed_s'] * S)
    step_ns = np.array(done['step_ns'], dtype=np.int64)
    assert done['acked'], done
    assert len(step_ns) == round(COMMAND_DURATION / SEGMENT), len(step_ns)
    fig = meter.window(t0 + S, t1)  # from 1 s into the load: the start RSS includes warm-up

    rows = [o for o in odoms if t0 <= o[0] <= t1]
    every = np.array([o[0] for o in rows], dtype=np.int64)  # stamps, exact (not via float)
    got = np.array(rows)
    assert np.all(np.diff(every) > 0), 'odom stamps must increase'
    lags, tick = step_lags(every, got[:, 2], got[:, 3], step_ns.tolist(),
                           lambda k: segment_twist(k, left, right, step, CYCLE), CYCLE)
    never = int(np.isnan(lags).sum())
    seen = lags[~np.isnan(lags)]
    assert len(seen), 'no speed step was applied'
    lag_max, lag_p99, lag_p50 = seen.max(), np.percentile(seen, 99), np.median(seen)
    worst = int(np.nanargmax(lags)) + 1
    # the timer's ticks (not the samples at speed changes): rate and gaps
    ticks = got[tick]
    stamps = every[tick]
    received = np.array([o[1] for o in rows], dtype=np.int64)[tick]
    rate = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / S)
    missed = round((stamps[-1] - stamps[0]) / S * ODOM_RATE) + 1 - len(stamps)
    gaps = np.diff(stamps) / S
    stamp_gap, gap_p99 = gaps.max(), np.percentile(gaps, 99)
    receive_gap = np.diff(received).max() / S
    # every tick more than MAX_LAG into a segment shows that segment's twist
    k = np.searchsorted(step_ns, stamps, side='right') - 1
    inside = (k >= 0) & (stamps - step_ns[np.maximum(k, 0)] > MAX_LAG * S) & (stamps <= t1)
    v, w = segment_twist(k[inside], left, right, step, CYCLE)
    v_errs, w_errs = np.abs(ticks[inside, 2] - v), np.abs(ticks[inside, 3] - w)
    v_err, w_err = v_errs.max(), w_errs.max()
    wrong = np.flatnonzero((v_errs > EXACT) | (w_errs > EXACT))
    wrong_at = [(round((stamps[inside][i] - t0) / S, 3), round(ticks[inside, 2][i], 4),
                 round(ticks[inside, 3][i], 4)) for i in wrong[:8]]
    warnings = [line for line in sim.output.splitlines() if 'WARN' in line or 'ERROR' in line]
    dropped = [line for line in warnings if 'dropped' in line]
    # the sim's own word on lateness past a tick (throttled: the first of each second)
    late = [float(m.group(1)) for m in map(LATE.search, warnings) if m]
    other = [line for line in warnings if not LATE.search(line)]
    what = 'wheel_cmd' if kind == 'wheel_cmd' else 'wheel_left/right Float64 pairs'
    busy = busy_note(fig)
    show(f'1 kHz {what}: published {done["published"]} in {done["elapsed_s"]:.2f} s '
         f'({done["rate"]:.1f} Hz, publisher max lateness {done["max_late_s"] * 1e3:.1f} ms)\n'
         f"  delivery: {len(lags)} speed steps, {never} never applied; lag (first command's "
         f'stamp -> applied by the sim) p50 {lag_p50 * 1e3:.2f} ms, p99 {lag_p99 * 1e3:.2f} '
         f'ms, longest {lag_max * 1e3:.2f} ms (step {worst}, at '
         f'{(step_ns[min(worst, len(step_ns) - 1)] - t0) / S:.1f} s)\n'
         f'  odom: {len(stamps)} ticks (+ {len(got) - len(stamps)} samples at speed changes), '
         f'rate {rate:.3f} Hz (goal {ODOM_RATE:g}), {missed} ticks missed, stamp gap p99 '
         f'{gap_p99 * 1e3:.1f} ms, largest {stamp_gap * 1e3:.1f} ms, largest receive gap '
         f'{receive_gap * 1e3:.1f} ms\n'
         f'  diffdrive_sim RSS: idle {idle_rss / MB:.1f} MB, load start (+1 s) '
         f'{fig["rss_start"] / MB:.1f} MB, end {fig["rss_end"] / MB:.1f} MB (growth '
         f'{(fig["rss_end"] - fig["rss_start"]) / MB:+.2f} MB, peak {fig["rss_peak"] / MB:.1f} '
         f'MB); CPU share {fig["cpu"] * 100:.0f} %\n'
         f'  segment twist check: {int(inside.sum())} ticks, |v err| {v_err:.1e}, '
         f'|w err| {w_err:.1e}, {len(wrong)} wrong (t s, v, w): {wrong_at}; sim warnings: '
         f'{len(warnings)} ({len(dropped)} of dropped commands, {len(late)} of late ones, '
         f'latest {max(late, default=0.0) * 1e3:.1f} ms)\n  {busy}')
    assert abs(done['rate'] / COMMAND_RATE - 1.0) < 0.01, done
    assert not dropped, '\n'.join(dropped[:10])
    assert never == 0, f'{never} speed steps never applied; {busy}'
    assert lag_max <= MAX_LAG, busy
    assert max(late, default=0.0) <= MAX_LAG, busy
    assert rate > (1.0 - RATE_SHORTFALL) * ODOM_RATE, busy
    assert stamp_gap < MAX_GAP_TICKS / ODOM_RATE, busy
    # The receive gap (printed) is the observer's: this test process and its DDS delivery,
    # not the simulator, whose timing the stamp gap and the rate measure.
    assert fig['rss_end'] - fig['rss_start'] < RSS_GROWTH
    assert inside.sum() >= 0.4 * COMMAND_DURATION * ODOM_RATE  # 2 or 3 ticks of 5 a segment
    assert v_err < EXACT and w_err < EXACT, wrong_at
    assert not other, '\n'.join(other[:10])


# -- 2. 10k msg/s into bag_record for 30 s ------------------------------------------------

RECORD_DURATION = 30.0
STREAMS = {'/load/a': ('Float64', 5000.0), '/load/b': ('Float64', 3000.0),
           '/load/c': ('Odometry', 2000.0)}
DEPTH = 10_000
"""Publisher history (reliable keep-last): 2 s or more of each stream."""


def recorded_values(bag: Path) -> dict[str, list[float]]:
    """Sequence numbers recorded per topic (Float64 ``data``, Odometry ``x``), in log order.

    Read with the mcap library (CRCs checked), not the project's reader.
    """
    values: dict[str, list[float]] = {name: [] for name in STREAMS}
    files = sorted(bag.glob('*.mcap'))
    assert files, f'no .mcap file in {bag}'
    for path in files:
        with open(path, 'rb') as fh:
            for _, channel, message in make_reader(fh, validate_crcs=True).iter_messages():
                if channel.topic not in values:
                    continue
                if STREAMS[channel.topic][0] == 'Float64':  # CDR header, then the double
                    values[channel.topic].append(struct.unpack_from('<d', message.data, 4)[0])
                else:
                    values[channel.topic].append(
                        deserialize_message(message.data, Odometry).pose.pose.position.x)
    return values


def test_10k_msgs_per_s_for_30s_recorded_equals_published_per_topic(
        spawn: Any, publisher: Any, tmp_path: Path, show: Any) -> None:
    bag = tmp_path / 'load'
    rec = spawn('bag_record', '-o', str(bag), '--topics', *STREAMS, '--status-interval', '5')
    ps = psutil.Process(rec.popen.pid)
    args = ['counter', '--duration', str(RECORD_DURATION), '--depth', str(DEPTH)]
    for name, (kind, rate) in STREAMS.items():
        args += ['--topic', f'{name}:{kind}:{rate:g}']
    pub = publisher(*args)
    meter = Meter(ps, psutil.Process(pub.popen.pid))

    def sample(_: float) -> None:
        meter.sample()
        time.sleep(0.05)

    events = finished(pub, RECORD_DURATION + 3 * STARTUP, sample)
    meter.sample(force=True)
    start, done = events['start'], events['done']
    fig = meter.window(start['t0_ns'], time.time_ns())
    assert all(done['acked'].values()), done
    assert rec.stop(signal.SIGINT) == 0, rec.output
    values = recorded_values(bag)
    with BagReader(bag) as reader:  # the summary's counts agree (metadata, bag_info)
        assert not reader.problems, reader.problems
        assert {n: reader.topics[n].count for n in STREAMS} == {
            n: len(v) for n, v in values.items()}

    lines = [f'bag_record at {done["rate"]:.0f} msg/s for {done["elapsed_s"]:.1f} s '
             f'(publisher max burst {done["max_burst_s"] * 1e3:.1f} ms), depth {DEPTH}:']
    main = {}
    for name, got in values.items():
        seq = [x for x in got if x >= 0]
        main[name] = seq
        warm = len(got) - len(seq)
        lines.append(f'  {name} ({STREAMS[name][0]}, {STREAMS[name][1]:g}/s): published '
                     f'{done["published"][name]}, recorded {len(seq)}, lost '
                     f'{done["published"][name] - len(seq)} (+ {warm} warm-up recorded)')
    size = sum(p.stat().st_size for p in bag.iterdir())
    lines.append(f'  recorder CPU share {fig["cpu"] * 100:.0f} %, RSS '
                 f'{fig["rss_start"] / MB:.1f} -> {fig["rss_end"] / MB:.1f} MB; bag '
                 f'{size / MB:.1f} MB; {busy_note(fig)}')
    show('\n'.join(lines))
    for name, seq in main.items():
        # a recorded warm-up message proves the reader matched before message 0
        assert len(values[name]) > len(seq), f'{name}: no warm-up recorded'
        assert len(seq) == done['published'][name], name
        assert seq == [float(i) for i in range(done['published'][name])], name
    assert abs(done['rate'] / sum(r for _, r in STREAMS.values()) - 1.0) < 0.01


# -- 3. two systems in two domains --------------------------------------------------------

SYSTEMS = {
    'a': {'pose': (0.0, 0.0, 0.0), 'left': 0.3, 'right': 0.3},  # straight along x
    'b': {'pose': (5.0, -7.0, -0.785), 'left': -0.2, 'right': 0.2},  # in place, turning
}
DRIVE = 3.0
"""Seconds each system is driven."""
DRIVE_RATE = 50.0
"""Hz of its wheel_cmd stream."""
UNKNOWN = '_NODE_NAME_UNKNOWN_'
"""rmw's name for an endpoint whose node is not discovered yet."""
CMD_TIMEOUT = 0.5
"""diffdrive_sim's default: the robot stops this long after the last command's stamp."""


class System:
    """One copy of the system in a domain: its processes and a listener node."""

    def __init__(self, label: str, domain_id: int, log_dir: Path) -> None:
        self.label, self.domain_id = label, domain_id
        self.env = domain_env(domain_id)
        self.ctx = Context()
        import rclpy

        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node(f'listener_{label}', context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.odoms = collect(self.node, Odometry, 'odom', STATE)
        self.clouds = collect(self.node, PointCloud2, 'cloud', SENSOR)
        self.procs: list[Process] = []
        self.log_dir = log_dir

    def start(self, publisher: Callable[..., LoadPublisher]) -> None:
        cfg = SYSTEMS[self.label]
        x, y, theta = cfg['pose']
        for exe, params in (('diffdrive_sim', [f'initial_pose:=[{x}, {y}, {theta}]',
                                               f'wheel_separation:={SEPARATION}']),
                            ('scan_replayer', []), ('scan_to_world', [])):
            args = ['--ros-args', '-r', f'__node:={exe}_{self.label}']
            for p in params:
                args += ['-p', p]
            self.procs.append(Process(exe, args, self.env, self.log_dir / self.label))
        self.pub = publisher('commands', '--rate', str(DRIVE_RATE), '--duration', str(DRIVE),
                             '--kinds', 'wheel_cmd', '--left', str(cfg['left']), '--right',
                             str(cfg['right']), '--step', '0', env=self.env)

    def spin(self, period: float) -> None:
        self.executor.spin_once(timeout_sec=period)

    def expected(self) -> dict[str, list[str]]:
        """Node names publishing each topic in this system, and every node (``*``)."""
        own = {exe: f'{exe}_{self.label}' for exe in ('diffdrive_sim', 'scan_replayer',
                                                       'scan_to_world')}
        commands = f'load_publisher_{self.pub.popen.pid}'
        return {
            '/odom': [own['diffdrive_sim']], '/tf': [own['diffdrive_sim']],
            '/wheel_cmd': [commands], '/scan': [own['scan_replayer']],
            '/tf_static': [own['scan_replayer']], '/cloud': [own['scan_to_world']],
            '*': sorted([*own.values(), commands, f'listener_{self.label}']),
        }

    def graph(self) -> dict[str, list[str]]:
        """What this system's listener sees now, keyed as ``expected()``."""
        seen = {topic: sorted(i.node_name for i in self.node.get_publishers_info_by_topic(
            topic)) for topic in self.expected() if topic != '*'}
        seen['*'] = sorted(n for n, _ in self.node.get_node_names_and_namespaces())
        return seen

    def close(self) -> None:
        for proc in self.procs:
            proc.stop()
        self.executor.shutdown()
        self.node.destroy_node()
        self.ctx.try_shutdown()


def test_two_systems_in_two_domains_do_not_cross_talk(publisher: Any, tmp_path: Path,
                                                        show: Any) -> None:
    with contextlib.ExitStack() as stack:
        ids = stack.enter_context(claim_domain_ids(2))
        systems = [System(label, did, tmp_path / 'logs') for label, did in zip(SYSTEMS, ids)]
        for system in systems:
            stack.callback(system.close)
        for system in systems:
            system.start(publisher)

        def spin_all(period: float) -> None:
            for system in systems:
                system.spin(period / len(systems))

        # while they drive, each listener's graph holds its own system only
        foreign: dict[str, set[str]] = {s.label: set() for s in systems}
        complete = {s.label: False for s in systems}
        deadline = time.monotonic() + DRIVE + 2 * STARTUP
        while any(s.pub.popen.poll() is None for s in systems):
            assert time.monotonic() < deadline, [s.pub.output() for s in systems]
            for system in systems:
                want, seen = system.expected(), system.graph()
                for key, names in seen.items():
                    # an endpoint seen before its node's name is UNKNOWN: still counted
                    foreign[system.label] |= set(names) - set(want[key]) - {UNKNOWN}
                    assert len(names) <= len(want[key]), (system.label, key, names)
                running = system.pub.popen.poll() is None
                complete[system.label] |= running and seen == want
            spin_all(0.1)
        for system in systems:
            assert system.pub.popen.returncode == 0, system.pub.output()
        # the robots have stopped (cmd_timeout) and clouds have flowed in both
        wait_for(lambda: all(len(s.clouds) >= 5 and s.odoms
                             and s.odoms[-1].twist.twist.linear.x == 0.0
                             and s.odoms[-1].twist.twist.angular.z == 0.0
                             for s in systems), STARTUP, spin=spin_all)
        show('two systems, domains ' + ', '.join(f'{s.label}={s.domain_id}' for s in systems)
             + f'; foreign names seen: {foreign}')
        for system in systems:
            cfg = SYSTEMS[system.label]
            poses = np.array([adapters.odometry_to_pose(m)[1] for m in system.odoms])
            v = np.array([m.twist.twist.linear.x for m in system.odoms])
            w = np.array([m.twist.twist.angular.z for m in system.odoms])
            v_cmd = (cfg['left'] + cfg['right']) / 2.0
            w_cmd = (cfg['right'] - cfg['left']) / SEPARATION
            frames = {m.header.frame_id for m in system.clouds}
            show(f'  {system.label}: nodes {system.expected()["*"]}; {len(system.odoms)} odoms, '
                 f'v in {sorted({float(x) for x in v})}, w in {sorted({float(x) for x in w})}, '
                 f'end pose '
                 f'{poses[-1].round(4).tolist()}; {len(system.clouds)} clouds in '
                 f'{sorted(frames)}')
            assert not foreign[system.label], (system.label, foreign)
            assert complete[system.label], (system.label, system.expected(), system.graph())
            # only this system's commands: (0, 0) or exactly its own twist, ever
            moving = (v != 0.0) | (w != 0.0)
            assert moving.any(), system.label
            assert np.all(np.abs(v[moving] - v_cmd) < EXACT), system.label
            assert np.all(np.abs(w[moving] - w_cmd) < EXACT), system.label
            x0, y0, theta0 = cfg['pose']
            if w_cmd == 0.0:  # straight: heading kept, driven from the first command's stamp
                # to the last one's (DRIVE s less a period) + cmd_timeout, give or take the
                # publisher's lateness (< a period)
                assert np.abs(poses[:, 2] - theta0).max() < EXACT
                assert np.abs(poses[:, 1] - y0).max() < EXACT
                driven = DRIVE - 1.0 / DRIVE_RATE + CMD_TIMEOUT
                assert abs(poses[-1, 0] - x0 - v_cmd * driven) < v_cmd / DRIVE_RATE
            if v_cmd == 0.0:  # in place: position kept
                assert np.abs(poses[:, :2] - [x0, y0]).max() < EXACT
            assert frames == {'odom'}
