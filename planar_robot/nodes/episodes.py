"""Warnings once per episode: a condition that holds over a run of inputs is told at its start.

A throttled warning would repeat every few seconds for as long as a user drives above a limit;
this warns once, counts, and says at info level how many there were when the episode ends.
"""

from __future__ import annotations

from typing import Any


class EpisodeWarnings:
    """One warning per episode of each kind; an info line with the count at its end."""

    def __init__(self, logger: Any) -> None:
        self._logger = logger
        self._counts: dict[str, int] = {}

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
        """Close an open episode of ``kind``, logging ``text (N in the episode)``; else nothing."""
        count = self._counts.pop(kind, None)
        if count is not None:
            self._logger.info(f'{text} ({count} in the episode)')
