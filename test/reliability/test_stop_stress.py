"""Stop stress (issue 23): every kind of process stopped as ``ros2 launch`` stops it, many times.

Each round starts one of every kind in one process group (as ``ros2 launch`` runs its
children), with ``LOAD_PROCS`` busy loops taking CPU, waits until all are up, then stops the
group one way: ``SIGINT`` (the terminal's Ctrl-C to the group), ``SIGTERM`` (a ``kill`` of the
group) or ``double`` (the terminal's SIGINT, then launch's own SIGINT to each process 0-100 ms
later). Then launch's escalation: SIGTERM to each process still alive ``SIGTERM_AFTER`` s
after the stop, SIGKILL ``SIGKILL_AFTER`` s after that. A hang is a process still alive at
launch's SIGTERM. Prints hangs N/M, the slowest exit, and the slowest per kind and way.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
import os
from pathlib import Path
import random
import re
import signal
import subprocess
import sys
import time
from typing import IO

import pytest

from planar_robot.shutdown import EXIT_BACKSTOP
from planar_robot.testing.fixtures import executable

ROUNDS = 31
"""Rounds of every kind (the first has no bag to play yet): 309 stops."""
WAYS = ('SIGINT', 'SIGTERM', 'double')
LOAD_PROCS = 1
"""Busy loops beside the nodes, at the nodes' priority: one of the machine's two cores."""
STARTUP = 90.0
"""Seconds a round's processes get to be up (ten Python processes starting on loaded cores)."""
SIGTERM_AFTER = 5.0
"""``ros2 launch``'s ``sigterm_timeout`` (default 5 s): SIGTERM to a process still alive."""
SIGKILL_AFTER = 5.0
"""``ros2 launch``'s ``sigkill_timeout`` (default 5 s): then SIGKILL."""
FORWARD_DELAY = 0.1
"""Launch forwards its SIGINT this long after the terminal's at most (uniform in 0..this)."""
SEED = 23
POLL = 0.01


@dataclass(frozen=True)
class Kind:
    """One kind of process: its executable, arguments and the line it logs once it is up."""

    name: str
    args: tuple[str, ...]
    ready: str


def kinds(bag_dir: Path, round_index: int) -> list[Kind]:
    """Every kind of the package's long-running processes, for round ``round_index``."""
    out = bag_dir / f'bag{round_index}'
    found = [
        Kind('diffdrive_sim', (), 'late commands'),
        Kind('scan_replayer', (), 'mount base_link -> laser'),
        Kind('laser_sim', (), 'segments in'),
        Kind('scan_to_world', (), 'projecting scans'),
        Kind('scan_to_map', (), 'mapping scans into'),
        Kind('sim_clock', (), '/clock from'),
        Kind('drive_script', ('--ros-args', '-p', 'start_delay:=0.0'), 't0_ns='),
        Kind('foxglove_server', ('--ros-args', '-p', 'port:=0'), 'in Foxglove'),
        Kind('bag_record', ('-o', str(out), '--topics', '/odom', '/tf', '/scan'),
             'recording to'),
    ]
    previous = bag_dir / f'bag{round_index - 1}'
    if round_index > 0:
        found.append(Kind('bag_play', (str(previous), '--loop'), 'matched'))
    return found


@dataclass
class Stop:
    """One process stopped: how, how long it took, its status, whether launch had to escalate."""

    kind: str
    way: str
    seconds: float
    status: int | None
    hung: bool
    log: Path
    stack: str = ''
    """Where a hung process was (gdb, native frames of the package's libraries)."""


@pytest.fixture
def cpu_load() -> Iterator[None]:
    """``LOAD_PROCS`` busy loops for the test's duration."""
    hogs = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
            for _ in range(LOAD_PROCS)]
    yield
    for hog in hogs:
        hog.kill()
        hog.wait()


def start_group(round_kinds: list[Kind], env: dict[str, str],
                logs: Path) -> list[tuple[Kind, subprocess.Popen[str], Path, IO[str]]]:
    """Every kind started in one new process group (the first one leads it)."""
    started: list[tuple[Kind, subprocess.Popen[str], Path, IO[str]]] = []
    group = 0
    for kind in round_kinds:
        log_path = logs / f'{kind.name}-{time.monotonic_ns()}.log'
        log = open(log_path, 'w', encoding='utf-8')  # noqa: SIM115 (closed after the round)
        proc = subprocess.Popen([executable(kind.name), *kind.args], env=env, stdout=log,
                                stderr=subprocess.STDOUT, text=True, process_group=group)
        group = group or proc.pid
        started.append((kind, proc, log_path, log))
    return started


def stop_group(started: list[tuple[Kind, subprocess.Popen[str], Path, IO[str]]], way: str,
               rng: random.Random) -> list[Stop]:
    """Stop the group ``way``, escalate as launch does; one ``Stop`` per process."""
    group = os.getpgid(started[0][1].pid)
    at = time.monotonic()
    os.killpg(group, signal.SIGTERM if way == 'SIGTERM' else signal.SIGINT)
    if way == 'double':
        for _kind, proc, _path, _log in sorted(started, key=lambda _: rng.random()):
            time.sleep(rng.uniform(0.0, FORWARD_DELAY / len(started)))
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
    ended: dict[int, float] = {}
    hung: set[int] = set()
    stacks: dict[int, str] = {}
    escalated = killed = False
    while len(ended) < len(started):
        now = time.monotonic()
        for _kind, proc, _path, _log in started:
            if proc.pid not in ended and proc.poll() is not None:
                ended[proc.pid] = now - at
        if not escalated and now - at >= SIGTERM_AFTER:
            escalated = True
            for _kind, proc, _path, _log in started:
                if proc.poll() is None:
                    hung.add(proc.pid)
                    stacks[proc.pid] = native_stack(proc.pid)
                    proc.send_signal(signal.SIGTERM)
        if not killed and now - at >= SIGTERM_AFTER + SIGKILL_AFTER:
            killed = True
            for _kind, proc, _path, _log in started:
                if proc.poll() is None:
                    proc.kill()
        time.sleep(POLL)
    for _kind, _proc, _path, log in started:
        log.close()
    return [Stop(kind.name, way, ended[proc.pid], proc.returncode, proc.pid in hung, path,
                 stacks.get(proc.pid, '')) for kind, proc, path, _log in started]


