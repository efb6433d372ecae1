"""Read a recording of :mod:`teseo.tools.recorder` back, and replay it onto Zenoh.

Replay (:func:`replay`; ``teseo replay``): republishes the ``msgpack`` channels in the order
of the senders' stamps (publish time; or in log-time order, for senders on several hosts: see
:func:`replay_messages`), with the original spacing between messages (divided by ``speed``;
``speed=0``: no waiting), optionally only some topics, optionally under another robot id (the header's
``robot`` is rewritten, every other byte of the value kept). So one service can be started
alone and fed a real run: e.g. replay ``trial`` and ``body/scan`` into sensing, and compare
its Situations with the recorded ones.

:func:`read_recording`, :func:`describe` and :func:`to_json_copy` read a file without Zenoh.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import json
import logging
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import msgpack
from pydantic import BaseModel

from schemas.topics import PREFIX
from teseo.tools.recorder import JSON, JSON_PREFIX, MSGPACK, parse_key, unpack_payload

if TYPE_CHECKING:
    import zenoh


log = logging.getLogger("teseo.tools.playback")

@dataclass(frozen=True)
class RecordedMessage:
    """One message of a recording's msgpack channels."""

    key: str
    robot: str
    name: str  # the topic name after teseo/<robot>/
    log_time_ns: int
    publish_time_ns: int
    data: bytes
    model: type[BaseModel] | None

    def decode(self) -> BaseModel:
        """The message as its model (``runtime.codec.decode``: DecodeError if it is not valid)."""
        from runtime.codec import decode

        if self.model is None:
            raise ValueError(f"{self.key} is not a key of the contract")
        return decode(self.model, self.data)


def _topic_matches(name: str, key: str, patterns: Sequence[str] | None) -> bool:
    """``patterns`` are topic names or globs (``body/*``), or whole keys (``teseo/r1/trial``)."""
    if not patterns:
        return True
    return any(fnmatch.fnmatchcase(name, p) or fnmatch.fnmatchcase(key, p) for p in patterns)


ORDERS = ("publish", "log")


def read_recording(path: str | Path, *, topics: Sequence[str] | None = None, robot: str | None = None,
                   order: str = "log") -> Iterator[RecordedMessage]:
    """The msgpack messages of a recording (JSON copies skipped), optionally filtered.

    ``order="log"``: in log-time order (when the recorder received them); ``"publish"``: in the
    senders' stamp order (ties in log-time order), which is the causal order when every sender ran
    on one host: see :func:`replay_messages`.
    """
    if order not in ORDERS:
        raise ValueError(f"order must be one of {ORDERS}, not {order!r}")
    if order == "publish":
        yield from sorted(read_recording(path, topics=topics, robot=robot), key=lambda m: m.publish_time_ns)
        return
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
            if channel.message_encoding != MSGPACK:
                continue
            info = parse_key(channel.topic)
            if robot is not None and info.robot != robot:
                continue
            if not _topic_matches(info.name, info.key, topics):
                continue
            yield RecordedMessage(info.key, info.robot, info.name, message.log_time, message.publish_time,
                                  message.data, info.model)


def describe(path: str | Path) -> dict:
    """Channels (topic, encoding, schema, count), message count, time span and metadata of a recording."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    if summary is None:
        raise ValueError(f"{path} has no summary (was the recording finished?)")
    stats = summary.statistics
    channels = {}
    for cid, ch in sorted(summary.channels.items()):
        schema = summary.schemas.get(ch.schema_id)
        channels[ch.topic] = {"message_encoding": ch.message_encoding,
                              "schema": schema.name if schema else None,
                              "schema_encoding": schema.encoding if schema else None,
                              "count": stats.channel_message_counts.get(cid, 0) if stats else None}
    return {"messages": stats.message_count if stats else None,
            "start_ns": stats.message_start_time if stats else None,
            "end_ns": stats.message_end_time if stats else None,
            "channels": channels, "metadata": metadata}


def to_json_copy(src: str | Path, dst: str | Path) -> int:
    """Write ``dst``: the recording ``src`` with a ``json/<key>`` copy of every decodable message."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    written = 0
    with open(src, "rb") as f, open(dst, "wb") as out:
        reader = make_reader(f)
        writer = Writer(out)
        writer.start(profile="", library="teseo")
        for m in reader.iter_metadata():
            writer.add_metadata(m.name, {**m.metadata, "json_copies": "true"})
        schemas: dict[int, int] = {}
        channels: dict[tuple[int, str], int] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            if schema is not None and schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
            sid = schemas.get(schema.id, 0) if schema is not None else 0
            copies = [(channel.topic, channel.message_encoding, message.data)]
            if channel.message_encoding == MSGPACK:
                value = unpack_payload(message.data)
                if isinstance(value, dict):
                    try:
                        text = json.dumps(value, allow_nan=False, separators=(",", ":")).encode()
                        copies.append((JSON_PREFIX + channel.topic, JSON, text))
                    except (TypeError, ValueError):
                        pass
            for topic, encoding, data in copies:
                if (channel.id, topic) not in channels:
                    channels[(channel.id, topic)] = writer.register_channel(topic, encoding, sid, channel.metadata)
                writer.add_message(channels[(channel.id, topic)], message.log_time, data, message.publish_time,
                                   message.sequence)
                written += 1
        writer.finish()
    return written


