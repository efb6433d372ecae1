"""Bring up a whole robot: every service, in separate processes or in this one.

Multi-process (the default, what ``teseo run`` does): this process hosts an
embedded Zenoh router on a loopback port (profile ``<config>-router``) and
starts each service as its own OS process, ``python -m teseo service NAME
--connect tcp/127.0.0.1:PORT ...``, under a :class:`runtime.launcher.Launcher`
(respawn with back-off, no orphans).

In-process (``inproc=True``): one isolated Zenoh session (no network at all)
shared by every service, each with its own :class:`Bus` and node. Zenoh still
carries every message, so both modes run the same code paths.

Either way ``system.bus`` is a Bus named "runner" for the caller (the
experiment), and :meth:`System.wait_alive` waits for every service's
liveliness token ``teseo/<robot>/alive/<service>``.
"""

from __future__ import annotations

import logging
import os
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Self

import zenoh

from runtime.bus import Bus
from runtime.launcher import ChildSpec, Launcher
from runtime.session import free_port, isolated_config, load_config, loopback_endpoint
from services.options import ServiceOptions
from services.registry import SERVICE_NAMES, resolve_builder, service_name

log = logging.getLogger("teseo.experiment.launch")

ROOT = Path(__file__).resolve().parent.parent
RUNNER = "runner"  # the bus name of the caller (the experiment runner)
_OPEN_ATTEMPTS = 5  # a free port can be taken between free_port() and listen: retry with another


def router_profile(profile: str) -> str:
    """``local`` -> ``local-router`` when deploy/local-router.json5 exists, else ``profile`` itself."""
    from runtime.session import profile_path

    try:
        profile_path(f"{profile}-router")
    except FileNotFoundError:
        return profile
    return f"{profile}-router"