def native_stack(pid: int) -> str:
    """Where ``pid``'s threads are (gdb): their Python frames, and native ROS and DDS ones."""
    where = subprocess.run(['gdb', '-p', str(pid), '-batch', '-iex', 'set auto-load safe-path /',
                            '-ex', 'thread apply all py-bt', '-ex', 'thread apply all bt'],
                           capture_output=True, text=True, check=False).stdout
    keep = re.compile(r'^Thread |^  File |eprosima|rmw|rcl_|Py_Final')
    return '\n'.join(line[:200] for line in where.splitlines() if keep.search(line))


def wait_up(started: list[tuple[Kind, subprocess.Popen[str], Path, IO[str]]]) -> list[str]:
    """Wait until every process logged its ready line; the names of those that did not."""
    deadline = time.monotonic() + STARTUP
    pending = list(started)
    while pending and time.monotonic() < deadline:
        pending = [s for s in pending if s[1].poll() is None
                   and s[0].ready not in s[2].read_text(errors='replace')]
        time.sleep(0.1)
    return [s[0].name for s in started if s[1].poll() is not None] + [s[0].name
                                                                     for s in pending]


def report(stops: list[Stop], show: Callable[[str], None]) -> None:
    """Print hangs N/M, the slowest exit, and the slowest per kind and way."""
    hangs = sum(s.hung for s in stops)
    slowest = max(stops, key=lambda s: s.seconds)
    forced = [s for s in stops if 'leaving at once' in s.log.read_text(errors='replace')]
    backstop = [s for s in stops if backstopped(s)]
    lines = [f'stop stress: hangs {hangs}/{len(stops)}; slowest exit {slowest.seconds:.2f} s '
             f'({slowest.kind}, {slowest.way}); left at once by the watchdog or a further '
             f'signal {len(forced)} ({", ".join(f"{s.kind} {s.way}" for s in forced) or "-"}), '
             f'by the backstop {len(backstop)} '
             f'({", ".join(f"{s.kind} {s.way}" for s in backstop) or "-"}); '
             f'load {LOAD_PROCS} busy loop(s)']
    for name in dict.fromkeys(s.kind for s in stops):
        cells = []
        for way in WAYS:
            mine = [s.seconds for s in stops if s.kind == name and s.way == way]
            if mine:
                cells.append(f'{way} n={len(mine)} max {max(mine):.2f} s')
        lines.append(f'  {name:16s} ' + '; '.join(cells))
    show('\n'.join(lines))


@pytest.mark.slow
def test_every_kind_stops_within_the_bound_as_launch_stops_it(
        ros_env: dict[str, str], tmp_path: Path, cpu_load: None,
        capsys: pytest.CaptureFixture[str]) -> None:
    rng = random.Random(SEED)
    logs = tmp_path / 'logs'
    logs.mkdir()
    stops: list[Stop] = []
    late: list[str] = []

    def show(text: str) -> None:
        with capsys.disabled():
            print(f'\n{text}', flush=True)

    began = time.monotonic()
    for r in range(ROUNDS):
        way = WAYS[r % len(WAYS)]
        started = start_group(kinds(tmp_path, r), ros_env, logs)
        not_up = wait_up(started)
        late += [f'round {r}: {name} not up' for name in not_up]
        done = [s for s in stop_group(started, way, rng) if s.kind not in not_up]
        stops += done
        slowest = max((s.seconds for s in done), default=0.0)
        show(f'round {r + 1}/{ROUNDS} ({way}): {len(done)} stops, slowest {slowest:.2f} s, '
             f'hangs {sum(s.hung for s in stops)} so far ({time.monotonic() - began:.0f} s)')

    report(stops, show)
    bad = [f'{s.kind} ({s.way}): exit {s.status} after {s.seconds:.2f} s'
           + (' HUNG' if s.hung else '') + f'\n{tail(s.log)}\n{s.stack}'
           for s in stops if s.hung or (s.status != 0 and not backstopped(s))]
    assert not bad, '\n'.join(bad)
    assert len(stops) >= 300, late


def backstopped(stop: Stop) -> bool:
    """Whether ``stop`` ended at faulthandler's backstop (a teardown that held the GIL), in time.

    Its status is ``EXIT_BACKSTOP`` by design (README, "What a stop guarantees"); counted in
    the figures, not a failure, unless it also came too late (``hung``).
    """
    return stop.status == EXIT_BACKSTOP and 'Timeout (' in stop.log.read_text(errors='replace')


def tail(path: Path, lines: int = 12) -> str:
    """The end of a log, indented."""
    text = path.read_text(errors='replace').splitlines()[-lines:]
    return '\n'.join(f'    {line}' for line in text) or '    (no output)'

