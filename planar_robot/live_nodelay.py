"""Workaround: Nagle's algorithm off on foxglove-sdk's WebSocket connections (Linux ``/proc``).

foxglove-sdk 0.30 (``rust/foxglove/src/websocket/server.rs``, ``accept_connections``) accepts
its connections without ``set_nodelay``, so a small message sent while the previous one is
unacknowledged waits for the client's delayed ACK (about 40 ms; docs/foxglove.md has the
figures). Its Python API gives no socket, so ``set_listener_nodelay`` finds the listening
socket among this process's descriptors and sets ``TCP_NODELAY`` on it. Upstream: no
foxglove-sdk report found; its predecessor, foxglove/ros-foxglove-bridge, sets it on every
client socket (https://github.com/foxglove/ros-foxglove-bridge/pull/24). To delete: once the
SDK sets it (``test_connections_have_nagle_off`` then passes without this), remove this module
and the ``set_listener_nodelay`` call and its warning in ``live.LiveServer.__init__``.
"""

from __future__ import annotations

from collections.abc import Iterator
import os
from pathlib import Path
import socket

__all__ = ['listening_sockets', 'set_listener_nodelay']


def listening_sockets(port: int) -> Iterator[socket.socket]:
    """This process's TCP sockets listening on ``port`` (Linux ``/proc``), as duplicates.

    Each is a ``dup`` of the descriptor: options set on it apply to the socket, and closing it
    leaves the original open.
    """
    fd_dir = Path('/proc/self/fd')
    if not fd_dir.is_dir():
        return
    for entry in fd_dir.iterdir():
        try:
            if not os.readlink(entry).startswith('socket:'):
                continue
            dup = socket.socket(fileno=os.dup(int(entry.name)))
        except OSError:  # closed meanwhile, or not a socket we may use
            continue
        try:
            listening = (dup.type == socket.SOCK_STREAM
                         and dup.getsockopt(socket.SOL_SOCKET, socket.SO_ACCEPTCONN)
                         and dup.family in (socket.AF_INET, socket.AF_INET6)
                         and dup.getsockname()[1] == port)
        except OSError:
            listening = False
        if listening:
            yield dup
        dup.close()


def set_listener_nodelay(port: int) -> bool:
    """Turn Nagle's algorithm off on the sockets listening on ``port``; True if one was found.

    Linux copies ``TCP_NODELAY`` from a listening socket to the connections it accepts.
    """
    found = False
    for listener in listening_sockets(port):
        listener.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        found = True
    return found
