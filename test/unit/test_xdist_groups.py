"""``make test`` relies on ``--dist loadgroup``: an ``xdist_group`` runs on one worker only.

test_demo's tests share one demo run per group (a session fixture); spread over the workers,
each worker would make the run again (pytest 9.2 with pytest-xdist 3.8 did: the lab demo ran
three times).
"""

from __future__ import annotations

import os
from pathlib import Path
import re
import subprocess
import sys

TESTS = """
import pytest

@pytest.mark.xdist_group('one')
@pytest.mark.parametrize('i', range(6))
def test_grouped(i):
    pass

@pytest.mark.parametrize('i', range(6))
def test_free(i):
    pass
"""


def test_a_group_runs_on_one_worker(tmp_path: Path) -> None:
    (tmp_path / 'test_groups.py').write_text(TESTS)
    env = dict(os.environ, PYTEST_DISABLE_PLUGIN_AUTOLOAD='1')
    proc = subprocess.run(
        [sys.executable, '-m', 'pytest', '-p', 'xdist', '-n', '3', '--dist', 'loadgroup', '-v',
         '-p', 'no:cacheprovider', str(tmp_path)],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    grouped = re.findall(r'\[(gw\d+)\].*PASSED \S*test_grouped\[\d\](@\w+)?', proc.stdout)
    assert len(grouped) == 6, proc.stdout
    assert {suffix for _, suffix in grouped} == {'@one'}, proc.stdout
    assert len({worker for worker, _ in grouped}) == 1, proc.stdout
