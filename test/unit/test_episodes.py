"""EpisodeWarnings: one warning per episode of a kind, the count at its end."""

from __future__ import annotations

from planar_robot.nodes.episodes import EpisodeWarnings


class Logger:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def warning(self, text: str) -> None:
        self.lines.append(('warning', text))

    def info(self, text: str) -> None:
        self.lines.append(('info', text))


def test_one_warning_per_episode_and_kinds_apart() -> None:
    log = Logger()
    episodes = EpisodeWarnings(log)
    episodes.clear('a', 'no episode: nothing logged')
    for i in range(5):
        episodes.hit('a', f'a over {i}')
    episodes.hit('b', 'b over')
    assert episodes.active('a') and episodes.active('b')
    episodes.clear('a', 'a back')
    episodes.clear('a', 'a back twice: nothing logged')
    episodes.hit('a', 'a over again')
    assert log.lines == [('warning', 'a over 0'), ('warning', 'b over'),
                         ('info', 'a back (5 in the episode)'), ('warning', 'a over again')]
    assert episodes.active('a') and episodes.active('b')
