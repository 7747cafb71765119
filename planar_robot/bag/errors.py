"""Every error of the bag package, under one base: ``BagError``.

``UnknownTypeError`` belongs to ``planar_robot.msgtypes`` (the live view shares it).
"""

from __future__ import annotations

from planar_robot.msgtypes import UnknownTypeError


class BagError(Exception):
    """Base of every bag error; the message names the bag (or topic, or type) and what to do."""


class BagReadError(BagError):
    """The path is not a readable bag (no such path, no MCAP file, not MCAP at all)."""


class EmptyFileError(BagReadError):
    """An ``.mcap`` file of 0 bytes: its recorder was killed before its first write."""


class BagWriteError(BagError):
    """The bag could not be written (disk full, not open, unknown topic); the message says why."""


__all__ = ['BagError', 'BagReadError', 'BagWriteError', 'EmptyFileError', 'UnknownTypeError']
