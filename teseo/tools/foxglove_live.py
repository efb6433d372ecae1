"""The live view: the Foxglove SDK's WebSocket server, streaming a recorder's Foxglove channels.

A person connects the Foxglove app to ``ws://HOST:PORT`` (Open connection -> Foxglove WebSocket) while
the robot learns. The messages are the very ones a recording's ``foxglove/...`` channels hold
(``teseo.tools.foxglove_view``), already encoded; each channel is advertised when its first message comes.
The server has its own SDK context, so nothing else logged through the SDK's global context reaches it.
"""

from __future__ import annotations

import logging
import threading
from typing import Any

log = logging.getLogger("teseo.foxglove")

DEFAULT_PORT = 8765  # the Foxglove app's default
DEFAULT_HOST = "127.0.0.1"  # loopback: a recording's content is not for the whole network unless asked


class LiveServerError(ValueError):
    """The server cannot start (the port is taken, the host is not ours): a usage error, exit 2."""


class LiveServer:
    """``foxglove.start_server`` on ``host:port`` (port 0: a free one, see :attr:`port`); ``close()`` stops it."""

    def __init__(self, port: int = DEFAULT_PORT, host: str = DEFAULT_HOST, name: str = "teseo"):
        import foxglove

        self._foxglove = foxglove
        self.context = foxglove.Context()
        try:
            self.server = foxglove.start_server(name=name, host=host, port=port, context=self.context)
        except RuntimeError as exc:  # the SDK's FoxgloveError: "Failed to bind port: Address already in use"
            raise LiveServerError(f"cannot start the Foxglove server on {host}:{port}: {exc}") from None
        self.host = host
        self._channels: dict[str, Any] = {}
        self._lock = threading.Lock()
        self.sent = 0

    @property
    def port(self) -> int:
        return self.server.port

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def log(self, topic: str, schema: tuple[str, str, bytes], message_encoding: str, data: bytes,
            log_time_ns: int) -> None:
        """Send one encoded message (``schema``: name, encoding, data) on ``topic``."""
        with self._lock:
            channel = self._channels.get(topic)
            if channel is None:
                name, encoding, schema_data = schema
                channel = self._foxglove.Channel(
                    topic, schema=self._foxglove.Schema(name=name, encoding=encoding, data=schema_data),
                    message_encoding=message_encoding, context=self.context)
                self._channels[topic] = channel
        channel.log(data, log_time=log_time_ns)
        self.sent += 1

    def close(self) -> None:
        with self._lock:
            for channel in self._channels.values():
                channel.close()
            self._channels.clear()
        self.server.stop()


def _port(value: str) -> int:
    import argparse

    try:
        port = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{value!r} is not a TCP port") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{value} is not a TCP port (0 picks a free one)")
    return port


def add_live_options(parser) -> None:
    """``--foxglove [PORT]`` and ``--foxglove-host``, for ``teseo run`` and ``teseo record``."""
    parser.add_argument("--foxglove", type=_port, nargs="?", const=DEFAULT_PORT, default=None, metavar="PORT",
                        help=f"stream the Foxglove channels live on a Foxglove WebSocket server on PORT "
                             f"(default {DEFAULT_PORT}; 0: a free one); connect Foxglove to ws://HOST:PORT")
    parser.add_argument("--foxglove-host", default=DEFAULT_HOST, metavar="HOST",
                        help=f"the address the Foxglove server binds (default {DEFAULT_HOST}, loopback only)")
