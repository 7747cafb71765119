"""rosbag2-compatible MCAP bags: writer, reader, recorder, player, repair (``planar_robot.bag``).

Only the errors are re-exported: the classes are imported on use, so the command lines start fast.
"""

from planar_robot.bag.errors import (
    BagError,
    BagReadError,
    BagWriteError,
    EmptyFileError,
    UnknownTypeError,
)

__all__ = ['BagError', 'BagReadError', 'BagWriteError', 'EmptyFileError', 'UnknownTypeError']
