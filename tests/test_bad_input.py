"""Bad input on every key while a run is going (docs/faults.md): nothing crashes, nothing invalid moves the
body, the run learns exactly what a clean run of the same seed learns, and every refusal is counted."""

from __future__ import annotations

import random
from collections import Counter

import pytest

from runtime.codec import DecodeError, decode
from schemas import topics as T
from services.options import ServiceOptions
from teseo.experiment.launch import System
from teseo.experiment.plan import ExperimentConfig, clearance_for_spec, plan_trials
from teseo.experiment.runner import RunnerConfig, TrialRunner, TrialSink
from teseo.tools.fuzz import DECODE_REJECTIONS, FLOODED, KINDS, UNDECODABLE, BadPayloads, Flood

#: The keys each service subscribes to ("runner": the experiment's own bus).
SUBSCRIBED = {
    "simulator": {T.TRIAL, T.CMD, T.VERDICT},
    "sensing": {T.TRIAL, T.SCAN},
    "safety": {T.TRIAL, T.SCAN, T.ACTION, T.STEP, T.SITUATION},
    "evaluator": {T.TRIAL, T.STEP, T.SITUATION},
    "learner": {T.TRIAL, T.SITUATION, T.REINFORCEMENT},
    "runner": {T.TRUTH, T.STEP, T.REINFORCEMENT, T.ACTION, T.LEARNER_EVENT, T.SAFETY_STATE},
}
#: A box on the corridor's route: in the first trials the robot meets it (collisions, emergency stops,
#: stop_retract verdicts), so the flood meets every part of the protocol.
WORLD = "office_corridor_obstacle"


def _run(flood_seed: int | None):
    options = ServiceOptions(world=WORLD, seed=2)
    plan = plan_trials(ExperimentConfig(options=options, trials=3, max_steps=70))
    with System(options, inproc=True) as system:
        system.wait_alive(30)
        executed, forwarded = [], []
        sim, safety = system.nodes["simulator"], system.nodes["safety"]
        move, put = sim._move, safety.bus.put
        sim._move = lambda cmd: (executed.append(cmd), move(cmd))[1]
        safety.bus.put = lambda topic, msg: (forwarded.append(msg) if topic is T.CMD else None, put(topic, msg))[1]
        runner = TrialRunner(system.bus, RunnerConfig(), clearance_for_spec(WORLD))
        flood = Flood(system.session, "r1", seed=flood_seed or 0, rate_hz=4000)  # it records what it sees
        if flood_seed is not None:
            flood.start()
        steps: list[dict] = []
        try:
            trials = [runner.run_trial(spec, TrialSink(step_record=steps.append)) for spec in plan]
            runner.settle(plan[-1].trial)
        finally:
            flood.stop()
        for node in system.nodes.values():
            node.bus.drain()
        status = runner.service_status(system.names)
        status["runner"] = {"rejected": dict(system.bus.rejected)}
        errors = {name: list(node.bus.errors) for name, node in system.nodes.items()}
        missing = system.missing()
    for t in trials:
        t.pop("wall_s")
    return trials, steps, status, errors, missing, executed, forwarded, flood


@pytest.fixture(scope="module")
def clean():
    return _run(None)


def test_a_flood_of_bad_payloads_changes_nothing_and_every_refusal_is_counted(clean):
    trials, steps, status, errors, missing, executed, forwarded, flood = _run(flood_seed=11)
    assert flood.total >= 2000
    assert {kind for _, kind in flood.sent} == set(KINDS)
    assert {name for name, _ in flood.sent} >= {topic.name for topic in FLOODED}
    # nothing crashed, every service is up
    assert errors == {name: [] for name in errors} and missing == []
    # the body executed exactly what safety forwarded: nothing else reached it
    assert executed == forwarded and len(executed) == sum(t["steps"] for t in trials)
    # the same learning result, step by step, as the clean run with the same seed
    clean_trials, clean_steps, clean_status = clean[0], clean[1], clean[2]
    assert trials == clean_trials and steps == clean_steps
    assert all(s["rejected"] == {} for s in clean_status.values())  # a clean run rejects nothing
    # every undecodable payload was counted by every subscriber of its key, under its topic
    for service, topics in SUBSCRIBED.items():
        rejected = Counter(status[service]["rejected"])
        for topic in topics:
            counted = sum(n for key, n in rejected.items()
                          if key.rpartition(":")[0] == topic.name and key.rpartition(":")[2] in DECODE_REJECTIONS)
            assert counted == flood.undecodable(topic.name), (service, topic.name)
        # and the valid but stale / duplicated / replayed ones by the cores, by kind
        stale = {key for key in rejected if key.rpartition(":")[2] not in DECODE_REJECTIONS}
        assert stale or service == "runner", service  # the runner's book drops its own (TrialBook.dropped)
    assert status["simulator"]["rejected"].get("body/reset:stale", 0) == flood.sent[(T.RESET.name, "replay")] > 0
    assert all(any(key.startswith(f"status/{name}:") for key in status[name]["rejected"]) for name in
               ("simulator", "sensing", "safety", "evaluator", "learner"))


@pytest.mark.parametrize("kind", sorted(UNDECODABLE))
def test_every_payload_of_the_undecodable_kinds_is_refused_by_the_bus_checks(clean, kind):
    seen = clean[-1].seen  # real messages of every key, recorded during the clean run
    payloads = BadPayloads(random.Random(3))
    for topic in FLOODED:
        for _ in range(200 if seen[topic.name] else 0):
            payload = payloads.make(kind, topic, list(seen[topic.name]))
            try:
                msg = decode(topic.model, payload)
            except DecodeError:
                continue
            assert msg.header.robot != "r1", (kind, topic.name)  # decodes only with another robot's id


def test_the_same_flood_on_a_multi_process_run_crashes_no_process_and_changes_nothing(clean):
    import zenoh

    from runtime.session import load_config

    options = ServiceOptions(world=WORLD, seed=2)
    plan = plan_trials(ExperimentConfig(options=options, trials=2, max_steps=70))  # the clean run's first 2
    with System(options) as system:
        system.wait_alive(60)
        runner = TrialRunner(system.bus, RunnerConfig(), clearance_for_spec(WORLD))
        with zenoh.open(load_config("local", connect=[system.endpoint])) as session:
            flood = Flood(session, "r1", seed=12, rate_hz=2000).start()
            try:
                trials = [runner.run_trial(spec) for spec in plan]
                runner.settle(plan[-1].trial)
            finally:
                flood.stop()
        status = runner.service_status(system.names)
        exits = [e.describe() for e in system.launcher.events if e.kind in ("exited", "gave_up")]
    for t in trials:
        t.pop("wall_s")
    assert exits == [] and flood.total >= 2000
    assert trials == clean[0][:2]
    for service, topics in SUBSCRIBED.items():
        if service == "runner":
            continue
        rejected = status[service]["rejected"]
        for topic in topics:
            counted = sum(n for key, n in rejected.items()
                          if key.rpartition(":")[0] == topic.name and key.rpartition(":")[2] in DECODE_REJECTIONS)
            assert counted == flood.undecodable(topic.name), (service, topic.name)
