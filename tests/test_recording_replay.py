"""Replay: a recording fed to one service started alone gives that service's recorded outputs again."""

from __future__ import annotations

import io
import subprocess
import sys
from pathlib import Path

import pytest
import zenoh

from runtime.bus import Bus
from runtime.session import isolated_config, load_config
from schemas import topics as T
from services.evaluator.node import build as build_evaluator
from services.learner.node import build as build_learner
from services.options import ServiceOptions
from services.safety.node import build as build_safety
from services.sensing.node import build as build_sensing
from teseo.experiment.plan import ExperimentConfig, run
from teseo.tools.playback import RecordedMessage, read_recording, replay, replay_messages, wait_for_services
from teseo.tools.recorder import RECORDING_NAME
from tests.helpers import wait_until

ROOT = Path(__file__).resolve().parent.parent
R = "r1"


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    """A recording made here: a short in-process run, 2 trials of at most 6 steps."""
    out = tmp_path_factory.mktemp("replay") / "run"
    run(ExperimentConfig(options=ServiceOptions(seed=5), trials=2, max_steps=6, out=str(out), inproc=True,
                         plots=False, record=True), out=io.StringIO(), err=io.StringIO())
    return out / RECORDING_NAME


def _values(msg) -> dict:
    """A message's content apart from its sender's clock."""
    out = msg.model_dump()
    out["header"].pop("stamp_ns")
    return out


def _recorded(path: Path, topic: T.Topic) -> list[dict]:
    return [_values(m.decode()) for m in read_recording(path, topics=[topic.name])]


@pytest.fixture
def lone(router_endpoint):
    """Start one service alone on its own session; yields a function (name, build) -> started node."""
    opened = []

    def start(name, builder, options=None):
        session = zenoh.open(load_config("local", connect=[router_endpoint]))
        node = builder(Bus(session, R, name), options or ServiceOptions())
        node.start()
        opened.append((node, session))
        return node

    yield start
    for node, session in opened:
        node.close()
        session.close()


def _collect(session: zenoh.Session, topic: T.Topic) -> tuple[Bus, list]:
    bus = Bus(session, R, "tester")
    got: list = []
    bus.subscribe(topic, got.append)
    return bus, got


def test_teseo_replay_of_trial_scans_and_beacon_makes_a_lone_sensing_code_the_recorded_situations(
        recording, lone, client_session, router_endpoint, subprocess_env):
    sensing = lone("sensing", build_sensing)
    tester, got = _collect(client_session, T.SITUATION)
    expected = _recorded(recording, T.SITUATION)
    # the trial's goal is a beacon (the default): sensing codes each settled scan with its BeaconReading
    result = subprocess.run([sys.executable, "-m", "teseo", "replay", str(recording), "--topics", "trial", "body/scan",
                             "body/beacon", "--wait-for", "sensing", "--connect", router_endpoint], cwd=ROOT,
                            env=subprocess_env,
                            capture_output=True, text=True, timeout=60, check=False)
    assert result.returncode == 0, result.stderr
    assert "body/scan" in result.stdout and "situation" not in result.stdout  # only what was asked for
    assert wait_until(lambda: len(got) >= len(expected), timeout=10), dict(sensing.bus.rejected)
    assert [_values(m) for m in got] == expected
    assert dict(sensing.bus.rejected) == {}
    tester.close()


def test_replay_of_trial_steps_and_situations_makes_a_lone_evaluator_give_the_recorded_reinforcements(
        recording, lone, client_session):
    evaluator = lone("evaluator", build_evaluator)
    tester, got = _collect(client_session, T.REINFORCEMENT)
    expected = _recorded(recording, T.REINFORCEMENT)
    assert wait_for_services(client_session, R, ["evaluator"], timeout=10) == []
    stats = replay(client_session, recording, topics=["trial", "body/step", "situation"], speed=0)
    assert set(stats.published) == {"trial", "body/step", "situation"}
    assert wait_until(lambda: len(got) >= len(expected), timeout=10), dict(evaluator.bus.rejected)
    assert [_values(m) for m in got] == expected
    assert dict(evaluator.bus.rejected) == {}
    tester.close()


