"""Warnings once per episode: a condition that holds over a run of inputs is told at its start.

A user driving above a limit sends the same kind of command many times a second; a throttled
warning (``common.ThrottledWarnings``) repeats every few seconds for as long as the episode
lasts. ``EpisodeWarnings`` warns when an episode of a kind begins, counts the inputs that
continue it, and says at info level how many there were when it ends (the first input of that
kind without the condition).
"""

from __future__ import annotations

from typing import Any


class EpisodeWarnings:
    """One warning per episode of each kind; an info line with the count at its end."""

    def __init__(self, logger: Any) -> None:
        self._logger = logger
        self._counts: dict[str, int] = {}
        """Inputs so far in the open episode of each kind."""

    def active(self, kind: str) -> bool:
        """Whether an episode of ``kind`` is open."""
        return kind in self._counts

    def hit(self, kind: str, text: str) -> None:
        """An input with the condition: warn ``text`` if it opens an episode, else count it."""
        if kind in self._counts:
            self._counts[kind] += 1
            return
        self._counts[kind] = 1
        self._logger.warning(text)

    def clear(self, kind: str, text: str) -> None:
        """An input without the condition: close an open episode, logging ``text`` and its count.

        ``text`` is followed by `` (N in the episode)``, N the inputs that had the condition;
        nothing is logged when no episode of ``kind`` was open.
        """
        count = self._counts.pop(kind, None)
        if count is not None:
            self._logger.info(f'{text} ({count} in the episode)')
