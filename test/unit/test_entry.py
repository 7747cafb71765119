"""Console entry points: a missing Python dependency is one line naming it and its install."""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys

from ament_index_python.packages import get_package_share_directory
import pytest

from planar_robot.entry import EXIT_MISSING, split_ros_args


def run_without(module: str, entry: str, *argv: str) -> subprocess.CompletedProcess[str]:
    """Run ``planar_robot.entry.<entry>`` in a fresh interpreter where ``module`` is absent."""
    code = (f'import sys; sys.modules[{module!r}] = None; sys.argv = [{entry!r}, *{argv!r}]; '
            f'from planar_robot import entry; sys.exit(entry.{entry}())')
    return subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=60)


@pytest.mark.parametrize(('module', 'entry', 'package', 'how'), [
    ('rosbags', 'lab_demo', 'rosbags', 'requirements-workspace.txt'),
    ('mcap', 'bag_record', 'mcap', 'requirements-workspace.txt'),
    ('matplotlib', 'plot_bag', 'matplotlib', 'rosdep install'),
])
def test_a_missing_dependency_is_one_line(module: str, entry: str, package: str,
                                          how: str) -> None:
    done = run_without(module, entry, '--help')
    assert done.returncode == EXIT_MISSING
    assert done.stdout == ''
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith(f"{entry}: error: the Python package '{package}' is not "
                               'installed')
    assert how in lines[0]
    if how == 'requirements-workspace.txt':  # the installed copy, a path that exists
        path = lines[0].split('pip install -r ')[1].strip()
        assert path == str(Path(get_package_share_directory('planar_robot'))
                           / 'requirements-workspace.txt')
        assert Path(path).is_file()


def test_an_unexpected_missing_module_is_not_hidden() -> None:
    done = run_without('planar_robot.bag.writer', 'bag_record', '--help')
    assert done.returncode == 1
    assert 'Traceback' in done.stderr and 'planar_robot.bag.writer' in done.stderr


def test_with_everything_installed_the_tool_runs() -> None:
    done = run_without('no_such_module_at_all', 'bag_info', '--help')
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith('usage: bag_info')


@pytest.mark.parametrize(('given', 'seen'), [(None, '1'), ('2', '2')])
def test_a_tool_runs_with_one_blas_thread_unless_told(monkeypatch: pytest.MonkeyPatch,
                                                      given: str | None, seen: str) -> None:
    """``run_main`` sets ``OPENBLAS_NUM_THREADS=1`` before the import; a given value stays."""
    if given is None:
        monkeypatch.delenv('OPENBLAS_NUM_THREADS', raising=False)
    else:
        monkeypatch.setenv('OPENBLAS_NUM_THREADS', given)
    code = ('import os, sys, types; '
            "tool = types.ModuleType('blas_probe'); "
            "tool.main = lambda: print(os.environ.get('OPENBLAS_NUM_THREADS'), "
            "'numpy' in sys.modules); "
            "sys.modules['blas_probe'] = tool; "
            'from planar_robot.entry import run_main; '
            "sys.exit(run_main('blas_probe', 'probe'))")
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == [seen, 'False']  # set before any numpy import



PROBE = """
import importlib, sys, types
from planar_robot.entry import GENERATOR, run_main

def main():
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String
    data = serialize_message(String(data='hi'))
    print(len(data), GENERATOR in sys.modules, 'lark' in sys.modules)

tool = types.ModuleType('msg_probe')
tool.main = main
sys.modules['msg_probe'] = tool
status = run_main('msg_probe', 'probe')
importlib.import_module(GENERATOR)
print('generator', 'lark' in sys.modules)
sys.exit(status)
"""


def test_a_tool_runs_message_code_without_the_message_generator() -> None:
    """``run_main`` imports ``rosidl_generator_py`` with its generator blocked, then lifts it.

    The tool serializes a message (its type support comes through ``import_type_support``)
    with neither the generator nor its parser loaded; after it, the generator imports.
    """
    done = subprocess.run([sys.executable, '-c', PROBE], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    # CDR: a 4-byte header, a 4-byte length, 'hi' and its NUL
    assert done.stdout.splitlines() == ['11 False False', 'generator True']


@pytest.mark.parametrize(('argv', 'own', 'ros'), [
    (['-o', 'bag', '/odom'], ['-o', 'bag', '/odom'], []),
    (['bag', '--rate', '2', '--ros-args', '-r', '__ns:=/r1'], ['bag', '--rate', '2'],
     ['--ros-args', '-r', '__ns:=/r1']),
    (['--ros-args'], [], ['--ros-args']),
    ([], [], []),
])
def test_split_ros_args_keeps_the_ros_args_tail_apart(argv: list[str], own: list[str],
                                                      ros: list[str]) -> None:
    assert split_ros_args(argv) == (own, ros)
