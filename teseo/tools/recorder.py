"""Record every message on ``teseo/**`` into an MCAP file (:mod:`teseo.tools.playback` reads it back).

Recording (:class:`Recorder`; ``teseo record``, ``teseo run --record``): a raw Zenoh
subscriber on ``teseo/**`` (or ``teseo/<robot>/**``), independent of any :class:`runtime.bus.Bus`,
so it sees the bytes exactly as they were sent, valid or not:

* one MCAP channel per key expression (``teseo/r1/body/scan``), message encoding ``msgpack``;
* the channel's schema is the JSON Schema generated from the topic's pydantic model
  (``schemas.topics``), schema encoding ``jsonschema``, named ``teseo.<Model>``; a key that is
  not in the contract gets a channel without a schema;
* log time = when the recorder received the message, on the wall clock (Unix ns: the host's
  monotonic clock plus the wall-minus-monotonic offset taken when the recording started, so it
  never jumps back), which Foxglove shows as dates; publish time = the sender's ``header.stamp_ns``
  on its monotonic clock (what every Node stamps with; the receive time when the payload has
  none). The metadata record ``teseo`` gives ``wall_minus_monotonic_ns``: on one machine
  log time - offset - publish time is the delivery latency;
* beside them, the Foxglove channels ``foxglove/<robot>/...`` (``teseo.tools.foxglove_view``: the world,
  frames, rangers, paths, decisions), protobuf-encoded Foxglove schemas, and, with ``live``, the same
  messages on the Foxglove WebSocket server (``teseo.tools.foxglove_live``);
* with ``json=True`` every message is also written, decoded, on a parallel channel
  ``json/<key>`` with message encoding ``json`` and the same schema: Foxglove cannot decode
  msgpack, it can decode JSON with a JSON Schema (docs/recording.md).

Queries (``body/reset``, ``status/...``) and liveliness tokens are not samples a subscriber
sees, so they are not recorded.
"""

from __future__ import annotations

import contextlib
import json
import logging
import queue
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Self

import msgpack
from pydantic import BaseModel

from schemas.topics import PREFIX, TOPICS, Topic

if TYPE_CHECKING:
    import zenoh

    from services.simulator.world import World
    from teseo.tools.foxglove_live import LiveServer

log = logging.getLogger("teseo.tools.playback")

#: The pub/sub topics (queries are never seen by a subscriber), by name.
PUBSUB: dict[str, Topic] = {t.name: t for t in TOPICS if t.reply is None}

RECORDING_NAME = "recording.mcap"  # what `teseo run --record` writes into the run folder
MSGPACK = "msgpack"
JSON = "json"
JSONSCHEMA = "jsonschema"
JSON_PREFIX = "json/"  # topic prefix of the JSON copies
STATUS_SERVICE = "recorder"  # `teseo record` answers teseo/<robot>/status/recorder
_MAX_PAYLOAD = 16 * 1024 * 1024  # as runtime.codec: a larger payload is recorded but not decoded

@dataclass(frozen=True)
class KeyInfo:
    """What a key expression ``teseo/<robot>/<name>`` is: its robot, topic name and (if known) Topic."""

    key: str
    robot: str
    name: str
    topic: Topic | None

    @property
    def model(self) -> type[BaseModel] | None:
        return self.topic.model if self.topic is not None else None


def parse_key(key: str, prefix: str = PREFIX) -> KeyInfo:
    parts = key.split("/", 2)
    if len(parts) < 3 or parts[0] != prefix:
        return KeyInfo(key, "", key, None)
    return KeyInfo(key, parts[1], parts[2], PUBSUB.get(parts[2]))


def json_schema(model: type[BaseModel]) -> bytes:
    """The JSON Schema of ``model``, as ``schemas.catalogue`` generates it, in compact UTF-8."""
    return json.dumps(model.model_json_schema(), separators=(",", ":")).encode()


def unpack_payload(payload: bytes) -> Any:
    """The msgpack value of ``payload``, or None when it is not msgpack (it is recorded all the same)."""
    if len(payload) > _MAX_PAYLOAD:
        return None
    try:
        return msgpack.unpackb(payload, raw=False, strict_map_key=True, use_list=True)
    except Exception:  # noqa: BLE001 -- msgpack raises several unrelated types on garbage
        return None


def header_stamp(value: Any) -> int | None:
    """``header.stamp_ns`` of an unpacked message, when it has a usable one (> 0)."""
    header = value.get("header") if isinstance(value, dict) else None
    stamp = header.get("stamp_ns") if isinstance(header, dict) else None
    if isinstance(stamp, int) and not isinstance(stamp, bool) and 0 < stamp < 2**64:
        return stamp
    return None


