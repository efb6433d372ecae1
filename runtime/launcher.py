"""A small process supervisor: start children, watch them, respawn with back-off, stop them all.

It knows nothing of TESEO: a child is a name and an argv. Guarantees:

- every child runs in its own process group, so a Ctrl-C at the terminal
  reaches only the launcher, which then stops the children in order;
- ``stop()`` (and SIGINT/SIGTERM via :meth:`Launcher.run_until_signal`) sends
  SIGTERM to each child's group, waits ``grace_s``, then SIGKILLs what is left;
- every child is started with ``PR_SET_PDEATHSIG`` (Linux), so it is killed
  even when the launcher itself is killed with SIGKILL: no orphans in any case.
  The death signal fires when the *thread* that forked the child ends, so all
  children are forked by the launcher's one supervisor thread, which lives
  exactly as long as the launcher;
- a child that dies is reported (log + :attr:`Launcher.events` + ``on_event``)
  with its name and exit code, and respawned after ``backoff_s * 2**k`` seconds
  (k = respawns so far, as ROS 2 launch's ``respawn``/``respawn_delay``) until
  ``max_respawns`` is reached. A respawn (and :meth:`Launcher.restart`) runs the
  spec's ``respawn_argv`` when it has one, so that a service can come back
  differently from its first start (the learner: with ``--resume``).
"""

from __future__ import annotations

import atexit
import ctypes
import ctypes.util
import logging
import os
import queue
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Literal, Self

log = logging.getLogger("teseo.launcher")

_PR_SET_PDEATHSIG = 1
_MAX_BACKOFF_S = 30.0  # cap of the exponential respawn delay


@dataclass(frozen=True)
class ChildSpec:
    """One child process: ``argv`` run with ``env`` (None: the launcher's environment)."""

    name: str
    argv: Sequence[str]
    env: dict[str, str] | None = None
    respawn: bool = False  # restart the child when it exits on its own
    max_respawns: int = 5  # give up after this many respawns
    backoff_s: float = 0.5  # delay before the first respawn; doubled after each one
    cwd: str | None = None
    #: argv of every later start (respawn or restart), e.g. ``argv + ["--resume"]``; None: ``argv`` again
    respawn_argv: Sequence[str] | None = None


EventKind = Literal["started", "exited", "respawning", "gave_up", "stopped"]


@dataclass(frozen=True)
class ChildEvent:
    """Something that happened to a child. ``returncode`` < 0 means killed by signal ``-returncode``."""

    name: str
    kind: EventKind
    pid: int | None = None
    returncode: int | None = None
    delay_s: float | None = None  # for "respawning": the back-off before the next start
    respawns: int = 0  # respawns done so far for this child
    time: float = field(default_factory=time.monotonic)

    def describe(self) -> str:
        if self.kind == "started":
            return f"{self.name} started (pid {self.pid})"
        if self.kind == "exited":
            return f"{self.name} (pid {self.pid}) {describe_returncode(self.returncode)}"
        if self.kind == "stopped":
            return f"{self.name} (pid {self.pid}) stopped: {describe_returncode(self.returncode)}"
        if self.kind == "respawning":
            return f"{self.name}: respawn {self.respawns + 1} in {self.delay_s:.2f} s"
        return f"{self.name}: gave up after {self.respawns} respawns"


def describe_returncode(returncode: int | None) -> str:
    if returncode is None:
        return "is running"
    if returncode < 0:
        try:
            return f"was killed by {signal.Signals(-returncode).name}"
        except ValueError:
            return f"was killed by signal {-returncode}"
    return f"exited with code {returncode}"


def _death_signal_setter(sig: int) -> Callable[[], None] | None:
    """A preexec function that asks Linux to send ``sig`` to the child when its parent thread dies."""
    libc_name = ctypes.util.find_library("c")
    if libc_name is None:
        return None
    try:
        prctl = ctypes.CDLL(libc_name, use_errno=True).prctl
    except (OSError, AttributeError):  # not Linux
        return None
    prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong]
    prctl.restype = ctypes.c_int
    parent = os.getpid()

    def preexec() -> None:  # runs in the child between fork and exec: keep it tiny
        prctl(_PR_SET_PDEATHSIG, sig, 0, 0, 0)
        if os.getppid() != parent:  # the launcher died before prctl took effect
            os._exit(1)

    return preexec


class _Child:
    def __init__(self, spec: ChildSpec):
        self.spec = spec
        self.proc: subprocess.Popen | None = None
        self.respawns = 0
        self.starts = 0  # how many times it was started (the first start uses spec.argv)
        self.respawn_at: float | None = None  # monotonic time of a scheduled respawn
        self.expect_exit = False  # set while we stop/restart it ourselves


