"""Running the package's executables in private ROS domains (used by the demo and the tests).

Every child gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and dies with the process that
started it (``die_with_parent``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
import contextlib
import ctypes
import functools
import os
from pathlib import Path
import shutil
import signal
import subprocess
import threading
import time
from typing import IO, Any

from planar_robot import PACKAGE
from planar_robot.shutdown import STACKS_SIGNAL

STOP_TIMEOUT = 10.0
"""Seconds a process gets to exit after SIGINT before it is killed."""
STACKS_WAIT = 1.0
"""Seconds ``Process.stop`` gives the stacks to be written before it kills."""


class NotInstalledError(FileNotFoundError):
    """The package or one of its executables is not installed (run ``make setup``)."""


DDS_PROFILE = 'config/fastdds.xml'
"""The package's Fast DDS profile (quick discovery), under its share folder."""


def dds_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """``FASTRTPS_DEFAULT_PROFILES_FILE``: the package's profile; empty if set or not installed."""
    env = os.environ if base is None else base
    if env.get('FASTRTPS_DEFAULT_PROFILES_FILE'):
        return {}
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        profile = Path(get_package_share_directory(PACKAGE)) / DDS_PROFILE
    except PackageNotFoundError:
        return {}
    return {'FASTRTPS_DEFAULT_PROFILES_FILE': str(profile)} if profile.is_file() else {}


def domain_env(domain_id: int, base: dict[str, str] | None = None) -> dict[str, str]:
    """A child environment on ``domain_id`` with discovery on loopback only (quick: dds_env)."""
    env = dict(os.environ if base is None else base)
    env.update(dds_env(env))
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    return env


def executable(name: str) -> str:
    """Path of a package executable, resolved as ``ros2 run planar_robot NAME`` resolves it."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        path = Path(get_package_prefix(PACKAGE)) / 'lib' / PACKAGE / name
    except PackageNotFoundError:
        raise NotInstalledError(f'{PACKAGE} is not installed: run `make setup` and '
                                '`source setup.bash`') from None
    if not os.access(path, os.X_OK):
        raise NotInstalledError(f'{path} is not an executable: run `make setup`')
    return str(path)


def param_value(value: Any) -> str:
    """``value`` as YAML for ``-p name:=value``; numbers all floats if one is (no mixed arrays)."""
    import yaml

    if isinstance(value, os.PathLike):
        value = os.fspath(value)
    elif isinstance(value, (list, tuple)):
        value = list(value)
        numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        if numbers and any(isinstance(v, float) for v in value):
            value = [float(v) for v in value]
    text = yaml.safe_dump(value, default_flow_style=True, width=float('inf')).strip()
    return text.removesuffix('...').strip()


def ros_args(params: Mapping[str, Any] | None = None, remaps: Mapping[str, str] | None = None,
             namespace: str | None = None, node_name: str | None = None) -> list[str]:
    """``--ros-args`` for ``params`` (``-p``), ``remaps`` (``-r``), namespace and name, or []."""
    args: list[str] = []
    if namespace is not None:
        args += ['-r', f'__ns:={namespace}']
    if node_name is not None:
        args += ['-r', f'__node:={node_name}']
    for source, target in (remaps or {}).items():
        args += ['-r', f'{source}:={target}']
    for name, value in (params or {}).items():
        args += ['-p', f'{name}:={param_value(value)}']
    return ['--ros-args', *args] if args else []


ORPHAN_SIGNAL = signal.SIGKILL
"""What a started process gets when its starter dies: nothing outlives a claimed domain."""
SETPRIV = shutil.which('setpriv')
"""util-linux's ``setpriv``; without it a ``preexec_fn`` makes ``subprocess`` fork, not vfork."""
PR_SET_PDEATHSIG = 1
"""prctl(2) option: the signal the calling process gets when its parent thread exits."""
_spawner_lock = threading.Lock()
_spawner: ThreadPoolExecutor | None = None


def _die_with(prctl: Any, parent: int) -> None:
    """In the child, before exec: ``ORPHAN_SIGNAL`` once ``parent`` dies (libc's ``prctl``)."""
    if prctl(PR_SET_PDEATHSIG, int(ORPHAN_SIGNAL), 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), 'prctl(PR_SET_PDEATHSIG) failed')
    if os.getppid() != parent:  # it died between fork and prctl
        os.kill(os.getpid(), ORPHAN_SIGNAL)


def die_with_parent(argv: Sequence[str], **popen_kwargs: Any) -> subprocess.Popen[str]:
    """``subprocess.Popen(argv, **popen_kwargs)`` whose child gets ``ORPHAN_SIGNAL`` on our death.

    The kernel sends it when the *thread* that forked the child exits, so calls off the main
    thread fork from one long-lived spawner thread. It does not survive a set-user-ID ``exec``.
    """
    if SETPRIV is not None:
        popen = functools.partial(subprocess.Popen, [
            SETPRIV, '--pdeathsig', ORPHAN_SIGNAL.name, '--', *argv], **popen_kwargs)
    else:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
        popen = functools.partial(subprocess.Popen, argv, preexec_fn=functools.partial(
            _die_with, prctl, os.getpid()), **popen_kwargs)
    if threading.current_thread() is threading.main_thread():
        return popen()
    global _spawner
    with _spawner_lock:
        if _spawner is None:
            _spawner = ThreadPoolExecutor(max_workers=1, thread_name_prefix='planar_robot_spawn')
    return _spawner.submit(popen).result()


class Process:
    """A package executable started in its own session; stdout and stderr go to a log file.

    ``prefix`` (``ip netns exec hostA``) must exec the executable, so signals reach it;
    ``label``: its ``name`` in messages (default the executable's).
    """

    def __init__(self, name: str, args: list[str], env: dict[str, str], log_dir: Path,
                 log_name: str | None = None, prefix: Sequence[str] = (),
                 label: str | None = None) -> None:
        self.name = label or name
        self.argv = [*prefix, executable(name), *args]
        log_dir.mkdir(parents=True, exist_ok=True)
        self.log_path = log_dir / (log_name or f'{name}-{time.monotonic_ns()}.log')
        self._log: IO[str] = open(self.log_path, 'w', encoding='utf-8')  # noqa: SIM115
        self.popen = die_with_parent(self.argv, env=env, stdout=self._log,
                                     stderr=subprocess.STDOUT, text=True,
                                     start_new_session=True)

    @property
    def output(self) -> str:
        """Everything it printed so far."""
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(encoding='utf-8', errors='replace')

    def tail(self, lines: int = 15) -> str:
        """The last lines of its output, indented."""
        text = self.output.splitlines()
        return '\n'.join(f'    {line}' for line in text[-lines:]) or '    (no output)'

    def exited(self) -> int | None:
        """The exit status if it has exited, else None."""
        return self.popen.poll()

    def wait(self, timeout: float) -> int:
        """Wait up to ``timeout`` s for it to exit; its status (``TimeoutExpired`` otherwise)."""
        return self.popen.wait(timeout=timeout)

    def stop(self, sig: int = signal.SIGINT, timeout: float = STOP_TIMEOUT) -> int:
        """Send ``sig``; after ``timeout`` s ``STACKS_SIGNAL`` (where it hung), SIGKILL; status."""
        if self.popen.poll() is None:
            self.popen.send_signal(sig)
            try:
                self.popen.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.popen.send_signal(STACKS_SIGNAL)
                with contextlib.suppress(subprocess.TimeoutExpired):
                    self.popen.wait(timeout=STACKS_WAIT)
                if self.popen.poll() is None:
                    self.popen.kill()
                self.popen.wait()
        self._log.close()
        return self.popen.returncode
