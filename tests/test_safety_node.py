"""The safety node alone over a real Zenoh router: gate, emergency routine and fail-safe, seen from outside."""

from __future__ import annotations

import time

import msgpack
import pytest
import zenoh

from runtime.bus import Bus
from runtime.session import load_config
from schemas import (
    N_BUMPERS,
    Action,
    Empty,
    Header,
    Point2D,
    Pose2D,
    Scan,
    Situation,
    StepReport,
    TrialControl,
)
from schemas import topics as T
from services.options import ServiceOptions
from services.safety.node import SafetyNode, build
from tests.helpers import wait_until as _wait


def h(t, n):
    return Header(robot="r1", trial=t, step=n)


def _scan(t, n, k, ir0=0.6):
    return Scan(header=h(t, n), phase="substep", substep=k, sonar_m=[3.0] * 16, ir_m=[ir0] + [0.6] * 15,
                bumpers=[False] * N_BUMPERS, odom=Pose2D(x=0.0, y=0.0, theta_deg=90.0), turret_deg=90.0)


def _situation(t, n):
    return Situation(header=h(t, n), x=[1.0] * 40, goal_distance_m=3.0, goal_bearing_deg=90.0,
                     odom=Pose2D(x=0.0, y=0.0, theta_deg=90.0))


class Outputs:
    def __init__(self, bus: Bus):
        self.cmds, self.verdicts, self.states = [], [], []
        bus.subscribe(T.CMD, self.cmds.append)
        bus.subscribe(T.VERDICT, self.verdicts.append)
        bus.subscribe(T.SAFETY_STATE, self.states.append)


@pytest.fixture
def safety(router_endpoint, client_session):
    tester = Bus(client_session, "r1", "tester")
    out = Outputs(tester)
    seen = set()
    tester.watch_alive(lambda service, alive: seen.add(service) if alive else seen.discard(service))
    time.sleep(0.1)  # let the test's subscriptions reach the router before the node publishes
    with zenoh.open(load_config("local", connect=[router_endpoint])) as session:
        node = build(Bus(session, "r1", "safety"), ServiceOptions(extra={"safety.retract_m": "0.08"}))
        assert isinstance(node, SafetyNode)
        node.start()
        assert _wait(lambda: "safety" in seen)
        yield node, tester, out
        tester.close()
        node.close()


def _status(tester):
    return tester.query(T.status_topic("safety"), Empty(header=h(0, 0)))[0]


def test_gate_forwards_one_command_per_step_and_the_routine_stops_the_motion(safety, client_session):
    node, tester, out = safety
    assert _wait(lambda: [s.state for s in out.states] == ["learner_lost"])
    learner = Bus(client_session, "r1", "learner")
    learner.declare_alive()
    assert _wait(lambda: [s.state for s in out.states] == ["learner_lost", "ok"])

    tester.put(T.TRIAL, TrialControl(header=h(1, 0), event="start", goal=Point2D(x=0.0, y=3.0),
                                     goal_tolerance_m=0.3, max_steps=20))
    assert _wait(lambda: _status(tester).header.trial == 1)
    tester.put(T.SITUATION, _situation(1, 0))
    assert _wait(lambda: _status(tester).received.get("situation") == 1)
    tester.put_raw(T.ACTION.name, b"\x93garbage")
    bad = Action(header=h(1, 0), direction_deg=0.0, source="reflex").model_dump()
    tester.put_raw(T.ACTION.name, msgpack.packb({**bad, "direction_deg": 270.0}))  # out of range: invalid
    tester.put(T.ACTION, Action(header=h(1, 2), direction_deg=0.0, source="reflex"))  # wrong step
    tester.put(T.ACTION, Action(header=h(1, 0), direction_deg=-90.0, source="network", module=0))
    tester.put(T.ACTION, Action(header=h(1, 0), direction_deg=45.0, source="network", module=0))  # duplicate
    assert _wait(lambda: len(out.cmds) == 1)
    assert out.cmds[0].heading_deg == pytest.approx(0.0) and out.cmds[0].distance_m == pytest.approx(0.254)

    tester.put(T.SCAN, _scan(1, 0, 1))
    tester.put(T.SCAN, _scan(1, 0, 2, ir0=0.04))
    assert _wait(lambda: len(out.verdicts) == 2)
    assert [(v.substep, v.verdict) for v in out.verdicts] == [(1, "continue"), (2, "stop_retract")]
    assert out.verdicts[1].retract_m == pytest.approx(0.08)
    assert _wait(lambda: out.states[-1].state == "stopped")
    assert _wait(lambda: _status(tester).state == "stopped")

    tester.put(T.STEP, StepReport(header=h(1, 0), travelled_m=0.1, commanded_m=0.254, clearance_m=0.04,
                                  collision=False, stopped=True, retracted_m=0.08, substeps=2,
                                  odom=Pose2D(x=0.0, y=0.02, theta_deg=90.0)))
    tester.put(T.SITUATION, _situation(1, 1))
    assert _wait(lambda: out.states[-1].state == "ok")

    learner.close()  # the learner goes away: nothing is forwarded until it is back
    assert _wait(lambda: out.states[-1].state == "learner_lost")
    tester.put(T.ACTION, Action(header=h(1, 1), direction_deg=0.0, source="reflex"))
    assert _wait(lambda: _status(tester).rejected.get("action:learner_lost") == 1)
    assert len(out.cmds) == 1

    rejected = _status(tester).rejected
    assert rejected["action:not_msgpack"] == 1 and rejected["action:invalid"] == 1
    assert rejected["action:wrong_step"] == 1
    assert rejected["action:duplicate"] == 1
    assert node.bus.errors == []


def test_substep_scans_are_answered_even_without_a_motion(safety):
    node, tester, out = safety
    tester.put_raw(T.SCAN.name, b"\xff\xff")
    tester.put(T.SCAN, _scan(7, 3, 1, ir0=0.01))
    assert _wait(lambda: len(out.verdicts) == 1)
    assert out.verdicts[0].verdict == "stop_retract" and out.verdicts[0].header.trial == 7
    rejected = _status(tester).rejected
    assert rejected == {"body/scan:not_msgpack": 1, "body/scan:outside_motion": 1}
    assert out.cmds == [] and node.bus.errors == []
