"""A userspace link emulator: a TCP proxy that adds latency, jitter and outages on a schedule.

The machines here have no kernel link emulation (no netem), so tests and demos put
this proxy between the off-board learner and the robot's router::

    learner --tls--> LinkEmulator(listen) ==delayed bytes==> target (router's TLS port)

It forwards bytes, so it works for any protocol on top of TCP (TLS included: it never
looks inside). Each chunk read from one side is delivered to the other after
``latency_s`` +- ``jitter_s`` (uniform), in order, as TCP would deliver it.

Outages come every ``outage_every_s`` seconds (the first after ``first_outage_s``) and
last ``outage_s``. What an outage does (``outage_mode``):

* ``"hold"`` (default): nothing crosses while the link is down; bytes wait in the
  proxy and are delivered when it returns, new connections are accepted but reach the
  target only when the link returns. This is what a short wifi loss does to a TCP
  connection: the radio drops frames, TCP retransmits, neither end gets an error;
  each end finds out only from its own timers (Zenoh's lease), closes, and reconnects.
  So the detection path the robot really relies on is the one exercised.
* ``"reset"``: every connection is closed at once (RST) when the link goes down and
  new ones are closed straight away until it returns: a hard interface down / lost
  association where the OS reports the error.

Bounds: ``max_buffer_bytes`` per direction (a full buffer stops reading: back-pressure,
as a TCP window would), ``max_connections``, and ``lifetime_s`` after which the
emulator stops by itself. It only listens on and connects to loopback addresses, or any
address when this process runs inside a network namespace other than the host's (the
addresses there are the test's own).
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import ipaddress
import logging
import os
import random
import socket
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal, Self

log = logging.getLogger("teseo.linkem")

OutageMode = Literal["hold", "reset"]
_CHUNK = 65536  # bytes read at once from a socket
_EOF = None  # marker queued after the last chunk of a direction


def parse_hostport(value: str | tuple[str, int]) -> tuple[str, int]:
    """``"127.0.0.1:7447"``, ``"[::1]:7447"``, ``"tcp/127.0.0.1:7447"`` or a tuple -> (host, port)."""
    if isinstance(value, tuple):
        return value[0], int(value[1])
    text = value.split("/", 1)[1] if "/" in value else value
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit():
        raise ValueError(f"{value!r} is not HOST:PORT")
    return host.strip("[]") or "127.0.0.1", int(port)


def in_private_netns() -> bool:
    """True when this process's network namespace is not the host's (init's)."""
    try:
        return os.readlink("/proc/self/ns/net") != os.readlink("/proc/1/ns/net")
    except OSError:  # no /proc, or not allowed to look at init's namespace
        return False


def check_address(host: str) -> None:
    """Refuse anything but loopback, unless inside a network namespace of our own."""
    if host == "localhost":
        return
    try:
        if ipaddress.ip_address(host).is_loopback:
            return
    except ValueError:
        raise ValueError(f"{host!r}: the link emulator takes IP addresses (or localhost) only") from None
    if not in_private_netns():
        raise ValueError(f"{host} is not a loopback address; the link emulator only runs on loopback, or "
                         "inside a network namespace made for a test (ip netns exec ...)")


@dataclass(frozen=True)
class LinkProfile:
    """What the link does; every field is in seconds except the bounds."""

    latency_s: float = 0.05  # one-way delay of every chunk
    jitter_s: float = 0.02  # +- uniform on top of latency_s (order is kept, as in TCP)
    outage_every_s: float | None = 15.0  # period of the outages; None: never down
    outage_s: float = 2.0  # length of each outage
    first_outage_s: float | None = None  # start of the first outage after start(); None: outage_every_s
    outage_mode: OutageMode = "hold"
    max_buffer_bytes: int = 4 << 20  # per direction of each connection
    max_connections: int = 64
    lifetime_s: float | None = 3600.0  # stop by itself after this long; None: until stop()

    def __post_init__(self) -> None:
        if self.latency_s < 0 or self.jitter_s < 0 or self.outage_s < 0:
            raise ValueError("latency_s, jitter_s and outage_s must be >= 0")
        if self.jitter_s > self.latency_s:
            raise ValueError("jitter_s must not exceed latency_s (a chunk cannot arrive before it was sent)")
        if self.outage_every_s is not None and self.outage_every_s <= self.outage_s:
            raise ValueError("outage_every_s must be longer than outage_s")
        if self.outage_mode not in ("hold", "reset"):
            raise ValueError(f"outage_mode must be 'hold' or 'reset', not {self.outage_mode!r}")
        if self.max_buffer_bytes < _CHUNK or self.max_connections < 1:
            raise ValueError(f"max_buffer_bytes must be >= {_CHUNK} and max_connections >= 1")

    def down_at(self, t: float) -> bool:
        """Is the link down ``t`` seconds after the start (pure: the schedule)?"""
        if self.outage_every_s is None or t < 0:
            return False
        first = self.outage_every_s if self.first_outage_s is None else self.first_outage_s
        if t < first:
            return False
        return (t - first) % self.outage_every_s < self.outage_s

    def next_change(self, t: float) -> float:
        """The first time after ``t`` at which :meth:`down_at` changes (inf if never)."""
        if self.outage_every_s is None:
            return float("inf")
        first = self.outage_every_s if self.first_outage_s is None else self.first_outage_s
        if t < first:
            return first
        k, phase = divmod(t - first, self.outage_every_s)
        start = first + k * self.outage_every_s
        return start + self.outage_s if phase < self.outage_s else start + self.outage_every_s


@dataclass
class LinkStats:
    connections: int = 0  # accepted from the listening side
    refused: int = 0  # closed at once (too many, outage in reset mode, target unreachable)
    reset: int = 0  # closed by an outage in reset mode
    bytes_up: int = 0  # listen side -> target
    bytes_down: int = 0  # target -> listen side
    outages: list[tuple[float, float | None]] = field(default_factory=list)  # (down, up) monotonic times


class _Direction:
    """One direction of one connection: chunks with their delivery times, bounded."""

    def __init__(self, limit: int):
        self.chunks: asyncio.Queue[tuple[float, bytes | None]] = asyncio.Queue()
        self.limit = limit
        self.buffered = 0
        self.room = asyncio.Event()
        self.room.set()
        self.last_due = 0.0


class LinkEmulator:
    """``LinkEmulator(listen, target, latency_s=0.05, ...)``; use as a context manager or start()/stop().

    ``listen`` and ``target`` are ``"HOST:PORT"`` (a Zenoh endpoint such as ``tls/127.0.0.1:7448`` is
    accepted too) or tuples; listen port 0 picks a free port, see :attr:`address` / :attr:`endpoint`.
    ``clock`` (monotonic seconds) and ``seed`` (jitter) make runs reproducible; ``on_change(up)`` is
    called (on the emulator's thread) whenever the link goes down or comes back.
    """

    def __init__(self, listen: str | tuple[str, int], target: str | tuple[str, int], *,
                 latency_s: float = 0.05, jitter_s: float = 0.02, outage_every_s: float | None = 15.0,
                 outage_s: float = 2.0, first_outage_s: float | None = None, outage_mode: OutageMode = "hold",
                 max_buffer_bytes: int = 4 << 20, max_connections: int = 64, lifetime_s: float | None = 3600.0,
                 seed: int | None = 0, clock: Callable[[], float] = time.monotonic,
                 on_change: Callable[[bool], None] | None = None):
        self.profile = LinkProfile(latency_s, jitter_s, outage_every_s, outage_s, first_outage_s, outage_mode,
                                   max_buffer_bytes, max_connections, lifetime_s)
        self.listen = parse_hostport(listen)
        self.target = parse_hostport(target)
        for host in (self.listen[0], self.target[0]):
            check_address(host)
        self.stats = LinkStats()
        self._rng = random.Random(seed)
        self._clock = clock
        self._on_change = on_change
        self._forced: bool | None = None  # set_link(): overrides the schedule
        self._t0 = 0.0
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._stopped = threading.Event()
        self._error: BaseException | None = None
        # made by _main, on the loop they belong to, before anything waits on or sets them
        self._up_event: asyncio.Event
        self._down_event: asyncio.Event
        self._wake: asyncio.Event
        self._conns: set[tuple[asyncio.StreamWriter, asyncio.StreamWriter | None]] = set()
        self._tasks: set[asyncio.Task] = set()
        self.address: tuple[str, int] | None = None

    # -- lifecycle ----------------------------------------------------------------------------
    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def start(self) -> Self:
        self._thread = threading.Thread(target=self._run, name="linkem", daemon=True)
        self._thread.start()
        self._ready.wait(10.0)
        if self._error is not None:
            raise self._error
        if self.address is None:
            raise RuntimeError("the link emulator did not start")
        return self

    def stop(self) -> None:
        loop = self._loop
        if loop is not None and not self._stopped.is_set():
            with contextlib.suppress(RuntimeError):  # loop already closed
                loop.call_soon_threadsafe(self._main_task.cancel)
        if self._thread is not None:
            self._thread.join(10.0)

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def endpoint(self) -> str:
        """The listening address as ``HOST:PORT`` (prefix it with ``tls/`` or ``tcp/`` for Zenoh)."""
        address = self.address
        assert address is not None, "endpoint is known once start() returned"
        host, port = address
        return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"

    def wait_stopped(self, timeout: float | None = None) -> bool:
        return self._stopped.wait(timeout)

    # -- the link's state -----------------------------------------------------------------------
    def elapsed(self) -> float:
        return self._clock() - self._t0

    def is_up(self) -> bool:
        if self._forced is not None:
            return self._forced
        return not self.profile.down_at(self.elapsed())

    def restart_schedule(self, first_outage_s: float | None = None) -> None:
        """Start the outage schedule again from now (e.g. once the run under test is under way); the
        first outage comes after ``first_outage_s`` (default: the profile's). The lifetime is unchanged."""
        if first_outage_s is not None:
            self.profile = dataclasses.replace(self.profile, first_outage_s=first_outage_s)
        self._t0 = self._clock()
        self._wake_up()

    def _wake_up(self) -> None:
        """Make the loop look at the schedule now (from any thread)."""
        if self._loop is not None:
            with contextlib.suppress(RuntimeError):  # loop closed
                self._loop.call_soon_threadsafe(self._wake.set)

    def set_link(self, up: bool | None) -> None:
        """Force the link up or down (True/False) or back to the schedule (None). Thread-safe."""
        self._forced = up
        self._wake_up()

    # -- the event loop ---------------------------------------------------------------------------
    def _run(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        try:
            self._main_task = loop.create_task(self._main())
            loop.run_until_complete(self._main_task)
        except asyncio.CancelledError:
            pass
        except BaseException as exc:  # reported by start() when it happens during start-up
            self._error = exc
            log.exception("link emulator failed")
        finally:
            self._ready.set()
            with contextlib.suppress(Exception):
                loop.run_until_complete(loop.shutdown_asyncgens())
            loop.close()
            self._stopped.set()

    async def _main(self) -> None:
        self._up_event, self._down_event = asyncio.Event(), asyncio.Event()
        self._wake = asyncio.Event()
        self._t0 = self._clock()
        deadline = None if self.profile.lifetime_s is None else self._t0 + self.profile.lifetime_s
        self._state = True
        self._up_event.set()
        self._apply_state()
        server = await asyncio.start_server(self._accept, self.listen[0], self.listen[1],
                                            family=socket.AF_INET6 if ":" in self.listen[0] else socket.AF_INET)
        self.address = server.sockets[0].getsockname()[:2]
        self._ready.set()
        log.info("link emulator %s -> %s:%d (%s)", self.endpoint, *self.target, self.profile)
        try:
            async with server:
                while True:
                    self._apply_state()
                    now = self._clock()
                    if deadline is not None and now >= deadline:
                        log.info("link emulator: lifetime of %.0f s is over, stopping", self.profile.lifetime_s)
                        return
                    wake = min(self._t0 + self.profile.next_change(now - self._t0), deadline or float("inf"))
                    self._wake.clear()
                    with contextlib.suppress(TimeoutError):  # the next edge, or a change asked for
                        await asyncio.wait_for(self._wake.wait(), max(0.0, wake - now) + 1e-4)
        finally:
            for task in list(self._tasks):
                task.cancel()
            for a, b in list(self._conns):
                _abort(a)
                _abort(b)

    def _apply_state(self) -> None:
        up = self.is_up()
        if up == self._state:
            return
        self._state = up
        now = self._clock()
        if up:
            self._down_event.clear()
            self._up_event.set()
            if self.stats.outages and self.stats.outages[-1][1] is None:
                self.stats.outages[-1] = (self.stats.outages[-1][0], now)
        else:
            self._up_event.clear()
            self._down_event.set()
            self.stats.outages.append((now, None))
            if self.profile.outage_mode == "reset":
                for a, b in list(self._conns):
                    self.stats.reset += 1
                    _abort(a)
                    _abort(b)
        log.info("link emulator: link %s at %.2f s", "up" if up else "DOWN", now - self._t0)
        if self._on_change is not None:
            try:
                self._on_change(up)
            except Exception:
                log.exception("link emulator: on_change failed")

    def _spawn(self, coro) -> asyncio.Task:
        task = asyncio.get_running_loop().create_task(coro)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)
        return task

    async def _accept(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.stats.connections += 1
        reset_mode = self.profile.outage_mode == "reset"
        if len(self._conns) >= self.profile.max_connections or (reset_mode and not self._state):
            self.stats.refused += 1
            _abort(writer)
            return
        pair: list = [writer, None]
        key: tuple[asyncio.StreamWriter, asyncio.StreamWriter | None] = (writer, None)
        self._conns.add(key)
        try:
            await self._up_event.wait()  # hold mode: the target is reached only while the link is up
            try:
                up_reader, up_writer = await asyncio.open_connection(*self.target)
            except OSError as exc:
                log.info("link emulator: target %s:%d unreachable (%s)", *self.target, exc)
                self.stats.refused += 1
                _abort(writer)
                return
            self._conns.discard(key)
            key = (writer, up_writer)
            self._conns.add(key)
            pair[1] = up_writer
            up, down = _Direction(self.profile.max_buffer_bytes), _Direction(self.profile.max_buffer_bytes)
            tasks = [self._spawn(self._read(reader, up)), self._spawn(self._write(up, up_writer, True)),
                     self._spawn(self._read(up_reader, down)), self._spawn(self._write(down, writer, False))]
            await asyncio.gather(*tasks, return_exceptions=True)
        finally:
            self._conns.discard(key)
            for w in pair:
                if w is not None:
                    _close(w)

    def _due(self, d: _Direction) -> float:
        p = self.profile
        delay = p.latency_s + (self._rng.uniform(-p.jitter_s, p.jitter_s) if p.jitter_s else 0.0)
        d.last_due = max(d.last_due, self._clock() + delay)  # never overtake an earlier chunk
        return d.last_due

    async def _read(self, reader: asyncio.StreamReader, d: _Direction) -> None:
        try:
            while True:
                await d.room.wait()
                data = await reader.read(_CHUNK)
                if not data:
                    break
                d.buffered += len(data)
                if d.buffered >= d.limit:
                    d.room.clear()
                d.chunks.put_nowait((self._due(d), data))
        except (OSError, asyncio.IncompleteReadError):
            pass
        d.chunks.put_nowait((self._due(d), _EOF))

    async def _write(self, d: _Direction, writer: asyncio.StreamWriter, upstream: bool) -> None:
        try:
            while True:
                due, data = await d.chunks.get()
                while True:
                    wait = due - self._clock()
                    if wait > 0:
                        await asyncio.sleep(wait)
                    if self._state:
                        break
                    await self._up_event.wait()  # held during the outage, then delivered after the latency
                    due = max(due, self._clock() + self.profile.latency_s)
                if data is _EOF:
                    if writer.can_write_eof():
                        writer.write_eof()
                    await writer.drain()
                    return
                writer.write(data)
                await writer.drain()
                d.buffered -= len(data)
                if d.buffered < d.limit:
                    d.room.set()
                if upstream:
                    self.stats.bytes_up += len(data)
                else:
                    self.stats.bytes_down += len(data)
        except (OSError, RuntimeError):
            _abort(writer)


def _close(writer: asyncio.StreamWriter) -> None:
    with contextlib.suppress(Exception):
        writer.close()


def _abort(writer: asyncio.StreamWriter | None) -> None:
    """Close with an RST (SO_LINGER 0), as a link that fails does."""
    if writer is None:
        return
    sock = writer.get_extra_info("socket")
    with contextlib.suppress(Exception):
        if sock is not None:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    with contextlib.suppress(Exception):
        writer.transport.abort()
