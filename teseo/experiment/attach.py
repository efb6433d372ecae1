"""Trials against services that are already running, and the two-host deployment brought up for tests.

``teseo run`` starts its own services around an embedded router (teseo.experiment.launch.System). On a real
deployment (docs/deploy.md) the services run where they belong: the router and the onboard services on
the robot, the learner on the base station. This module

* runs the experiment's trials from a session attached to such a router: :func:`run_attached`, with the
  experiment's own :class:`teseo.experiment.runner.TrialRunner` and plan (``python -m teseo.experiment.attach --help``);
* brings the deployment up as processes, for the tests and benchmarks: :class:`Deployment`, each side
  optionally in its own network namespace, the learner optionally through the link emulator.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Self

from services.options import ServiceOptions

log = logging.getLogger("teseo.experiment.attach")

ROOT = Path(__file__).resolve().parent.parent
ONBOARD = ("simulator", "sensing", "safety", "evaluator")  # the services on the robot
EVERY_SERVICE = (*ONBOARD, "learner")


# -- trials from an attached session ------------------------------------------------------------------

def wait_alive(bus, names: Sequence[str], timeout: float) -> None:
    """Block until every service in ``names`` has its liveliness token up; TimeoutError names the missing."""
    alive: set[str] = set()
    changed = threading.Condition()

    def on_change(service: str, up: bool) -> None:
        with changed:
            (alive.add if up else alive.discard)(service)
            changed.notify_all()

    bus.watch_alive(on_change)
    deadline = time.monotonic() + timeout
    with changed:
        while missing := [n for n in names if n not in alive]:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError(f"services not alive after {timeout:.0f} s: {', '.join(missing)}")
            changed.wait(min(remaining, 0.2))


def run_attached(bus, options: ServiceOptions, *, trials: int, max_steps: int, runner_config=None,
                 alive_timeout_s: float = 60.0, services: Sequence[str] = EVERY_SERVICE) -> list[dict]:
    """Wait for ``services``, then run ``trials`` trials of the experiment's plan over ``bus``; their records."""
    from teseo.experiment.plan import ExperimentConfig, clearance_for_spec, plan_trials
    from teseo.experiment.runner import RunnerConfig, TrialRunner

    plan = plan_trials(ExperimentConfig(options=options, trials=trials, max_steps=max_steps))
    wait_alive(bus, services, alive_timeout_s)
    runner = TrialRunner(bus, runner_config or RunnerConfig(), clearance_for_spec(options.world))
    records = []
    for spec in plan:
        records.append(runner.run_trial(spec))
        log.info("trial %d: %s after %d steps", spec.trial, records[-1]["reason"], records[-1]["steps"])
    if records:
        runner.settle(records[-1]["trial"])
    return records


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m teseo.experiment.attach --connect EP [--config onboard] [--trials N] ...``: trials, JSON lines out."""
    parser = argparse.ArgumentParser(prog="python -m teseo.experiment.attach", description=main.__doc__)
    parser.add_argument("--connect", required=True, nargs="+", metavar="EP", help="the robot router's endpoint")
    parser.add_argument("--config", default="onboard", help="Zenoh profile of this session (default onboard)")
    parser.add_argument("--robot", default="r1")
    parser.add_argument("--world", default=ServiceOptions().world)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--trials", type=int, default=2)
    parser.add_argument("--max-steps", type=int, default=400)
    parser.add_argument("--stall-timeout", type=float, default=30.0)
    parser.add_argument("--alive-timeout", type=float, default=60.0)
    args = parser.parse_args(argv)
    logging.basicConfig(stream=sys.stderr, level=logging.INFO, format="%(asctime)s %(levelname)-7s [attach] "
                                                                      "%(name)s: %(message)s")
    import zenoh

    from runtime.bus import Bus
    from runtime.session import load_config
    from teseo.experiment.runner import RunnerConfig

    options = ServiceOptions(robot=args.robot, world=args.world, seed=args.seed)
    with zenoh.open(load_config(args.config, connect=args.connect)) as session:
        bus = Bus(session, options.robot, "runner")
        try:
            records = run_attached(bus, options, trials=args.trials, max_steps=args.max_steps,
                                   runner_config=RunnerConfig(stall_timeout_s=args.stall_timeout),
                                   alive_timeout_s=args.alive_timeout)
        finally:
            bus.close()
    for record in records:
        print(json.dumps(record), flush=True)
    return 1 if any(r["reason"] == "aborted" for r in records) else 0


# -- the deployment as processes (tests, benchmarks) --------------------------------------------------

@dataclass
class Deployment:
    """The robot's router and onboard services, and the off-board learner, as processes.

    The router listens on ``tls/<tls_host>:<tls_port>`` (the base station and safety) and
    ``tcp/127.0.0.1:<tcp_port>`` (the other onboard services), with deploy/onboard-router.json5: mutual
    TLS with the certificates in ``certs`` and its access control. ``robot_ns`` / ``base_ns`` run each
    side in a network namespace (``ip netns exec``); ``learner_connect`` is where the learner connects
    (default: the router's TLS endpoint at ``robot_address``), e.g. a link emulator in between.
    """

    options: ServiceOptions
    certs: Path
    tls_port: int
    tcp_port: int
    tls_host: str = "127.0.0.1"
    robot_address: str = "127.0.0.1"  # the robot as the learner reaches it (in its certificate)
    learner_connect: str | None = None
    robot_ns: str | None = None
    base_ns: str | None = None
    learner: bool = True
    env: dict[str, str] = field(default_factory=dict)
    grace_s: float = 5.0

    def __post_init__(self) -> None:
        self.launcher = None

    @property
    def tls_endpoint(self) -> str:
        return f"tls/{self.tls_host}:{self.tls_port}"

    @property
    def tcp_endpoint(self) -> str:
        return f"tcp/127.0.0.1:{self.tcp_port}"

    def _argv(self, ns: str | None, *args: str) -> list[str]:
        prefix = ["ip", "netns", "exec", ns] if ns else []
        return [*prefix, sys.executable, "-m", "teseo", *args]

    def _env(self) -> dict[str, str]:
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH", "")) if p)
        env.setdefault("PYTHONUNBUFFERED", "1")
        env["TESEO_CERTS"] = str(Path(self.certs).resolve())
        env.update(self.env)
        return env

    def service_argv(self, name: str) -> list[str]:
        from services.options import options_to_argv

        common = options_to_argv(self.options)
        if name == "learner":
            connect = self.learner_connect or f"tls/{self.robot_address}:{self.tls_port}"
            return self._argv(self.base_ns, "service", name, *common, "--config", "offboard", "--connect", connect)
        if name == "safety":
            return self._argv(self.robot_ns, "service", name, *common, "--config", "onboard-safety",
                              "--connect", f"tls/127.0.0.1:{self.tls_port}")
        return self._argv(self.robot_ns, "service", name, *common, "--config", "onboard",
                          "--connect", self.tcp_endpoint)

    def start(self) -> Self:
        from runtime.launcher import ChildSpec, Launcher

        env = self._env()
        self.launcher = Launcher(grace_s=self.grace_s).start()
        try:
            self.launcher.add(ChildSpec("router", self._argv(self.robot_ns, "router", "--config", "onboard",
                                                             "--listen", self.tls_endpoint, self.tcp_endpoint),
                                        env=env))
            for name in (*ONBOARD, *(("learner",) if self.learner else ())):
                self.launcher.add(ChildSpec(name, self.service_argv(name), env=env))
        except BaseException:
            self.stop()
            raise
        return self

    def stop(self) -> None:
        if self.launcher is not None:
            self.launcher.stop()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def exits(self) -> list[str]:
        """Children that exited on their own (a crash), described."""
        if self.launcher is None:
            return []
        return [e.describe() for e in self.launcher.events if e.kind == "exited"]


if __name__ == "__main__":
    sys.exit(main())
