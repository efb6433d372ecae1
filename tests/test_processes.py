"""Real OS processes over Zenoh on loopback: typed exchange, garbage rejected, whole systems brought up.

The stand-in services below (``build_echo``, ``build_broken``) are loaded by the
child processes as ``NAME=test_processes:build_echo`` (tests/ is on their
PYTHONPATH), so nothing here depends on the real services being written.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh

from runtime.bus import Bus
from runtime.session import load_config
from schemas import Action, Empty, Header, LearnerEvent
from schemas import topics as T
from services.node import Node
from services.options import ServiceOptions

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent


# -- stand-in services ------------------------------------------------------------------
class EchoNode(Node):
    """Answers every valid Action with a LearnerEvent of the same trial and step."""

    def setup(self) -> None:
        self.bus.subscribe(T.ACTION, self._on_action)

    def _on_action(self, action: Action) -> None:
        self.trial = action.header.trial
        self.bus.put(T.LEARNER_EVENT, LearnerEvent(header=self.header(action.header.trial, action.header.step),
                                                   source="baseline", modules=len(self.bus.rejected)))


def build_echo(bus: Bus, options: ServiceOptions) -> EchoNode:
    node = EchoNode(bus)
    node.name = bus.service  # one class, several names
    return node


def build_broken(bus: Bus, options: ServiceOptions) -> Node:
    raise RuntimeError("this service cannot start")


class MuteNode(EchoNode):
    def start(self) -> MuteNode:  # works, but never declares its liveliness token
        self.setup()
        return self


def build_mute(bus: Bus, options: ServiceOptions) -> MuteNode:
    return MuteNode(bus)


# -- helpers -----------------------------------------------------------------------------
@pytest.fixture
def child_env(subprocess_env):
    env = dict(subprocess_env)
    env["PYTHONPATH"] = os.pathsep.join([str(TESTS), env["PYTHONPATH"]])
    return env


def _wait(predicate, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return predicate()


def _action(trial: int, step: int, robot: str = "r1") -> Action:
    return Action(header=Header(robot=robot, trial=trial, step=step), direction_deg=10.0, source="reflex")


def _status(bus: Bus, service: str):
    replies = bus.query(T.status_topic(service), Empty(header=Header(robot=bus.robot, trial=0, step=0)),
                        timeout=3.0)
    assert len(replies) == 1, f"no status from {service}"
    return replies[0]


def _start_service(spec: str, endpoint: str, env) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "teseo", "service", spec, "--robot", "r1",
                             "--connect", endpoint], env=env, cwd=ROOT)


def _stop(proc: subprocess.Popen) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        return proc.wait(timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


# A second process: waits for the echo service's liveliness token, publishes garbage and
# then valid actions, and prints how many echoes came back.
_SENDER = """
import json, sys, threading, zenoh
from runtime.bus import Bus
from runtime.session import load_config
from schemas import Action, Header
from schemas import topics as T
endpoint, n = sys.argv[1], int(sys.argv[2])
with zenoh.open(load_config("local", connect=[endpoint])) as session:
    bus = Bus(session, "r1", "sender")
    up, done, echoes = threading.Event(), threading.Event(), []
    bus.watch_alive(lambda name, alive: alive and name == "echo" and up.set())
    bus.subscribe(T.LEARNER_EVENT, lambda ev: (echoes.append(ev.header.step), len(echoes) == n and done.set()))
    assert up.wait(10), "echo never came up"
    bus.put_raw("action", b"\\xc1 garbage, not msgpack")
    bus.put_raw("action", b"\\x81\\xa6header\\x01")  # msgpack, but not an Action
    for step in range(n):
        bus.put(T.ACTION, Action(header=Header(robot="r1", trial=4, step=step), direction_deg=5.0,
                                 source="network", module=0))
    assert done.wait(10), f"only {len(echoes)} echoes"
    print(json.dumps({"echoes": echoes}), flush=True)
    bus.close()
