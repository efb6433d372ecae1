"""MCAP recording: `teseo run --record` and the Recorder (channels, schemas, counts, bytes, times, JSON copies)."""

from __future__ import annotations

import io
import json
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import msgpack
import pytest
import zenoh
from mcap.reader import make_reader

from runtime.bus import Bus
from runtime.codec import encode
from runtime.session import isolated_config
from schemas import Action, Header
from schemas import topics as T
from services.options import ServiceOptions
from teseo.analysis.run_folder import read_jsonl, read_trajectory
from teseo.experiment.plan import ExperimentConfig, run
from teseo.tools.playback import describe, read_recording, to_json_copy
from teseo.tools.recorder import JSON, JSON_PREFIX, JSONSCHEMA, MSGPACK, RECORDING_NAME, Recorder, json_schema
from tests.helpers import status, wait_until

ROOT = Path(__file__).resolve().parent.parent
R = "r1"


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory):
    """A short in-process run (2 trials of at most 6 steps) recorded with JSON copies."""
    out = tmp_path_factory.mktemp("rec") / "run"
    config = ExperimentConfig(options=ServiceOptions(seed=3), trials=2, max_steps=6, out=str(out), inproc=True,
                              plots=False, record=True, record_json=True)
    result = run(config, out=io.StringIO(), err=io.StringIO())
    return out, result


def _channels(path: Path) -> dict:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    return {ch.topic: (ch, summary.schemas.get(ch.schema_id)) for ch in summary.channels.values()}


def test_a_recorded_run_has_one_msgpack_channel_per_key_with_its_model_s_json_schema(recorded_run):
    out, _ = recorded_run
    channels = _channels(out / RECORDING_NAME)
    msgpack_keys = {topic for topic, (ch, _) in channels.items() if ch.message_encoding == MSGPACK}
    expected = {T.TRIAL, T.SCAN, T.CMD, T.VERDICT, T.STEP, T.TRUTH, T.SITUATION, T.ACTION, T.REINFORCEMENT,
                T.LEARNER_EVENT}
    assert {t.key(R) for t in expected} <= msgpack_keys
    for topic in msgpack_keys:
        ch, schema = channels[topic]
        model = next(t.model for t in T.TOPICS if t.key(R) == topic)
        assert (schema.name, schema.encoding) == (f"teseo.{model.__name__}", JSONSCHEMA)
        assert json.loads(schema.data) == model.model_json_schema()
        assert ch.metadata["robot"] == R and T.PREFIX + "/" + R + "/" + ch.metadata["topic"] == topic


def test_counts_match_what_the_run_wrote(recorded_run):
    out, result = recorded_run
    steps = sum(t["steps"] for t in result.trials)
    trials = len(result.trials)
    counts = describe(out / RECORDING_NAME)["channels"]
    count = {name: counts[T.PREFIX + "/" + R + "/" + name]["count"] for name in
             ("trial", "body/cmd", "body/step", "action", "reinforcement", "sim/truth", "situation",
              "learner/event", "body/verdict")}
    assert count["trial"] == 2 * trials  # start and end of each trial
    assert count["body/cmd"] == count["body/step"] == count["action"] == count["reinforcement"] == steps
    assert count["sim/truth"] == count["situation"] == count["learner/event"] == steps + trials
    phases = Counter(m.decode().phase for m in read_recording(out / RECORDING_NAME, topics=["body/scan"]))
    assert phases["settled"] == steps + trials
    assert phases["substep"] == count["body/verdict"] > 0


def test_bytes_are_as_sent_log_time_is_receipt_and_publish_time_the_sender_s_stamp(recorded_run):
    out, _ = recorded_run
    messages = list(read_recording(out / RECORDING_NAME))
    assert [m.log_time_ns for m in messages] == sorted(m.log_time_ns for m in messages)
    for m in messages:
        msg = m.decode()
        assert encode(msg) == m.data  # the codec is deterministic: the bytes are the message as it was packed
        assert m.publish_time_ns == msg.header.stamp_ns > 0
        assert m.log_time_ns >= m.publish_time_ns  # received after it was sent (one host, one monotonic clock)


def test_in_publish_order_every_message_comes_after_what_caused_it(recorded_run):
    """The senders' stamps (one host, one monotonic clock) order each message after its causes."""
    out, _ = recorded_run
    seen: set[tuple] = set()
    for m in read_recording(out / RECORDING_NAME, order="publish"):
        msg = m.decode()
        t, n = msg.header.trial, msg.header.step
        causes = {"situation": [("body/scan", t, n, "settled")],
                  "reinforcement": [("body/step", t, n), ("situation", t, n + 1)],
                  "body/cmd": [("action", t, n), ("situation", t, n)],
                  "body/step": [("body/cmd", t, n)]}.get(m.name, [])
        if m.name == "trial" and msg.event == "end":
            causes = [("reinforcement", t, n - 1)]
        assert all(c in seen for c in causes), (m.name, t, n, [c for c in causes if c not in seen])
        seen.add((m.name, t, n, msg.phase) if m.name == "body/scan" else (m.name, t, n))


def test_the_recorded_ground_truth_is_the_run_s_trajectory(recorded_run):
    out, result = recorded_run
    truth = [m.decode() for m in read_recording(out / RECORDING_NAME, topics=["sim/truth"])]
    for trial in result.trials:
        rows = read_trajectory(out / "trajectories" / f"trial_{trial['trial']:03d}.csv")
        poses = [c for t in truth if t.header.trial == trial["trial"] for c in (t.pose.x, t.pose.y)]
        assert poses == pytest.approx([c for r in rows for c in (r["x"], r["y"])], abs=1e-4)
    assert len(read_jsonl(out / "steps.jsonl")) == sum(t["steps"] for t in result.trials)


