"""The pytest plugin of planar_robot (a ``pytest11`` entry point named after this module).

The entry point has the module's name, so ``-p planar_robot.testing.plugin`` or
``pytest_plugins`` registers it once, not twice. It registers the fixtures of
``planar_robot.testing.fixtures`` and attaches the logs of a failing test's processes to its
report; a run that uses none of its fixtures is left as it was started.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from planar_robot.processes import Process
from planar_robot.testing.fixtures import (  # noqa: F401 (fixtures registered from here)
    RUN,
    domain_id,
    node,
    ros_context,
    ros_env,
    sim_clock,
    spawn,
    spin,
)

LOG_CHARS = 20_000
"""At most this many characters of each process's log (its end) go into a report."""


def _log_section(proc: Process) -> tuple[str, str]:
    """A report section: the (end of the) log of ``proc``, titled with its state and path."""
    status = proc.exited()
    state = 'running' if status is None else f'exit status {status}'
    text = proc.output
    if len(text) > LOG_CHARS:
        text = f'[... {len(text) - LOG_CHARS} characters cut]\n' + text[-LOG_CHARS:]
    title = f'log of {proc.name} (pid {proc.popen.pid}, {state}; {proc.log_path})'
    return title, text or '(no output)'


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> Iterator[None]:
    """A failing test's report gets the log of every process its ``spawn`` started."""
    outcome = yield
    report = outcome.get_result()
    run = item.stash.get(RUN, None)
    if run is None or not report.failed or item.stash.get(_ATTACHED, False):
        return
    item.stash[_ATTACHED] = True  # once per test: setup/call, or teardown if only it failed
    for proc in run.processes:
        report.sections.append(_log_section(proc))


_ATTACHED = pytest.StashKey[bool]()