def test_replay_of_trial_scans_actions_steps_and_situations_makes_a_lone_safety_give_the_recorded_commands(
        recording, lone, client_session):
    safety = lone("safety", build_safety)
    token = client_session.liveliness().declare_token(f"teseo/{R}/alive/learner")  # the learner's, as recorded
    tester = Bus(client_session, R, "tester")
    commands: list = []
    verdicts: list = []
    tester.subscribe(T.CMD, commands.append)
    tester.subscribe(T.VERDICT, verdicts.append)
    expected = _recorded(recording, T.CMD), _recorded(recording, T.VERDICT)
    assert all(expected)
    assert wait_for_services(client_session, R, ["safety"], timeout=10) == []
    assert wait_until(lambda: safety.core.failsafe.learner_alive, timeout=10)
    replay(client_session, recording, topics=["trial", "situation", "action", "body/scan", "body/step"], speed=0)
    assert wait_until(lambda: (len(commands), len(verdicts)) >= tuple(map(len, expected)), timeout=10)
    assert ([_values(m) for m in commands], [_values(m) for m in verdicts]) == expected
    token.undeclare()
    tester.close()


def test_replay_of_trial_situations_and_reinforcements_makes_a_lone_learner_choose_the_recorded_actions(
        recording, lone, client_session):
    learner = lone("learner", build_learner, ServiceOptions(seed=5))  # the recorded run's seed
    tester, got = _collect(client_session, T.ACTION)
    expected = _recorded(recording, T.ACTION)
    assert len(expected) >= 10  # 2 trials of 6 steps
    assert wait_for_services(client_session, R, ["learner"], timeout=10) == []
    replay(client_session, recording, topics=["trial", "situation", "reinforcement"], speed=0)
    assert wait_until(lambda: len(got) >= len(expected), timeout=10), dict(learner.bus.rejected)
    assert [_values(m) for m in got] == expected
    assert dict(learner.bus.rejected) == {}
    tester.close()


def test_replay_keeps_the_recorded_spacing_divided_by_the_speed():
    now = [100.0]
    waits: list[float] = []

    def sleep(s: float) -> None:
        waits.append(s)
        now[0] += s

    msgs = [RecordedMessage(f"teseo/{R}/trial", R, "trial", t, t, b"\x80", None) for t in (5_000, 1_000_005_000,
                                                                                          3_000_005_000)]
    sent = []
    stats = replay_messages(msgs, lambda k, p: sent.append((k, now[0])), speed=2.0, clock=lambda: now[0], sleep=sleep)
    assert [t - 100.0 for _, t in sent] == pytest.approx([0.0, 0.5, 1.5])
    assert waits == pytest.approx([0.5, 1.0])
    assert stats.messages == 3 and stats.span_s == pytest.approx(3.0)
    waits.clear()
    replay_messages(msgs, lambda k, p: None, speed=0, clock=lambda: now[0], sleep=sleep)
    assert waits == []  # speed 0: as fast as possible


def test_replay_under_another_robot_rewrites_keys_and_headers_and_keeps_everything_else(recording):
    received: list[tuple[str, bytes]] = []
    with zenoh.open(isolated_config()) as session:
        session.declare_subscriber("teseo/**", zenoh.handlers.Callback(
            lambda s: received.append((str(s.key_expr), s.payload.to_bytes())), indirect=False))
        stats = replay(session, recording, topics=["body/*"], robot="r9", speed=0)
    originals = list(read_recording(recording, topics=["body/*"], order="publish"))  # replay's default order
    assert stats.messages == len(originals) == len(received) > 0
    assert {k for k, _ in received} == {f"teseo/r9/{m.name}" for m in originals}
    assert all(m.name.startswith("body/") for m in originals)
    for (key, payload), original in zip(received, originals, strict=False):
        msg = RecordedMessage(key, "r9", original.name, 0, 0, payload, original.model).decode()
        assert msg.header.robot == "r9"
        want = original.decode().model_dump()
        want["header"]["robot"] = "r9"
        assert msg.model_dump() == want
