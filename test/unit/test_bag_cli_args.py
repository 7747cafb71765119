"""bag_play's and bag_record's command lines: where the bag goes, what the progress line is."""

from __future__ import annotations

import io
from pathlib import Path

import pytest

from planar_robot.bag import play_cli
from planar_robot.bag.status import StatusLine


@pytest.fixture
def bag(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    """A bag directory named relative to the working directory, as a user types it."""
    (tmp_path / 'lab_bag').mkdir()
    monkeypatch.chdir(tmp_path)
    return 'lab_bag'


@pytest.mark.parametrize('argv', [
    ['--topics', '/cmd_vel', 'lab_bag'],
    ['lab_bag', '--topics', '/cmd_vel'],
    ['--topics', '/cmd_vel', 'lab_bag', '-r', '2'],
    ['-r', '2', '--topics', '/cmd_vel', '--', 'lab_bag'],
])
def test_bag_play_takes_the_bag_before_or_after_the_topics(bag: str, argv: list[str]) -> None:
    args = play_cli.parse_args(argv)
    assert args.bag == bag and args.topics == ['/cmd_vel']


def test_bag_play_takes_the_bag_after_several_topics_and_remaps(bag: str) -> None:
    args = play_cli.parse_args(['--topics', '/odom', 'tf', bag])
    assert (args.bag, args.topics) == (bag, ['/odom', 'tf'])
    args = play_cli.parse_args(['--remap', 'odom:=/robot1/odom', 'tf:=/x', bag])
    assert (args.bag, args.remap, args.topics) == (bag, ['odom:=/robot1/odom', 'tf:=/x'], None)
    args = play_cli.parse_args(['--remap', 'odom:=/o', '--topics', '/odom', bag])
    assert (args.bag, args.remap, args.topics) == (bag, ['odom:=/o'], ['/odom'])


def test_bag_play_without_a_bag_is_a_usage_error(bag: str,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        play_cli.parse_args(['--topics', '/cmd_vel', 'no_such_bag'])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "required: bag (the last --topics value, 'no_such_bag', is no file" in err
    with pytest.raises(SystemExit) as exc:
        play_cli.parse_args(['--topics', bag])  # one value: a topic, not the bag
    assert exc.value.code == 2


class _Stream(io.StringIO):
    def __init__(self, tty: bool) -> None:
        super().__init__()
        self.tty = tty

    def isatty(self) -> bool:
        return self.tty


@pytest.mark.parametrize('tty', [True, False])
def test_bag_record_progress_is_rewritten_in_place_on_a_terminal_only(tty: bool) -> None:
    """On anything but a terminal (a pipe, a file, launch without emulate_tty): plain lines."""
    stream = _Stream(tty)
    status = StatusLine(stream, period=5.0, tty_period=0.2)
    for i in range(3):
        status.show(f'recording: {i} msgs', force=True)
    status.end()
    if tty:
        assert stream.getvalue() == ('\rrecording: 0 msgs\rrecording: 1 msgs'
                                     '\rrecording: 2 msgs\n')
    else:
        assert stream.getvalue() == 'recording: 0 msgs\nrecording: 1 msgs\nrecording: 2 msgs\n'
    assert status.period == (0.2 if tty else 5.0)
