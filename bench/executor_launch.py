"""Bench-side launcher: a node's executable on the executor a benchmark compares.

Each node chooses its executor in code (its module's ``EXECUTOR``: ``'events'``, rclpy's
EventsExecutor, or ``'single'``, the SingleThreadedExecutor); the package has no switch for
it. A benchmark that compares the two puts ``prefix(kind, EXECUTOR)`` before the executable's
path (``EXECUTOR`` imported from the node's module)::

    [*prefix('events', EXECUTOR), executable('diffdrive_sim'), '--ros-args', ...]

Nothing when the node chose ``kind`` itself (the executable as users run it); else it runs
``python bench/executor_launch.py events <lib>/planar_robot/diffdrive_sim ...``: the entry
point ``diffdrive_sim`` (``planar_robot.entry.run_main``, as ``ros2 run`` has it) with
``planar_robot.nodes.diffdrive_sim.EXECUTOR`` set to ``events`` first.
"""

from __future__ import annotations

import importlib
from pathlib import Path
import sys

KINDS = ('events', 'single')
"""The executors a node can spin (``planar_robot.nodes.common.make_executor``)."""
_asked: dict[str, str] = {}


def prefix(kind: str, chosen: str) -> list[str]:
    """The command before the executable of a node that chose ``chosen``, to spin ``kind``."""
    if kind not in KINDS:
        raise ValueError(f'executor {kind!r} is not one of {KINDS}')
    return [] if kind == chosen else [sys.executable, str(Path(__file__).resolve()), kind]


def launch() -> int:
    """The node module's ``main`` with its ``EXECUTOR`` set (called by ``run_main``)."""
    node = importlib.import_module(_asked['module'])
    if not hasattr(node, 'EXECUTOR'):
        raise SystemExit(f'{_asked["module"]} chooses no EXECUTOR: nothing to set')
    node.EXECUTOR = _asked['kind']
    return int(node.main() or 0)


def main() -> int:
    """``executor_launch.py KIND EXECUTABLE [ARGS...]``; the node's exit status."""
    if len(sys.argv) < 3 or sys.argv[1] not in KINDS:
        raise SystemExit(f'usage: {sys.argv[0]} {{{",".join(KINDS)}}} EXECUTABLE [ARGS...]')
    kind, path, *args = sys.argv[1:]
    name = Path(path).name
    _asked.update(kind=kind, module=f'planar_robot.nodes.{name}')
    sys.argv = [path, *args]  # what rclpy.init reads, as the executable would have it
    from planar_robot.entry import run_main

    # run_main sets up the entry point's environment, then calls this module's launch().
    return run_main(__name__, name, 'launch')


if __name__ == '__main__':
    raise SystemExit(main())
