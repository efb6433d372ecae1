"""Typed publish/subscribe/query over one Zenoh session, namespaced per robot.

A :class:`Bus` belongs to one service. Everything it receives is decoded and
validated against the topic's model; a payload that fails is dropped, counted
in ``rejected["<topic>:<kind>"]`` and logged once per kind with the reason, so
garbage never reaches a service's core and never kills it.

Handlers run one at a time on the bus's own worker thread (``serial=True``,
the default), in arrival order: a service's core never sees two messages at
once, which keeps cores free of locks and lockstep runs deterministic.
``serial=False`` handlers run on Zenoh's thread and must only hand the
message over (e.g. put it in a queue).
"""

from __future__ import annotations

import contextlib
import logging
import queue
import threading
from collections import Counter
from collections.abc import Callable
from typing import Any

import zenoh
from pydantic import BaseModel

from runtime.codec import DecodeError, decode, encode

log = logging.getLogger("teseo.bus")


class Bus:
    def __init__(self, session: zenoh.Session, robot: str, service: str, prefix: str = "teseo"):
        self.session = session
        self.robot = robot
        self.service = service
        self.prefix = prefix
        self.received: Counter[str] = Counter()
        self.rejected: Counter[str] = Counter()
        self._logged_kinds: set[str] = set()
        self._declared: list[Any] = []
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._work: queue.Queue[tuple[Callable[..., None], tuple] | None] = queue.Queue()
        self._worker = threading.Thread(target=self._run_worker, name=f"bus-{service}", daemon=True)
        self._closed = False
        self._stopping = threading.Event()  # ends the liveliness resync
        self.errors: list[BaseException] = []
        self._worker.start()

    # -- keys -----------------------------------------------------------------
    def key(self, topic_name: str) -> str:
        return f"{self.prefix}/{self.robot}/{topic_name}"

    def alive_key(self, service: str) -> str:
        return self.key(f"alive/{service}")

    # -- publishing -------------------------------------------------------------
    def put(self, topic, model: BaseModel) -> None:
        """Publish ``model`` on ``topic`` (a :class:`schemas.topics.Topic`)."""
        if not isinstance(model, topic.model):
            raise TypeError(f"{topic.name} carries {topic.model.__name__}, not {type(model).__name__}")
        self.put_raw(topic.name, encode(model))

    def put_raw(self, topic_name: str, payload: bytes) -> None:
        pub = self._publishers.get(topic_name)
        if pub is None:
            pub = self.session.declare_publisher(self.key(topic_name),
                                                 congestion_control=zenoh.CongestionControl.BLOCK)
            self._publishers[topic_name] = pub
        pub.put(payload)

    # -- receiving --------------------------------------------------------------
    def _decode(self, topic, payload: bytes, model_type: type[BaseModel] | None = None) -> BaseModel | None:
        model_type = model_type or topic.model
        try:
            msg = decode(model_type, payload)
        except DecodeError as exc:
            self.reject(topic.name, exc.kind, exc.detail)
            return None
        header = getattr(msg, "header", None)
        if header is not None and header.robot != self.robot:
            self.reject(topic.name, "other_robot", f"robot {header.robot!r} on {self.robot!r}'s key")
            return None
        self.received[topic.name] += 1
        return msg

    def reject(self, topic_name: str, kind: str, detail: str = "") -> None:
        """Count (and log once per kind) a message that is dropped; cores' rejections come here too."""
        label = f"{topic_name}:{kind}"
        self.rejected[label] += 1
        if label not in self._logged_kinds:
            self._logged_kinds.add(label)
            log.warning("%s: dropped a message on %s (%s): %s (logged once per kind; see counters)",
                        self.service, topic_name, kind, detail)

    def subscribe(self, topic, handler: Callable[[Any], None], *, serial: bool = True) -> None:
        def on_sample(sample: zenoh.Sample) -> None:
            msg = self._decode(topic, sample.payload.to_bytes())
            if msg is None:
                return
            if serial:
                self._work.put((handler, (msg,)))
            else:
                handler(msg)

        # indirect=False: run on Zenoh's receiving thread, so samples of different keys from one
        # session are queued in the order they arrived (an indirect callback has its own thread each).
        self._declared.append(self.session.declare_subscriber(
            self.key(topic.name), zenoh.handlers.Callback(on_sample, indirect=False)))

    def queryable(self, topic, handler: Callable[[Any], BaseModel | None]) -> None:
        """Answer queries on ``topic`` with ``handler(request) -> reply`` (run on the worker thread)."""

        def answer(query: zenoh.Query, request: BaseModel) -> None:
            reply = handler(request)
            if reply is not None:
                query.reply(query.key_expr, encode(reply))
            query.drop()

        def on_query(query: zenoh.Query) -> None:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            request = self._decode(topic, payload)
            if request is None:
                query.reply_err(f"rejected request on {topic.name}".encode())
                query.drop()
                return
            self._work.put((answer, (query, request)))

        self._declared.append(self.session.declare_queryable(
            self.key(topic.name), zenoh.handlers.Callback(on_query, indirect=False)))

    def query(self, topic, request: BaseModel, timeout: float = 5.0) -> list[BaseModel]:
        """Send ``request`` and return every valid reply (replies that fail validation are counted)."""
        replies = []
        for reply in self.session.get(self.key(topic.name), payload=encode(request), timeout=timeout):
            if reply.ok is None:
                assert reply.err is not None  # a zenoh reply is either ok or an error
                self.reject(topic.name, "reply_error", reply.err.payload.to_bytes().decode(errors="replace"))
                continue
            msg = self._decode(topic, reply.ok.payload.to_bytes(), topic.reply)
            if msg is not None:
                replies.append(msg)
        return replies

    # -- liveliness -------------------------------------------------------------
    def declare_alive(self) -> None:
        """Declare ``teseo/<robot>/alive/<service>`` for as long as this bus lives."""
        self._declared.append(self.session.liveliness().declare_token(self.alive_key(self.service)))

    def watch_alive(self, on_change: Callable[[str, bool], None], resync_s: float = 1.0) -> None:
        """``on_change(service, alive)`` for every token under ``alive/`` (current ones included), serially.

        A history subscriber through a router can miss a token declared at the same moment (seen
        once in a fresh-clone test run: safety never saw the learner). So every ``resync_s`` a
        liveliness query re-reads the tokens, and one that is there but not known alive is
        reported -- unless a liveliness change arrived while the query ran (then the next one
        decides). Tokens the query does not find are left to the subscriber's DELETE.
        """
        prefix = self.alive_key("")
        known: dict[str, bool] = {}  # touched on the worker thread only
        samples_seen = 0  # liveliness samples so far (Zenoh's thread counts, the resync compares)

        def deliver(service: str, alive: bool) -> None:
            known[service] = alive
            on_change(service, alive)

        def on_sample(sample: zenoh.Sample) -> None:
            nonlocal samples_seen
            samples_seen += 1
            service = str(sample.key_expr)[len(prefix):]
            self._work.put((deliver, (service, sample.kind == zenoh.SampleKind.PUT)))

        def reconcile(found: list[str], seen_before: int) -> None:
            if samples_seen != seen_before:
                return
            for service in found:
                if not known.get(service, False):
                    log.warning("%s: liveliness of %r found by query, missed by the subscriber",
                                self.service, service)
                    deliver(service, True)

        def resync() -> None:
            while not self._stopping.wait(resync_s):
                before = samples_seen
                try:
                    replies = self.session.liveliness().get(self.alive_key("**"), timeout=resync_s)
                    found = [str(r.ok.key_expr)[len(prefix):] for r in replies if r.ok is not None]
                except zenoh.ZError:  # the session closed under us
                    return
                self._work.put((reconcile, (found, before)))

        self._declared.append(self.session.liveliness().declare_subscriber(
            self.alive_key("**"), on_sample, history=True))
        if resync_s > 0:
            threading.Thread(target=resync, name=f"alive-{self.service}", daemon=True).start()

    # -- the worker -------------------------------------------------------------
    def call_soon(self, fn: Callable[..., None], *args) -> None:
        """Run ``fn(*args)`` on the worker thread, after what is already queued."""
        self._work.put((fn, args))

    def _run_worker(self) -> None:
        while True:
            item = self._work.get()
            if item is None:
                return
            fn, args = item
            try:
                fn(*args)
            except Exception as exc:  # a bug in one handler must not stop the service
                self.errors.append(exc)
                log.exception("%s: handler %s failed", self.service, getattr(fn, "__name__", fn))

    def drain(self, timeout: float = 5.0) -> None:
        """Block until everything queued so far has been handled (tests use it)."""
        done = threading.Event()
        self._work.put((done.set, ()))
        done.wait(timeout)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._stopping.set()
        for entity in [*reversed(self._declared), *self._publishers.values()]:
            with contextlib.suppress(Exception):  # already gone with the session
                entity.undeclare()
        self._work.put(None)
        if threading.current_thread() is not self._worker:
            self._worker.join(timeout=5.0)
