"""rosbag2-compatible MCAP bags: writer, reader, recorder, player, repair (``planar_robot.bag``).

The errors are re-exported here (as rosbags' ``rosbag2/__init__.py`` does); the classes live in
their modules (``bag.reader.BagReader``, ``bag.writer.BagWriter``), imported on use so that the
command lines start fast.
"""

from planar_robot.bag.errors import (
    BagError,
    BagReadError,
    BagWriteError,
    EmptyFileError,
    UnknownTypeError,
)

__all__ = ['BagError', 'BagReadError', 'BagWriteError', 'EmptyFileError', 'UnknownTypeError']
