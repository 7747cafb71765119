"""Every error of the bag package, under one base: ``BagError``.

As rosbags keeps ``ReaderError``/``WriterError`` in ``rosbag2/errors.py``: callers catch
``BagError`` for anything a bag (or its writing) can go wrong with, or a subclass for one kind.
"""

from __future__ import annotations


class BagError(Exception):
    """Base of every bag error; the message names the bag (or topic, or type) and what to do."""


class BagReadError(BagError):
    """The path is not a readable bag (no such path, no MCAP file, not MCAP at all)."""


class EmptyFileError(BagReadError):
    """An ``.mcap`` file of 0 bytes: its recorder was killed before its first write."""


class BagWriteError(BagError):
    """The bag could not be written (disk full, not open, unknown topic); the message says why."""


class UnknownTypeError(BagError, LookupError):
    """A message type neither rosbags' Jazzy typestore nor any ``share/<pkg>/msg`` defines."""


__all__ = ['BagError', 'BagReadError', 'BagWriteError', 'EmptyFileError', 'UnknownTypeError']
