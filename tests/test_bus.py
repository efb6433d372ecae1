"""The typed bus over a real Zenoh router: validated delivery, rejection counting, liveliness, queries."""

from __future__ import annotations

import time

import zenoh

from runtime.bus import Bus
from runtime.session import load_config
from schemas import Action, Empty, Header, ServiceStatus
from schemas import topics as T


def _wait(predicate, timeout=3.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


def test_subscriber_gets_valid_models_and_counts_garbage(router_endpoint):
    with zenoh.open(load_config("local", connect=[router_endpoint])) as s1, \
            zenoh.open(load_config("local", connect=[router_endpoint])) as s2:
        sender, receiver = Bus(s1, "r1", "sender"), Bus(s2, "r1", "receiver")
        got = []
        receiver.subscribe(T.ACTION, got.append)
        time.sleep(0.2)  # let the subscription reach the router
        good = Action(header=Header(robot="r1", trial=1, step=2), direction_deg=-45.0, source="reflex")
        sender.put_raw("action", b"\x00\xff not msgpack")
        sender.put(T.ACTION, good)
        sender.put_raw("action", b"\x81\xa1a\x01")  # valid msgpack, wrong shape
        sender.put(T.ACTION, good.model_copy(update={"header": good.header.model_copy(update={"robot": "r2"})}))
        sender.put(T.ACTION, good)
        assert _wait(lambda: len(got) == 2)
        assert got[0] == good
        assert receiver.rejected["action:not_msgpack"] == 1
        assert receiver.rejected["action:invalid"] == 1
        assert receiver.rejected["action:other_robot"] == 1
        sender.close()
        receiver.close()


def test_liveliness_and_queries(router_endpoint):
    with zenoh.open(load_config("local", connect=[router_endpoint])) as s1, \
            zenoh.open(load_config("local", connect=[router_endpoint])) as s2:
        watcher, worker = Bus(s1, "r1", "watcher"), Bus(s2, "r1", "worker")
        seen = []
        watcher.watch_alive(lambda service, alive: seen.append((service, alive)))
        worker.declare_alive()
        topic = T.status_topic("worker")
        worker.queryable(topic, lambda req: ServiceStatus(header=req.header, service="worker"))
        assert _wait(lambda: ("worker", True) in seen)
        replies = watcher.query(topic, Empty(header=Header(robot="r1", trial=0, step=0)), timeout=2.0)
        assert [r.service for r in replies] == ["worker"]
        worker.close()
        assert _wait(lambda: ("worker", False) in seen)
        watcher.close()


class _SessionWithoutHistory:
    """A real session whose liveliness subscribers get no history: a token declared before the
    subscriber is missed, as a history subscriber through a router once missed one."""

    def __init__(self, session):
        self._session = session

    def __getattr__(self, name):
        return getattr(self._session, name)

    def liveliness(self):
        real = self._session.liveliness()

        class Liveliness:
            def __getattr__(self, name):
                return getattr(real, name)

            def declare_subscriber(self, key, handler, history=False):
                return real.declare_subscriber(key, handler, history=False)

        return Liveliness()


def test_a_token_the_liveliness_subscriber_missed_is_found_by_the_resync(router_endpoint):
    with zenoh.open(load_config("local", connect=[router_endpoint])) as s1, \
            zenoh.open(load_config("local", connect=[router_endpoint])) as s2:
        worker = Bus(s2, "r1", "worker")
        worker.declare_alive()
        time.sleep(0.3)  # the token is at the router before anyone watches
        lossy = _SessionWithoutHistory(s1)
        deaf, watcher = Bus(lossy, "r1", "deaf"), Bus(lossy, "r1", "watcher")
        missed, seen = [], []
        deaf.watch_alive(lambda service, alive: missed.append((service, alive)), resync_s=0)
        watcher.watch_alive(lambda service, alive: seen.append((service, alive)), resync_s=0.3)
        assert _wait(lambda: seen == [("worker", True)])
        time.sleep(1.0)  # later queries find it again: reported once
        assert seen == [("worker", True)] and missed == []  # without the resync it stays unseen
        worker.close()
        assert _wait(lambda: seen == [("worker", True), ("worker", False)])
        deaf.close()
        watcher.close()