class System:
    """A robot's services, started and stopped together. Use as a context manager.

    ``services`` are names from :data:`services.registry.SERVICE_NAMES` or
    ``NAME=module.path:callable`` specs. ``env`` is added to the children's
    environment (multi-process mode only). ``connect`` joins a router that is
    already there (another robot's, say) instead of hosting one: in-process, the
    services' shared session is a client of it; multi-process, the children are.
    """

    def __init__(self, options: ServiceOptions, inproc: bool = False, services: Sequence[str] = SERVICE_NAMES,
                 port: int | None = None, respawn: bool = True, *, config: str = "local",
                 env: dict[str, str] | None = None, grace_s: float = 5.0, connect: str | None = None):
        self.options = options
        self.connect = connect
        self.inproc = inproc
        self.specs = tuple(services)
        self.names = tuple(service_name(spec) for spec in self.specs)  # validates every spec now
        if len(set(self.names)) != len(self.names):
            raise ValueError(f"duplicate service names in {self.names}")
        self.port = port
        self.respawn = respawn
        self.config = config
        self.env = env or {}
        self.grace_s = grace_s
        self.endpoint: str | None = None
        self.session: zenoh.Session | None = None
        self.bus: Bus | None = None
        self.launcher: Launcher | None = None
        self.nodes: dict[str, object] = {}
        self._alive: set[str] = set()
        self.alive_history: list[tuple[str, bool]] = []  # every liveliness change seen, in order
        self._alive_changed = threading.Condition()
        self._closed = False

    # -- lifecycle -----------------------------------------------------------------------
    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self) -> Self:
        try:
            if self.inproc:
                self._start_inproc()
            else:
                self._start_processes()
        except BaseException:
            self.close()
            raise
        return self

    def _open_runner_bus(self) -> None:
        self.bus = Bus(self.session, self.options.robot, RUNNER)
        self.bus.watch_alive(self._on_alive)

    def _start_inproc(self) -> None:
        builders = [resolve_builder(spec, self.options) for spec in self.specs]  # fail before opening
        self.session = zenoh.open(load_config(self.config, connect=[self.connect]) if self.connect
                                  else isolated_config())
        self._open_runner_bus()
        for name, build in zip(self.names, builders, strict=True):
            node = build(Bus(self.session, self.options.robot, name), self.options)
            self.nodes[name] = node
            node.start()

    def _start_processes(self) -> None:
        from runtime.session import profile_path
        from services.options import options_to_argv

        profile_path(self.config)  # a clear error before anything starts
        if self.connect:  # a router is there already: this process is one more client of it
            endpoint = self.connect
            self.session = zenoh.open(load_config(self.config, connect=[endpoint]))
        else:
            endpoint = self._open_router(router_profile(self.config))
        self.endpoint = endpoint
        self._open_runner_bus()
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH", "")) if p)
        env.setdefault("PYTHONUNBUFFERED", "1")
        env.update(self.env)
        common = options_to_argv(self.options) + ["--config", self.config, "--connect", endpoint]
        self.launcher = Launcher(grace_s=self.grace_s).start()
        for spec, name in zip(self.specs, self.names, strict=True):
            argv = [sys.executable, "-m", "teseo", "service", spec, *common]
            self.launcher.add(ChildSpec(name, argv, env=env, respawn=self.respawn,
                                        respawn_argv=self.respawn_argv(argv)))
        log.info("started %s around the router on %s", ", ".join(self.names), endpoint)

    def respawn_argv(self, argv: list[str]) -> list[str] | None:
        """A respawned (or restarted) service resumes from the run's checkpoints: ``argv + ["--resume"]``.

        Only when there is a checkpoint folder and the first start did not resume already; the learner
        is the only service with a checkpoint (the others ignore ``--resume``), and it starts from
        scratch when the folder holds none yet.
        """
        if self.options.checkpoint_dir is None or self.options.resume:
            return None
        return [*argv, "--resume"]

    def _open_router(self, profile: str) -> str:
        """Host the embedded router on ``port`` or a free loopback port; returns its endpoint."""
        for attempt in range(_OPEN_ATTEMPTS):
            endpoint = loopback_endpoint(self.port if self.port is not None else free_port())
            try:
                self.session = zenoh.open(load_config(profile, mode="router", listen=[endpoint]))
                return endpoint
            except zenoh.ZError:
                if self.port is not None or attempt == _OPEN_ATTEMPTS - 1:
                    raise
        raise AssertionError("unreachable")

    def close(self) -> None:
        """Stop everything: the runner's bus, the nodes or child processes, then the session."""
        if self._closed:
            return
        self._closed = True
        if self.bus is not None:
            self.bus.close()
        for name, node in reversed(list(self.nodes.items())):
            try:
                node.close()
            except Exception:
                log.exception("closing %s failed", name)
        if self.launcher is not None:
            self.launcher.stop()  # before the router goes, so children close their sessions cleanly
        if self.session is not None:
            self.session.close()

    # -- liveliness ----------------------------------------------------------------------------
    def _on_alive(self, service: str, alive: bool) -> None:
        with self._alive_changed:
            (self._alive.add if alive else self._alive.discard)(service)
            self.alive_history.append((service, alive))
            self._alive_changed.notify_all()

    def alive(self) -> set[str]:
        """Services whose liveliness token is up now (this system's and any other on the same robot)."""
        with self._alive_changed:
            return set(self._alive)

    def missing(self) -> list[str]:
        alive = self.alive()
        return [name for name in self.names if name not in alive]

    def wait_alive(self, timeout: float = 30.0) -> None:
        """Block until every service's liveliness token is seen; TimeoutError names the missing ones.

        In multi-process mode it fails early when a missing service's process exited for good.
        """
        deadline = time.monotonic() + timeout
        with self._alive_changed:
            while True:
                missing = [name for name in self.names if name not in self._alive]
                if not missing:
                    return
                dead = self._dead_children(missing)
                remaining = deadline - time.monotonic()
                if dead or remaining <= 0:
                    why = f"; {'; '.join(dead)}" if dead else ""
                    raise TimeoutError(f"services not alive after {timeout - max(remaining, 0):.1f} s: "
                                       f"{', '.join(missing)}{why}")
                self._alive_changed.wait(min(remaining, 0.1))

    def _dead_children(self, names: list[str]) -> list[str]:
        """Descriptions of the children among ``names`` that exited and will not be respawned."""
        if self.launcher is None:
            return []
        dead = []
        for name in names:
            events = [e for e in self.launcher.events if e.name == name]
            last_exit = next((e for e in reversed(events) if e.kind == "exited"), None)
            if events and events[-1].kind in ("exited", "gave_up") and \
                    (not self.respawn or events[-1].kind == "gave_up"):
                dead.append(last_exit.describe() if last_exit else f"{name} gave up")
        return dead

    def describe(self) -> str:
        """One line per service: who is up, and where."""
        alive = self.alive()
        lines = [f"robot {self.options.robot}: "
                 + ("in-process (one shared Zenoh session)" if self.inproc else f"router on {self.endpoint}")]
        pids = self.launcher.pids() if self.launcher is not None else {}
        for name in self.names:
            where = f"pid {pids[name]}" if name in pids else ("in-process" if self.inproc else "no process")
            lines.append(f"  {name:<10} {'up' if name in alive else 'DOWN':<5} {where}")
        return "\n".join(lines)

