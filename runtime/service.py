"""Process lifecycle for one service: open the session, run until SIGINT/SIGTERM, close cleanly."""

from __future__ import annotations

import logging
import signal
import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Self

if TYPE_CHECKING:  # zenoh is imported when a session is opened, so signal helpers stay light
    from types import FrameType

    import zenoh

log = logging.getLogger("teseo.service")


class StopSignals:
    """While inside ``with StopSignals() as stop:``, SIGINT and SIGTERM only set ``stop.event``.

    Enter it before a service starts, so a stop request that arrives while the
    node is still being built is not lost and does not kill the process half-way:
    the service finishes starting, sees the request and closes cleanly.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, event: threading.Event | None = None):
        self.event = event or threading.Event()
        self.received: list[int] = []
        # what signal.getsignal returns: a handler, SIG_DFL / SIG_IGN (ints), or None (not set from Python)
        self._previous: dict[int, Callable[[int, FrameType | None], Any] | int | None] = {}

    def _handler(self, signum, frame) -> None:
        self.received.append(signum)
        self.event.set()

    def __enter__(self) -> Self:
        self._previous = {sig: signal.getsignal(sig) for sig in self.SIGNALS}
        for sig in self.SIGNALS:
            signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        for sig, old in self._previous.items():
            signal.signal(sig, old)

    def wait(self) -> int:
        """Block until a signal (returned) or the event (0)."""
        while not self.event.wait(0.2):
            pass
        return self.received[0] if self.received else 0


def wait_for_signal(stop: threading.Event | None = None, on_ready: Callable[[], None] | None = None) -> int:
    """Block the main thread until SIGINT or SIGTERM (or ``stop`` is set); returns the signal (0 for ``stop``).

    ``on_ready`` is called once the handlers are installed, so a parent that
    waits for it can signal this process without racing the default handlers.
    """
    with StopSignals(stop) as signals:
        if on_ready is not None:
            on_ready()
        return signals.wait()


def sigterm_as_keyboard_interrupt() -> None:
    """Make SIGTERM unwind the main thread like Ctrl-C does, so ``with``/``finally`` blocks clean up."""

    def handler(signum, frame):
        raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")

    signal.signal(signal.SIGTERM, handler)


def run_in_session(config: zenoh.Config, body: Callable[[zenoh.Session], Callable[[], None]],
                   stop: threading.Event | None = None, on_ready: Callable[[], None] | None = None) -> int:
    """Open a session, call ``body(session)`` (which returns its own close function), wait for a signal, close.

    Returns the signal that ended the wait (0 when ``stop`` was set).
    """
    import zenoh

    with zenoh.open(config) as session:
        close = body(session)
        try:
            return wait_for_signal(stop, on_ready)
        finally:
            close()