# -- replay -----------------------------------------------------------------------------------------------------

def rewrite_robot(payload: bytes, robot: str) -> bytes:
    """``payload`` with ``header.robot`` set to ``robot``; every other value kept (floats stay float64)."""
    value = unpack_payload(payload)
    if not isinstance(value, dict) or not isinstance(value.get("header"), dict):
        return payload
    value["header"]["robot"] = robot
    return msgpack.packb(value, use_bin_type=True)


@dataclass
class ReplayStats:
    published: Counter[str] = dataclasses.field(default_factory=Counter)  # per topic name
    span_s: float = 0.0  # recorded time between the first and the last replayed message

    @property
    def messages(self) -> int:
        return sum(self.published.values())


def replay_messages(messages: Iterable[RecordedMessage], put: Callable[[str, bytes], None], *,
                    speed: float = 1.0, robot: str | None = None, prefix: str = PREFIX, order: str = "log",
                    clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep,
                    stop: threading.Event | None = None) -> ReplayStats:
    """Call ``put(key, payload)`` for each message, in the given order, at its recorded offset / ``speed``.

    The offset is the message's publish time (``order="publish"``) or log time (``"log"``) minus the
    first one's; ``speed=0`` puts them all at once. ``robot`` republishes under
    ``<prefix>/<robot>/<name>`` with the header rewritten. Pure apart from ``clock`` and ``sleep``,
    which the tests replace.

    Why publish order is the default of :func:`replay`: log times are receipt times, and the
    recorder receives a message at the same time as its other subscribers, not before them. In one
    process a subscriber's callback runs on the publisher's thread, so the services can react to a
    message (and the runner end the trial) before the recorder's callback for that very message has
    run: in log order, the last settled Scan of a trial may come after TrialControl(end). The
    senders' stamps are taken before they publish, on one monotonic clock when they share a host,
    so sorting by them puts every message before its consequences. Across hosts the monotonic
    clocks differ: replay such a recording in log order.
    """
    if speed < 0:
        raise ValueError("speed must be >= 0 (0: as fast as possible)")
    stats = ReplayStats()
    first: int | None = None
    last = 0
    start = clock()
    for msg in messages:
        if stop is not None and stop.is_set():
            break
        at = msg.publish_time_ns if order == "publish" else msg.log_time_ns
        if first is None:
            first = at
        last = max(last, at)
        if speed > 0:
            due = start + (at - first) / 1e9 / speed
            wait = due - clock()
            if wait > 0:
                sleep(wait)
        key, payload = msg.key, msg.data
        if robot is not None and msg.robot != robot:
            key, payload = f"{prefix}/{robot}/{msg.name}", rewrite_robot(msg.data, robot)
        put(key, payload)
        stats.published[msg.name] += 1
    stats.span_s = (last - first) / 1e9 if first is not None else 0.0
    return stats


def robots_in(path: str | Path) -> list[str]:
    return sorted({parse_key(topic).robot for topic, ch in describe(path)["channels"].items()
                   if ch["message_encoding"] == MSGPACK and parse_key(topic).robot})


def replay(session: zenoh.Session, path: str | Path, *, topics: Sequence[str] | None = None, speed: float = 1.0,
           robot: str | None = None, source_robot: str | None = None, order: str = "publish",
           stop: threading.Event | None = None, sleep: Callable[[float], None] = time.sleep) -> ReplayStats:
    """Republish the recording ``path`` on ``session`` (see :func:`replay_messages`)."""
    import zenoh

    if robot is not None and source_robot is None:
        recorded = robots_in(path)
        if len(recorded) > 1:
            raise ValueError(f"the recording holds robots {', '.join(recorded)}: say which one to replay "
                             "as the new robot (source robot)")
    publishers: dict[str, zenoh.Publisher] = {}

    def put(key: str, payload: bytes) -> None:
        if key not in publishers:
            publishers[key] = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
        publishers[key].put(payload)

    try:
        return replay_messages(read_recording(path, topics=topics, robot=source_robot, order=order), put,
                               speed=speed, robot=robot, order=order, stop=stop, sleep=sleep)
    finally:
        for pub in publishers.values():
            pub.undeclare()


def wait_for_services(session: zenoh.Session, robot: str, services: Sequence[str], timeout: float = 30.0,
                      prefix: str = PREFIX) -> list[str]:
    """Wait until each service's liveliness token ``teseo/<robot>/alive/<service>`` is up; the missing ones.

    A service declares its token after its subscribers, so once it is seen the service hears a replay.
    """
    missing = list(services)
    deadline = time.monotonic() + timeout
    while missing and time.monotonic() < deadline:
        for name in list(missing):
            replies = session.liveliness().get(f"{prefix}/{robot}/alive/{name}", timeout=1.0)
            if any(r.ok is not None for r in replies):
                missing.remove(name)
        if missing:
            time.sleep(0.05)
    return missing
