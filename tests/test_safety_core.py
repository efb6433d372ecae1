"""The composed safety core: gate + emergency routine + fail-safe through one control step."""

from __future__ import annotations

from schemas import (
    N_BUMPERS,
    Action,
    Header,
    MotorCommand,
    Point2D,
    Pose2D,
    SafetyState,
    Scan,
    Situation,
    StepReport,
    TrialControl,
)
from services.safety.config import SafetyConfig
from services.safety.core import Drop, SafetyCore


def h(t, n):
    return Header(robot="r1", trial=t, step=n)


def substep(t, n, k, ir0=0.6, phase="substep"):
    return Scan(header=h(t, n), phase=phase, substep=k, sonar_m=[3.0] * 16, ir_m=[ir0] + [0.6] * 15,
                bumpers=[False] * N_BUMPERS, odom=Pose2D(x=0.0, y=0.0, theta_deg=0.0), turret_deg=0.0)


def step_report(t, n, stopped=False):
    return StepReport(header=h(t, n), travelled_m=0.1, commanded_m=0.254, clearance_m=0.05, collision=False,
                      stopped=stopped, retracted_m=0.1 if stopped else 0.0, substeps=2,
                      odom=Pose2D(x=0.0, y=0.0, theta_deg=0.0))


def started_core():
    core = SafetyCore(SafetyConfig())
    assert core.initial_state().state == "learner_lost"
    [ok] = core.on_alive("learner", True)
    assert ok.state == "ok"
    core.on_trial(TrialControl(header=h(1, 0), event="start", goal=Point2D(x=3.0, y=0.0), goal_tolerance_m=0.3,
                               max_steps=10))
    assert core.on_situation(Situation(header=h(1, 0), x=[1.0] * 40, goal_distance_m=3.0, goal_bearing_deg=0.0,
                                       odom=Pose2D(x=0.0, y=0.0, theta_deg=0.0))) == []
    return core


def test_one_step_with_an_emergency_stop():
    core = started_core()
    [cmd] = core.on_action(Action(header=h(1, 0), direction_deg=0.0, source="reflex"))
    assert isinstance(cmd, MotorCommand)
    scan = substep(1, 0, 1)
    v = core.verdict(scan)
    assert v.verdict == "continue" and core.on_verdict(scan, v) == []
    scan = substep(1, 0, 2, ir0=0.05)
    v = core.verdict(scan)
    assert v.verdict == "stop_retract" and v.substep == 2 and v.retract_m > 0
    [state] = core.on_verdict(scan, v)
    assert isinstance(state, SafetyState) and state.state == "stopped" and "substep 2" in state.detail
    assert core.on_step_report(step_report(1, 0, stopped=True)) == []
    [state] = core.on_situation(Situation(header=h(1, 1), x=[1.0] * 40, goal_distance_m=3.0,
                                          goal_bearing_deg=0.0, odom=Pose2D(x=0.0, y=0.0, theta_deg=0.0)))
    assert state.state == "ok" and state.header.step == 1


def test_substep_outside_the_motion_is_still_answered_and_counted():
    core = started_core()
    scan = substep(1, 0, 1, ir0=0.01)  # no motion forwarded
    v = core.verdict(scan)
    assert v.verdict == "stop_retract"
    [drop] = core.on_verdict(scan, v)
    assert isinstance(drop, Drop) and drop.kind == "outside_motion"
    assert core.failsafe.state[0] == "ok"  # a stop outside the motion does not change the state


def test_settled_scans_get_no_verdict():
    assert started_core().verdict(substep(1, 0, 0, phase="settled")) is None


def test_lost_learner_blocks_commands():
    core = started_core()
    [state] = core.on_alive("learner", False)
    assert state.state == "learner_lost"
    [drop] = core.on_action(Action(header=h(1, 0), direction_deg=0.0, source="reflex"))
    assert drop.kind == "learner_lost"


def test_a_motion_in_progress_stops_without_retracting_when_the_learner_is_lost():
    core = started_core()
    core.on_action(Action(header=h(1, 0), direction_deg=0.0, source="reflex"))
    assert core.verdict(substep(1, 0, 1)).verdict == "continue"
    core.on_alive("learner", False)
    v = core.verdict(substep(1, 0, 2))
    assert (v.verdict, v.retract_m, v.reason) == ("stop_retract", 0.0, "learner_lost")
    kept = SafetyCore(SafetyConfig(stop_when_learner_lost=False))  # the old behaviour, on request
    kept.on_alive("learner", True)
    kept.on_alive("learner", False)
    assert kept.verdict(substep(1, 0, 2)).verdict == "continue"


def test_an_action_that_overtook_its_situation_is_sent_when_the_situation_arrives():
    core = started_core()
    [first] = core.on_action(Action(header=h(1, 0), direction_deg=0.0, source="reflex"))
    assert isinstance(first, MotorCommand) and core.on_step_report(step_report(1, 0)) == []
    assert core.on_action(Action(header=h(1, 1), direction_deg=0.0, source="reflex")) == []  # held, not refused
    outs = core.on_situation(Situation(header=h(1, 1), x=[1.0] * 40, goal_distance_m=3.0, goal_bearing_deg=0.0,
                                       odom=Pose2D(x=0.0, y=0.0, theta_deg=0.0)))
    assert [type(o).__name__ for o in outs] == ["MotorCommand"] and outs[0].header.step == 1
