"""Bad input for every key a robot's services listen on, sent while a run is going (docs/faults.md).

:class:`BadPayloads` (pure, seeded) makes the payloads, from messages seen on the bus:

===================  =====================================================================  ==============
kind                 what                                                                   refused by
===================  =====================================================================  ==============
``random_bytes``     0-300 random bytes (and, once in a while, a payload over the size cap)  the bus
``wrong_shape``      valid msgpack that is no such message: a list, a number, a map of      the bus
                     unknown keys, another topic's message, a header that is a list
``out_of_range``     a message seen, with one value made invalid: NaN, +-inf, out of its     the bus
                     bounds, the wrong type, a string too long, a list too short or long,
                     schema version 2, a robot id that is no id (checked: it never decodes)
``other_robot``      a message seen, with another robot's id in its header                  the bus
``replay``           a message seen, byte for byte, again                                   the cores
``out_of_order``     a message seen, with an older step (or trial) in its header            the cores
===================  =====================================================================  ==============

The first four never decode (:data:`UNDECODABLE`): every subscriber of the key counts each of
them under ``rejected["<topic>:<kind>"]`` before any core sees it. Replays and older sequence
numbers are valid messages that the services must drop as stale or duplicate. A *valid* message
with a new (future) step is not bad input but a forgery: nothing in a message tells it from the
real one, which is what the router's access control is for (docs/deploy.md), so it is not sent.

:class:`Flood` records what the robot publishes and sends a mix of the above on every key, and
garbage to every queryable (``body/reset``, ``body/info``, ``learner/snapshot``, ``status/*``),
plus replayed resets of trials that have moved, from a thread, until stopped.
"""

from __future__ import annotations

import math
import random
import threading
import time
from collections import Counter, defaultdict, deque
from collections.abc import Sequence
from typing import Any, Self

import msgpack
from pydantic import BaseModel

from runtime.codec import DecodeError, decode, encode
from schemas import Empty, GroundTruth, Header, ResetRequest, TrialControl
from schemas import topics as T
from schemas.topics import Topic, status_topic

#: Every key a service (or the runner) subscribes to.
FLOODED: tuple[Topic, ...] = (T.TRIAL, T.SCAN, T.CMD, T.VERDICT, T.STEP, T.SITUATION, T.ACTION, T.REINFORCEMENT,
                              T.TRUTH, T.SAFETY_STATE, T.LEARNER_EVENT)
KINDS = ("random_bytes", "wrong_shape", "out_of_range", "other_robot", "replay", "out_of_order")
#: Kinds that never decode: each subscriber of the key counts every one of them.
UNDECODABLE = frozenset(KINDS[:4])
#: What the bus counts them as.
DECODE_REJECTIONS = frozenset({"not_msgpack", "not_a_map", "invalid", "too_large", "other_robot"})
OTHER_ROBOT = "intruder"
_MAX_PAYLOAD = 16 * 1024 * 1024


