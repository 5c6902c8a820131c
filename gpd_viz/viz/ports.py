"""Whether a port can be listened on, asked before a server that would not say so clearly takes it."""

from __future__ import annotations

import socket


def listen_error(host: str, port: int) -> OSError | None:
    """Why nothing can listen on ``host:port`` (taken, no such address, ...), or None when it can.

    ``create_server`` sets SO_REUSEADDR like viser's and Rerun's servers do, so a port in
    TIME_WAIT counts as free and only a live listener counts as taken.
    """
    try:
        with socket.create_server((host, port)):
            return None
    except OSError as e:
        return e