def test_json_copies_hold_the_same_values_on_json_channels_with_the_same_schema(recorded_run):
    out, _ = recorded_run
    channels = _channels(out / RECORDING_NAME)
    with open(out / RECORDING_NAME, "rb") as f:
        by_topic: dict[str, list] = {}
        for _, ch, msg in make_reader(f).iter_messages(log_time_order=False):
            by_topic.setdefault(ch.topic, []).append(msg)
    for topic, (ch, schema) in channels.items():
        if ch.message_encoding != MSGPACK:
            continue
        copy_ch, copy_schema = channels[JSON_PREFIX + topic]
        assert copy_ch.message_encoding == JSON and copy_schema.data == schema.data
        originals, copies = by_topic[topic], by_topic[JSON_PREFIX + topic]
        assert [json.loads(c.data) for c in copies] == [msgpack.unpackb(o.data) for o in originals]
        assert [(c.log_time, c.publish_time) for c in copies] == [(o.log_time, o.publish_time) for o in originals]


def test_a_json_copy_can_be_made_afterwards_from_a_msgpack_only_recording(tmp_path):
    src = tmp_path / "a.mcap"
    with zenoh.open(isolated_config()) as session, Recorder(session, src, robot=R):
        for n in range(3):
            session.put(T.ACTION.key(R), encode(Action(header=Header(robot=R, trial=1, step=n, stamp_ns=10 + n),
                                                       direction_deg=5.0 * n, source="baseline")))
    dst = tmp_path / "b.mcap"
    assert to_json_copy(src, dst) == 6
    channels = describe(dst)["channels"]
    assert channels[JSON_PREFIX + T.ACTION.key(R)] == {"message_encoding": JSON, "schema": "teseo.Action",
                                                       "schema_encoding": JSONSCHEMA, "count": 3}
    assert [m.data for m in read_recording(dst)] == [m.data for m in read_recording(src)]


def test_garbage_and_keys_outside_the_contract_are_recorded_as_sent_and_other_robots_are_not(tmp_path):
    path = tmp_path / "g.mcap"
    action = encode(Action(header=Header(robot=R, trial=1, step=0, stamp_ns=123), direction_deg=1.0, source="reflex"))
    with zenoh.open(isolated_config()) as session, Recorder(session, path, robot=R, json_copies=True) as rec:
        session.put(T.SCAN.key(R), b"\xc1 not msgpack")
        session.put(f"teseo/{R}/custom/thing", msgpack.packb({"a": 1}))
        session.put(T.ACTION.key(R), action)
        session.put(T.ACTION.key("r2"), action)
    assert rec.undecodable == Counter({T.SCAN.key(R): 1})
    messages = {m.key: m for m in read_recording(path)}
    assert set(messages) == {T.SCAN.key(R), f"teseo/{R}/custom/thing", T.ACTION.key(R)}
    scan = messages[T.SCAN.key(R)]
    assert scan.data == b"\xc1 not msgpack" and scan.publish_time_ns == scan.log_time_ns  # no stamp: receipt
    assert messages[T.ACTION.key(R)].publish_time_ns == 123 and messages[T.ACTION.key(R)].data == action
    channels = describe(path)["channels"]
    assert channels[f"teseo/{R}/custom/thing"]["schema"] is None  # not a key of the contract: no schema
    assert JSON_PREFIX + T.SCAN.key(R) not in channels  # nothing to copy as JSON
    assert json_schema(Action) == _channels(path)[T.ACTION.key(R)][1].data


def test_teseo_record_beside_a_running_system_records_until_sigint(router_endpoint, client_session, tmp_path,
                                                                   subprocess_env):
    out = tmp_path / "beside.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "teseo", "record", "--robot", R, "--connect", router_endpoint,
                             "--out", str(out)], cwd=ROOT, env=subprocess_env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().startswith(f"recording teseo/{R}/** to {out}")
        pub = client_session.declare_publisher(T.ACTION.key(R))
        deadline = time.monotonic() + 10
        while not pub.matching_status.matching and time.monotonic() < deadline:  # the recorder's subscriber
            time.sleep(0.01)
        for n in range(5):
            pub.put(encode(Action(header=Header(robot=R, trial=1, step=n, stamp_ns=1000 + n), direction_deg=0.0,
                                  source="baseline")))
        client_session.put(T.ACTION.key("other"), b"x")  # another robot: not recorded
        tester = Bus(client_session, R, "tester")
        assert wait_until(lambda: status(tester, "recorder").received.get("action") == 5, timeout=10)
        assert status(tester, "recorder").state == "recording"
        tester.close()
    finally:
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 0, stderr
    assert f"5 messages on 1 keys in {out}" in stdout
    assert [m.decode().header.step for m in read_recording(out)] == [0, 1, 2, 3, 4]
    assert describe(out)["metadata"]["teseo"]["key_expr"] == f"teseo/{R}/**"


def test_record_refuses_to_overwrite_a_recording(tmp_path, capsys):
    from teseo.cli import main

    existing = tmp_path / "x.mcap"
    existing.write_bytes(b"")
    with pytest.raises(SystemExit) as exc:
        main(["record", "--out", str(existing)])
    assert exc.value.code == 2 and "never overwritten" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["record", "replay"])
def test_record_and_replay_help_need_neither_zenoh_nor_any_service(command, subprocess_env):
    from tests.test_cli import _BLOCKED_HELP

    result = subprocess.run([sys.executable, "-c", _BLOCKED_HELP, command, "--help"], env=subprocess_env, cwd=ROOT,
                            capture_output=True, text=True, timeout=30, check=False)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f"usage: teseo {command}")