class BadPayloads:
    """Bad payloads for a topic, made from messages seen on it (pure; ``rng`` seeds everything)."""

    def __init__(self, rng: random.Random):
        self.rng = rng

    def make(self, kind: str, topic: Topic, seen: Sequence[tuple[bytes, BaseModel]]) -> bytes | None:
        """One payload of ``kind`` for ``topic``; None when it needs a message seen and there is none yet."""
        if kind == "random_bytes":
            return self.random_bytes()
        if kind == "wrong_shape":
            return self.wrong_shape(topic, seen)
        if not seen:
            return None
        raw, msg = seen[self.rng.randrange(len(seen))]
        if kind == "replay":
            return raw
        if kind == "other_robot":
            return encode(_with_header(msg, robot=OTHER_ROBOT))
        if kind == "out_of_range":
            return self.out_of_range(topic, msg)
        if kind == "out_of_order":
            return self.out_of_order(topic, seen)
        raise ValueError(f"unknown kind {kind!r}")

    def random_bytes(self) -> bytes:
        if self.rng.random() < 0.002:
            return b"\x00" * (_MAX_PAYLOAD + 1)  # over the decoder's size cap
        return self.rng.randbytes(self.rng.randrange(0, 300))

    def wrong_shape(self, topic: Topic, seen: Sequence[tuple[bytes, BaseModel]]) -> bytes:
        others = [m for m in _SAMPLES if not isinstance(m, topic.model)]
        choices: list[Any] = [
            [1, 2, 3], 42, -1.5, "situation", None, True, b"bytes",
            {"header": [1, "r1", 0, 0, 0]},
            {"nothing": "here", "at": [1, 2]},
            {str(i): i for i in range(20)},
            [{"header": {"robot": "r1"}}],
        ]
        pick = self.rng.randrange(len(choices) + 1)
        if pick == len(choices):
            return encode(self.rng.choice(others))  # a valid message of another topic
        return msgpack.packb(choices[pick], use_bin_type=True)

    def out_of_range(self, topic: Topic, msg: BaseModel) -> bytes:
        """``msg`` with one leaf made invalid; re-drawn until it really does not decode."""
        for _ in range(50):
            doc = msg.model_dump(mode="python")
            paths = list(_leaves(doc))
            path = self.rng.choice(paths)
            _set(doc, path, self._bad_value(_get(doc, path), path))
            payload = msgpack.packb(doc, use_bin_type=True)
            if not _decodes(topic.model, payload):
                return payload
        doc = msg.model_dump(mode="python")
        doc["header"]["schema_version"] = 2
        return msgpack.packb(doc, use_bin_type=True)

    def _bad_value(self, value: Any, path: tuple) -> Any:
        if path[-1] == "schema_version":
            return 2
        if path[-1] == "robot":
            return self.rng.choice(["r1/*", "", "x" * 40, "r1 r2"])
        if isinstance(value, bool):
            return self.rng.choice(["yes", 2, None])
        if isinstance(value, float):
            return self.rng.choice([math.nan, math.inf, -math.inf, 1e12, -1e12, "0.5", None])
        if isinstance(value, int):
            return self.rng.choice([-1, 2**64 - 1, 0.5, "3", None])
        if isinstance(value, str):
            return self.rng.choice(["x" * 300, 7, None, "not-a-choice"])
        if isinstance(value, list):
            return value[:-1] if value and self.rng.random() < 0.5 else [*value, value[0] if value else 0.0, 1e9]
        return self.rng.choice(["?", -1, math.nan])

    def out_of_order(self, topic: Topic, seen: Sequence[tuple[bytes, BaseModel]]) -> bytes | None:
        """A message seen, with an older sequence number than the latest of its key: stale for everyone."""
        latest = seen[-1][1].header
        _, msg = seen[self.rng.randrange(len(seen))]
        h = msg.header
        if topic is T.TRIAL or h.step == 0 or self.rng.random() < 0.3:
            if latest.trial <= 1:
                return None
            return encode(_with_header(msg, trial=self.rng.randrange(0, latest.trial)))
        older = self.rng.randrange(0, min(h.step, latest.step)) if min(h.step, latest.step) > 0 else None
        if older is None:
            return None
        return encode(_with_header(msg, step=older))


def _with_header(msg: BaseModel, **changes) -> BaseModel:
    header = msg.header.model_copy(update=changes)
    return msg.model_copy(update={"header": header})


def _decodes(model: type[BaseModel], payload: bytes) -> bool:
    try:
        decode(model, payload)
    except DecodeError:
        return False
    return True


def _leaves(doc: Any, path: tuple = ()):
    if isinstance(doc, dict):
        for key, value in doc.items():
            yield from _leaves(value, (*path, key))
    elif isinstance(doc, list) and doc and not isinstance(doc[0], (int, float, bool)):
        for i, value in enumerate(doc):
            yield from _leaves(value, (*path, i))
    else:
        yield path


def _get(doc: Any, path: tuple) -> Any:
    for key in path:
        doc = doc[key]
    return doc


def _set(doc: Any, path: tuple, value: Any) -> None:
    for key in path[:-1]:
        doc = doc[key]
    doc[path[-1]] = value


def _samples() -> list[BaseModel]:
    h = Header(robot="r1", trial=1, step=0)
    return [Empty(header=h), GroundTruth(header=h, pose={"x": 0.0, "y": 0.0, "theta_deg": 0.0}, path_m=0.0,
                                         collision=False),
            TrialControl(header=h, event="start", goal={"x": 1.0, "y": 1.0}, goal_tolerance_m=0.3, max_steps=5)]


_SAMPLES = _samples()