"""


# -- two processes over a router -------------------------------------------------------------
def test_two_processes_exchange_typed_messages_and_garbage_is_counted_not_fatal(router_endpoint, child_env,
                                                                                client_session):
    echo = _start_service("echo=test_processes:build_echo", router_endpoint, child_env)
    try:
        sender = subprocess.run([sys.executable, "-c", _SENDER, router_endpoint, "5"], check=False,
                                env=child_env, cwd=ROOT,
                                capture_output=True, text=True, timeout=60)
        assert sender.returncode == 0, sender.stderr
        assert json.loads(sender.stdout)["echoes"] == [0, 1, 2, 3, 4]  # every valid message, in order

        observer = Bus(client_session, "r1", "observer")
        status = _status(observer, "echo")
        assert status.received["action"] == 5
        assert status.rejected == {"action:not_msgpack": 1, "action:invalid": 1}
        assert status.header.trial == 4  # the node's current trial

        # ...and the subscriber still works after the garbage.
        event = _round_trip(observer, trial=5)
        assert (event.header.trial, event.modules) == (5, 2)  # the echo saw both rejection kinds
        observer.close()
    finally:
        assert _stop(echo) == 0  # SIGTERM: the service closes cleanly and exits 0


def test_router_command_lets_services_started_one_by_one_find_each_other(child_env):
    router = subprocess.Popen([sys.executable, "-m", "teseo", "router", "--port", "0"], env=child_env,
                              cwd=ROOT, stdout=subprocess.PIPE, text=True)
    echo = None
    try:
        line = router.stdout.readline()
        assert line.startswith("router listening on tcp/127.0.0.1:")
        endpoint = line.split()[-1]
        echo = _start_service("echo=test_processes:build_echo", endpoint, child_env)
        with zenoh.open(load_config("local", connect=[endpoint])) as session:
            bus = Bus(session, "r1", "observer")
            seen = []
            bus.watch_alive(lambda name, alive: seen.append((name, alive)))
            assert _wait(lambda: ("echo", True) in seen)
            assert _status(bus, "echo").service == "echo"
            bus.close()
    finally:
        if echo is not None:
            assert _stop(echo) == 0
        assert _stop(router) == 0
        router.stdout.close()


# -- whole systems ---------------------------------------------------------------------------------
def _round_trip(bus_or_system, trial: int = 1) -> LearnerEvent:
    """Publish actions until the first echo comes back (a fresh subscription needs a moment to propagate)."""
    bus = getattr(bus_or_system, "bus", bus_or_system)
    got = []
    bus.subscribe(T.LEARNER_EVENT, got.append)
    for step in range(100):
        bus.put(T.ACTION, _action(trial, step, robot=bus.robot))
        if _wait(lambda: bool(got), timeout=0.1):
            return got[0]
    raise AssertionError("no echo")


def test_system_in_processes_starts_each_service_as_a_process_and_stops_them_all(child_env):
    from teseo.experiment.launch import System

    specs = ("echo=test_processes:build_echo", "other=test_processes:build_echo")
    with System(ServiceOptions(robot="r1"), services=specs, env=child_env) as system:
        system.wait_alive(timeout=30)
        pids = system.launcher.pids()
        assert sorted(pids) == ["echo", "other"]
        assert system.alive() == {"echo", "other"}
        event = _round_trip(system)
        assert event.header.robot == "r1" and event.source == "baseline"
        assert "echo" in system.describe() and str(pids["echo"]) in system.describe()
    for pid in pids.values():
        assert not Path(f"/proc/{pid}").exists() or "Z" in Path(f"/proc/{pid}/stat").read_text().split()[2]


def test_system_respawns_a_killed_service_process(child_env):
    from teseo.experiment.launch import System

    with System(ServiceOptions(robot="r1"), services=("echo=test_processes:build_echo",), env=child_env) as system:
        system.wait_alive(timeout=30)
        _round_trip(system)
        assert _status(system.bus, "echo").received["action"] >= 1
        first = system.launcher.pid("echo")
        system.launcher.kill("echo", signal.SIGKILL)
        assert _wait(lambda: ("echo", False) in system.alive_history)  # its token went with it
        system.wait_alive(timeout=30)
        assert system.launcher.pid("echo") not in (None, first)
        assert "action" not in _status(system.bus, "echo").received  # a fresh process answers
        exited = next(e for e in system.launcher.events if e.kind == "exited")
        assert (exited.name, exited.returncode) == ("echo", -signal.SIGKILL)
        assert [e.kind for e in system.launcher.events] == ["started", "exited", "respawning", "started"]


def test_wait_alive_fails_early_naming_the_service_that_died(child_env):
    from teseo.experiment.launch import System

    specs = ("echo=test_processes:build_echo", "broken=test_processes:build_broken")
    with System(ServiceOptions(robot="r1"), services=specs, env=child_env, respawn=False) as system, \
            pytest.raises(TimeoutError, match=r"broken.*broken \(pid \d+\) exited with code 1"):
        system.wait_alive(timeout=30)


def test_system_in_process_shares_one_session_and_gets_the_same_answers():
    from teseo.experiment.launch import System

    specs = ("echo=test_processes:build_echo", "other=test_processes:build_echo")
    with System(ServiceOptions(robot="r7"), inproc=True, services=specs) as system:
        system.wait_alive(timeout=5)
        assert system.launcher is None and sorted(system.nodes) == ["echo", "other"]
        got = []
        system.bus.subscribe(T.LEARNER_EVENT, got.append)
        system.bus.put(T.ACTION, _action(2, 3, robot="r7"))
        assert _wait(lambda: len(got) == 2)  # both stand-ins answer
        assert {(e.header.trial, e.header.step) for e in got} == {(2, 3)}
        assert _status(system.bus, "other").received["action"] == 1
    assert system.session.is_closed()


def test_wait_alive_names_the_missing_services():
    from teseo.experiment.launch import System

    specs = ("echo=test_processes:build_echo", "mute=test_processes:build_mute")
    with System(ServiceOptions(), inproc=True, services=specs) as system, \
            pytest.raises(TimeoutError, match="services not alive after .*: mute$"):
        system.wait_alive(timeout=0.3)