# -- recording ------------------------------------------------------------------------------------------

class Recorder:
    """Record ``teseo/**`` (or one robot's keys) from ``session`` into the MCAP file ``path``.

    The Zenoh callback only stamps the sample and queues it, so recording never slows the
    publishers (in one process, a local subscriber's callback runs on the publisher's thread);
    a writer thread does the MCAP work. Use as a context manager, or ``start()`` / ``close()``.
    ``counts`` holds the messages written per key; with ``serve_status`` the recorder answers the
    status query ``teseo/<robot>/status/recorder`` (a ServiceStatus whose ``received`` counts the
    messages written per topic), as every service does.
    """

    def __init__(self, session: zenoh.Session, path: str | Path | None, *, robot: str | None = None,
                 json_copies: bool = False, prefix: str = PREFIX, metadata: dict[str, str] | None = None,
                 serve_status: bool = False, clock: Callable[[], int] = time.monotonic_ns,
                 foxglove: bool = True, live: LiveServer | None = None,
                 world_for_trial: Callable[[int], World | None] | None = None):
        self.session = session
        self.path = Path(path) if path is not None else None  # None: no file (a live view only)
        self.foxglove = foxglove or live is not None
        self.live = live
        self.world_for_trial = world_for_trial
        self._views: dict = {}  # robot -> teseo.tools.foxglove_view.FoxgloveView
        self.foxglove_errors: Counter[str] = Counter()  # messages the Foxglove view could not convert
        self._wall_offset = time.time_ns() - time.monotonic_ns()
        self.robot = robot
        self.json_copies = json_copies
        self.prefix = prefix
        self.key_expr = f"{prefix}/{robot}/**" if robot else f"{prefix}/**"
        self.metadata = metadata or {}
        self.serve_status = serve_status
        self.clock = clock
        self.counts: Counter[str] = Counter()
        self._counts_lock = threading.Lock()
        self.undecodable: Counter[str] = Counter()  # payloads that are not msgpack maps (recorded as sent)
        self._queue: queue.SimpleQueue[tuple[int, str, bytes] | None] = queue.SimpleQueue()
        self._subscriber = None
        self._queryable = None
        self._thread: threading.Thread | None = None
        self._file = None
        self._writer = None
        self._schemas: dict[str, int] = {}  # model name -> schema id
        self._channels: dict[str, int] = {}  # channel topic -> channel id
        self._sequence = 0
        self._closed = False
        self.errors: list[BaseException] = []

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def messages(self) -> int:
        return sum(self.counts.values())

    def start(self) -> Self:
        import zenoh
        from mcap.writer import Writer

        self._wall_offset = time.time_ns() - time.monotonic_ns()
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "wb")  # noqa: SIM115 -- closed in close()
            self._writer = Writer(self._file)
            self._writer.start(profile="", library="teseo")
            meta = {"key_expr": self.key_expr, "log_clock": "wall", "publish_clock": "monotonic",
                    "wall_minus_monotonic_ns": str(self._wall_offset),
                    "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "message_encoding": MSGPACK,
                    "json_copies": str(self.json_copies).lower(), "foxglove": str(self.foxglove).lower()}
            self._writer.add_metadata("teseo", {**meta, **{k: str(v) for k, v in self.metadata.items()}})
        self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)
        self._thread.start()
        self._subscriber = self.session.declare_subscriber(
            self.key_expr, zenoh.handlers.Callback(self._on_sample, indirect=False))
        if self.serve_status:
            self._queryable = self.session.declare_queryable(
                f"{self.prefix}/{self.robot or '*'}/status/{STATUS_SERVICE}",
                zenoh.handlers.Callback(self._on_status, indirect=False))
        return self

    def _on_status(self, query: zenoh.Query) -> None:
        """Answer ``teseo/<robot>/status/recorder`` like a service: messages written per topic of that robot."""
        from runtime.codec import encode
        from schemas import Header, ServiceStatus

        robot = str(query.key_expr).split("/")[1]
        with self._counts_lock:  # the writer thread updates it
            counts = dict(self.counts)
        received = {parse_key(k, self.prefix).name[:64]: n for k, n in counts.items()
                    if parse_key(k, self.prefix).robot == robot}
        try:
            status = ServiceStatus(header=Header(robot=robot, trial=0, step=0, stamp_ns=time.monotonic_ns()),
                                   service=STATUS_SERVICE, state="recording", received=received)
            query.reply(query.key_expr, encode(status))
        except ValueError as exc:  # a robot id the contract refuses
            query.reply_err(str(exc)[:200].encode())
        finally:
            query.drop()

    def _on_sample(self, sample: zenoh.Sample) -> None:
        import zenoh

        if sample.kind != zenoh.SampleKind.PUT:
            return
        self._queue.put((self.clock() + self._wall_offset, str(sample.key_expr), sample.payload.to_bytes()))

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            try:
                self.write(*item)
            except Exception as exc:  # keep recording the rest
                self.errors.append(exc)
                log.exception("recorder: cannot write a message on %s", item[1])

    def _schema_id(self, model: type[BaseModel] | None) -> int:
        if model is None:
            return 0
        name = f"teseo.{model.__name__}"
        if name not in self._schemas:
            self._schemas[name] = self._writer.register_schema(name=name, encoding=JSONSCHEMA,
                                                               data=json_schema(model))
        return self._schemas[name]

    def _foxglove_messages(self, log_time_ns: int, publish: int, info: KeyInfo, value: dict) -> None:
        """The Foxglove messages this one implies, into the file's ``foxglove/...`` channels and the live view."""
        from pydantic import ValidationError

        from teseo.tools.foxglove_view import FoxgloveView, encoded

        try:
            message = info.model.model_validate(value)
        except ValidationError:  # not valid: recorded as sent, not drawn
            return
        view = self._views.get(info.robot)
        if view is None:
            view = self._views[info.robot] = FoxgloveView(info.robot, wall_offset_ns=self._wall_offset,
                                                          world_for_trial=self.world_for_trial)
        try:
            outs = view.feed(message)
        except Exception:  # a drawing must never lose the recording of the rest
            self.foxglove_errors[info.name] += 1
            log.exception("recorder: no Foxglove view of a message on %s", info.key)
            return
        for out in outs:
            schema_name, schema_encoding, schema_data, encoding, data = encoded(out)
            if self._writer is not None:
                key = f"{schema_name}/{schema_encoding}"
                if key not in self._schemas:
                    self._schemas[key] = self._writer.register_schema(name=schema_name, encoding=schema_encoding,
                                                                      data=schema_data)
                if out.topic not in self._channels:
                    self._channels[out.topic] = self._writer.register_channel(
                        topic=out.topic, message_encoding=encoding, schema_id=self._schemas[key],
                        metadata={"robot": info.robot, "view": "foxglove"})
                self._writer.add_message(channel_id=self._channels[out.topic], log_time=log_time_ns, data=data,
                                         publish_time=publish, sequence=0)
            if self.live is not None:
                self.live.log(out.topic, (schema_name, schema_encoding, schema_data), encoding, data, log_time_ns)

    def _channel_id(self, topic: str, encoding: str, info: KeyInfo) -> int:
        if topic not in self._channels:
            meta = {"key": info.key, "robot": info.robot, "topic": info.name}
            if info.model is not None:
                meta["model"] = info.model.__name__
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding=encoding, schema_id=self._schema_id(info.model), metadata=meta)
        return self._channels[topic]

    def write(self, log_time_ns: int, key: str, payload: bytes) -> None:
        """Write one received message (the writer thread calls it; tests may call it directly)."""
        info = parse_key(key, self.prefix)
        value = unpack_payload(payload)
        stamp = header_stamp(value)
        publish = stamp if stamp is not None else log_time_ns
        sequence = self._sequence % 2**32
        self._sequence += 1
        if self._writer is not None:
            self._writer.add_message(channel_id=self._channel_id(key, MSGPACK, info), log_time=log_time_ns,
                                     data=payload, publish_time=publish, sequence=sequence)
        with self._counts_lock:
            self.counts[key] += 1
        if not isinstance(value, dict):
            self.undecodable[key] += 1
            return
        if self.foxglove and info.model is not None:
            self._foxglove_messages(log_time_ns, publish, info, value)
        if self.json_copies and self._writer is not None:
            try:
                text = json.dumps(value, allow_nan=False, separators=(",", ":")).encode()
            except (TypeError, ValueError):  # bytes or NaN inside: not JSON; the msgpack copy is there
                return
            self._writer.add_message(channel_id=self._channel_id(JSON_PREFIX + key, JSON, info),
                                     log_time=log_time_ns, data=text, publish_time=publish, sequence=sequence)

    def close(self) -> None:
        """Stop listening, write what is queued, finish the file (summary and index)."""
        if self._closed:
            return
        self._closed = True
        for entity in (self._queryable, self._subscriber):
            if entity is not None:
                with contextlib.suppress(Exception):  # the session may be gone already
                    entity.undeclare()
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join()
        if self._writer is not None:
            self._writer.finish()
        if self._file is not None:
            self._file.close()
        if self.live is not None:
            self.live.close()


# -- reading ------------------------------------------------------------------------------------------------
