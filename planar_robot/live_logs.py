"""The Foxglove SDK's log records (Rust ``log``, through Python ``logging``) on a ROS logger."""

from __future__ import annotations

from collections.abc import Callable
import logging
from typing import Any

from planar_robot.live import SUBPROTOCOL

SDK_LOGGERS = {'foxglove': logging.INFO, 'tungstenite': logging.WARNING}
"""The SDK's Python loggers (Rust ``log`` records) and the lowest level forwarded of each."""


class SdkLogs:
    """The SDK's log records on a ROS logger instead of stderr, until ``close``.

    ``active()`` false (the context shut down): warnings go to stderr, the rest is dropped.
    """

    def __init__(self, logger: Any, active: Callable[[], bool] = lambda: True) -> None:
        self.handler = _RosLogHandler(logger, active)
        for name, level in SDK_LOGGERS.items():
            sdk = logging.getLogger(name)
            sdk.setLevel(level)
            sdk.addHandler(self.handler)
            sdk.propagate = False

    def close(self) -> None:
        """Stop forwarding (before the ROS context goes: rosout would refuse the records)."""
        for name in SDK_LOGGERS:
            sdk = logging.getLogger(name)
            sdk.removeHandler(self.handler)
            sdk.setLevel(logging.WARNING)
            sdk.propagate = True


class _RosLogHandler(logging.Handler):
    """A ``logging`` handler writing to a ROS logger (rclpy's ``RcutilsLogger``)."""

    HINT = f' (a client must offer the WebSocket subprotocol {SUBPROTOCOL})'

    def __init__(self, logger: Any, active: Callable[[], bool]) -> None:
        super().__init__(logging.DEBUG)
        self.logger = logger
        self.active = active

    def emit(self, record: logging.LogRecord) -> None:
        if not self.active():  # the ROS context is gone (Ctrl-C): its logger would complain
            if record.levelno >= logging.WARNING:
                logging.lastResort.handle(record)
            return
        text = record.getMessage()
        if 'handshake failed' in text:
            text += self.HINT
        if record.levelno >= logging.ERROR:
            self.logger.error(text)
        elif record.levelno >= logging.WARNING:
            self.logger.warning(text)
        else:
            self.logger.info(text)