class Launcher:
    """Supervise child processes. Use as a context manager or call :meth:`start` / :meth:`stop`.

    ``on_event(event)`` is called on the supervisor thread for every :class:`ChildEvent`;
    keep it short. :attr:`events` keeps them all, in order.
    """

    def __init__(self, specs: Sequence[ChildSpec] = (), *, grace_s: float = 5.0, poll_s: float = 0.02,
                 on_event: Callable[[ChildEvent], None] | None = None, death_signal: int = signal.SIGKILL):
        self.grace_s = grace_s
        self.poll_s = poll_s
        self.on_event = on_event
        self.events: list[ChildEvent] = []
        self._children: dict[str, _Child] = {}
        self._pending = list(specs)
        self._commands: queue.Queue[tuple[Callable, tuple, Future]] = queue.Queue()
        self._changed = threading.Condition()
        self._thread: threading.Thread | None = None
        self._stopping = False
        self._stopped = threading.Event()
        self._preexec = _death_signal_setter(death_signal)

    # -- public API (any thread) ---------------------------------------------------
    def start(self) -> Self:
        if self._thread is not None:
            raise RuntimeError("launcher already started")
        self._thread = threading.Thread(target=self._supervise, name="launcher", daemon=True)
        self._thread.start()
        atexit.register(self.stop)
        specs, self._pending = self._pending, []
        for spec in specs:
            self.add(spec)
        return self

    def add(self, spec: ChildSpec) -> int:
        """Start one more child; returns its pid."""
        if self._thread is None:
            self._pending.append(spec)
            return 0
        return self._call(self._add, spec)

    def kill(self, name: str, sig: int = signal.SIGKILL) -> None:
        """Send ``sig`` to a child's process group, as a fault would (its respawn policy then applies)."""
        self._call(self._signal, name, sig)

    def restart(self, name: str) -> int:
        """Stop a child (SIGTERM, then SIGKILL after the grace period) and start it again; returns the pid."""
        return self._call(self._restart, name)

    def pid(self, name: str) -> int | None:
        child = self._children[name]
        return child.proc.pid if child.proc is not None and child.proc.poll() is None else None

    def pids(self) -> dict[str, int]:
        """Pids of the children that are running now."""
        return {name: pid for name in list(self._children) if (pid := self.pid(name)) is not None}

    def names(self) -> list[str]:
        return list(self._children)

    def running(self, name: str) -> bool:
        return self.pid(name) is not None

    def wait_for(self, predicate: Callable[[list[ChildEvent]], bool], timeout: float = 10.0) -> bool:
        """Block until ``predicate(events)`` is true (re-checked after every event) or ``timeout``."""
        deadline = time.monotonic() + timeout
        with self._changed:
            while not predicate(self.events):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self._changed.wait(remaining)
            return True

    def stop(self) -> None:
        """SIGTERM every child, wait ``grace_s``, SIGKILL the rest; idempotent."""
        if self._thread is None or self._stopped.is_set():
            return
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            try:
                self._call(self._stop_all, timeout=self.grace_s + 10.0)
            except RuntimeError:  # the supervisor ended meanwhile
                pass
            self._thread.join(timeout=5.0)
        else:
            self._stop_all()
        self._stopped.set()
        atexit.unregister(self.stop)

    def run_until_signal(self, stop: threading.Event | None = None,
                         on_ready: Callable[[], None] | None = None) -> int:
        """Block (main thread) until SIGINT/SIGTERM or ``stop`` is set, then stop every child.

        Returns the signal received (0 when ``stop`` was set); ``on_ready`` runs once the handlers are in.
        """
        from runtime.service import wait_for_signal

        try:
            return wait_for_signal(stop, on_ready)
        finally:
            self.stop()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- the supervisor thread -------------------------------------------------------
    def _call(self, fn: Callable, *args, timeout: float | None = 30.0):
        if self._thread is None or not self._thread.is_alive():
            raise RuntimeError("launcher is not running")
        future: Future = Future()
        self._commands.put((fn, args, future))
        return future.result(timeout=timeout)

    def _supervise(self) -> None:
        try:
            while not self._stopping:
                try:
                    fn, args, future = self._commands.get(timeout=self.poll_s)
                except queue.Empty:
                    pass
                else:
                    try:
                        future.set_result(fn(*args))
                    except Exception as exc:  # noqa: BLE001 -- handed to the caller, who re-raises it
                        future.set_exception(exc)
                self._reap_and_respawn()
        finally:
            if not self._stopping:  # a bug in here: never leave children behind
                self._stop_all()
            # Fail any call still waiting, so no caller blocks forever.
            while True:
                try:
                    _, _, future = self._commands.get_nowait()
                except queue.Empty:
                    break
                future.set_exception(RuntimeError("launcher stopped"))

    def _emit(self, event: ChildEvent) -> None:
        if event.kind == "exited" and event.returncode != 0:
            log.warning("child %s", event.describe())
        elif event.kind == "gave_up":
            log.error("child %s", event.describe())
        else:
            log.info("child %s", event.describe())
        with self._changed:
            self.events.append(event)
            self._changed.notify_all()
        if self.on_event is not None:
            try:
                self.on_event(event)
            except Exception:
                log.exception("on_event callback failed")

    def _spawn(self, child: _Child) -> int:
        spec = child.spec
        argv = spec.respawn_argv if child.starts and spec.respawn_argv is not None else spec.argv
        # preexec_fn with threads around: the function only calls prctl, getppid and _exit (no locks,
        # no imports), which is the one use Linux tools make of it; the alternative is an extra exec shim.
        child.proc = subprocess.Popen(list(argv), env=spec.env, cwd=spec.cwd, process_group=0,
                                      preexec_fn=self._preexec, close_fds=True)  # noqa: PLW1509
        child.starts += 1
        child.expect_exit = False
        child.respawn_at = None
        self._emit(ChildEvent(spec.name, "started", pid=child.proc.pid, respawns=child.respawns))
        return child.proc.pid

    def _add(self, spec: ChildSpec) -> int:
        existing = self._children.get(spec.name)
        if existing is not None and existing.proc is not None and existing.proc.poll() is None:
            raise ValueError(f"a child named {spec.name!r} is already running")
        child = _Child(spec)
        self._children[spec.name] = child
        return self._spawn(child)

    def _signal(self, name: str, sig: int) -> None:
        child = self._child(name)
        if child.proc is not None and child.proc.poll() is None:
            _killpg(child.proc.pid, sig)

    def _restart(self, name: str) -> int:
        child = self._child(name)
        if child.proc is not None and child.proc.poll() is None:
            child.expect_exit = True
            self._terminate([child])
            self._emit(ChildEvent(name, "stopped", pid=child.proc.pid, returncode=child.proc.returncode,
                                  respawns=child.respawns))
        return self._spawn(child)

    def _child(self, name: str) -> _Child:
        try:
            return self._children[name]
        except KeyError:
            raise KeyError(f"no child named {name!r}; children: {', '.join(self._children)}") from None

    def _reap_and_respawn(self) -> None:
        now = time.monotonic()
        for child in self._children.values():
            proc = child.proc
            if proc is not None and child.respawn_at is None and not child.expect_exit:
                returncode = proc.poll()
                if returncode is None:
                    continue
                self._emit(ChildEvent(child.spec.name, "exited", pid=proc.pid, returncode=returncode,
                                      respawns=child.respawns))
                child.expect_exit = True  # reported once
                if child.spec.respawn:
                    if child.respawns < child.spec.max_respawns:
                        delay = min(child.spec.backoff_s * 2 ** child.respawns, _MAX_BACKOFF_S)
                        child.respawn_at = now + delay
                        self._emit(ChildEvent(child.spec.name, "respawning", pid=proc.pid, delay_s=delay,
                                              respawns=child.respawns))
                    else:
                        self._emit(ChildEvent(child.spec.name, "gave_up", pid=proc.pid,
                                              respawns=child.respawns))
            elif child.respawn_at is not None and now >= child.respawn_at:
                child.respawns += 1
                try:
                    self._spawn(child)
                except OSError as exc:
                    log.error("could not respawn %s: %s", child.spec.name, exc)
                    child.respawn_at = None

    def _terminate(self, children: list[_Child]) -> None:
        """SIGTERM the groups, wait up to ``grace_s``, SIGKILL what is left, reap."""
        running = [(c, c.proc) for c in children if c.proc is not None and c.proc.poll() is None]
        for _, proc in running:
            _killpg(proc.pid, signal.SIGTERM)
        deadline = time.monotonic() + self.grace_s
        for child, proc in running:
            try:
                proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("child %s (pid %d) ignored SIGTERM for %.1f s: SIGKILL",
                            child.spec.name, proc.pid, self.grace_s)
        for _, proc in running:  # the group too: a grandchild must not survive its parent
            _killpg(proc.pid, signal.SIGKILL)
            proc.wait()

    def _stop_all(self) -> None:
        self._stopping = True
        children = list(self._children.values())
        for child in children:
            child.respawn_at = None
            child.expect_exit = True
        running = [(c, c.proc) for c in children if c.proc is not None and c.proc.poll() is None]
        self._terminate([c for c, _ in running])
        for child, proc in running:
            self._emit(ChildEvent(child.spec.name, "stopped", pid=proc.pid,
                                  returncode=proc.returncode, respawns=child.respawns))


def _killpg(pid: int, sig: int) -> None:
    try:
        os.killpg(pid, sig)  # the child leads its own group (process_group=0)
    except (ProcessLookupError, PermissionError):
        pass