class Flood:
    """Sends bad payloads on every key of ``robot`` from a thread (``start`` / ``stop``), at about ``rate_hz``.

    It listens to the same keys and keeps the last messages of each (what it replays and mutates).
    ``sent[(topic name, kind)]`` counts what went out; ``undecodable(topic)`` how many of them every
    subscriber of that key must have counted as rejected by its bus.
    """

    def __init__(self, session, robot: str, *, seed: int = 0, rate_hz: float = 2000.0,
                 topics: Sequence[Topic] = FLOODED, kinds: Sequence[str] = KINDS,
                 services: Sequence[str] = ("simulator", "sensing", "safety", "evaluator", "learner"),
                 keep: int = 64, query_every: int = 50, burst: int = 20):
        from runtime.bus import Bus

        self.session = session
        self.robot = robot
        self.bus = Bus(session, robot, "flood")  # publishes only; it subscribes to nothing
        self.payloads = BadPayloads(random.Random(seed))
        self.rng = random.Random(seed + 1)
        self.period = 1.0 / rate_hz
        self.burst = burst  # payloads sent back to back between two sleeps
        self.topics = tuple(topics)
        self.kinds = tuple(kinds)
        self.queries = (T.RESET, T.INFO, T.SNAPSHOT, *(status_topic(s) for s in services))
        self.query_every = query_every
        self.seen: dict[str, deque[tuple[bytes, BaseModel]]] = defaultdict(lambda: deque(maxlen=keep))
        self.sent: Counter[tuple[str, str]] = Counter()
        self.replies: Counter[str] = Counter()  # answers to the flood's queries: "ok" / "error"
        self.moved: dict[int, TrialControl] = {}  # trials whose body has moved: their start (for resets)
        self._starts: dict[int, TrialControl] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="flood", daemon=True)
        self._subscribers = [session.declare_subscriber(topic.key(robot), self._recorder(topic))
                             for topic in self.topics]

    def _recorder(self, topic: Topic):
        def on_sample(sample) -> None:
            raw = sample.payload.to_bytes()
            try:
                msg = decode(topic.model, raw)
            except DecodeError:
                return
            if msg.header.robot != self.robot:
                return
            with self._lock:
                self.seen[topic.name].append((raw, msg))
                if isinstance(msg, TrialControl) and msg.event == "start":
                    self._starts.setdefault(msg.header.trial, msg)
                if isinstance(msg, GroundTruth) and msg.header.step >= 1 and msg.header.trial in self._starts:
                    self.moved[msg.header.trial] = self._starts[msg.header.trial]
        return on_sample

    # -- running --------------------------------------------------------------------------------
    def start(self) -> Self:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(10)
        for sub in self._subscribers:
            sub.undeclare()
        self.bus.close()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def total(self) -> int:
        return sum(self.sent.values())

    def undecodable(self, topic_name: str) -> int:
        return sum(n for (name, kind), n in self.sent.items() if name == topic_name and kind in UNDECODABLE)

    def _run(self) -> None:
        n = 0
        while not self._stop.is_set():
            for _ in range(self.burst):
                n += 1
                if n % self.query_every == 0:
                    self._query()
                else:
                    self._publish()
            time.sleep(self.burst * self.period)

    def _publish(self) -> None:
        topic = self.rng.choice(self.topics)
        kind = self.rng.choice(self.kinds)
        with self._lock:
            seen = list(self.seen[topic.name])
        payload = self.payloads.make(kind, topic, seen)
        if payload is None:
            return
        self.bus.put_raw(topic.name, payload)
        self.sent[(topic.name, kind)] += 1

    def _query(self) -> None:
        with self._lock:
            moved = list(self.moved.values())
        if moved and self.rng.random() < 0.3:  # a reset of a trial the body has moved in: must be refused
            start = self.rng.choice(moved)
            request = ResetRequest(header=Header(robot=self.robot, trial=start.header.trial, step=0),
                                   goal=start.goal, seed=self.rng.randrange(2**32))
            self.session.get(T.RESET.key(self.robot), self._count_reply, payload=encode(request), timeout=2.0)
            self.sent[(T.RESET.name, "replay")] += 1
            return
        topic = self.rng.choice(self.queries)
        kind = self.rng.choice(("random_bytes", "wrong_shape"))
        payload = self.payloads.make(kind, topic, [])
        self.session.get(topic.key(self.robot), self._count_reply, payload=payload, timeout=2.0)
        self.sent[(topic.name, kind)] += 1

    def _count_reply(self, reply) -> None:
        with self._lock:
            self.replies["ok" if reply.ok is not None else "error"] += 1
