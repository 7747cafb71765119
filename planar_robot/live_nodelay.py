"""Workaround: Nagle's algorithm off on foxglove-sdk's WebSocket connections (Linux ``/proc``).

foxglove-sdk 0.30 (``websocket/server.rs``, ``accept_connections``) does not ``set_nodelay``,
and its Python API gives no socket (docs/foxglove.md: the delay; no foxglove-sdk report found).
To delete: once the SDK sets it (``test_connections_have_nagle_off`` passes without this),
remove this module and its call and warning in ``live.LiveServer.__init__``.
"""

from __future__ import annotations

from collections.abc import Iterator
import os
from pathlib import Path
import socket


def listening_sockets(port: int) -> Iterator[socket.socket]:
    """This process's TCP sockets listening on ``port``, as ``dup``s of their descriptors."""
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
    """Set ``TCP_NODELAY`` on the listeners of ``port`` (accepted ones inherit it); any found."""
    found = False
    for listener in listening_sockets(port):
        listener.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        found = True
    return found
