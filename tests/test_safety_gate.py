"""The command gate: what it forwards (and how it turns direction into heading), and every rejection."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from schemas import Action, Header, MotorCommand, Point2D, Pose2D, Situation, StepReport, TrialControl
from services.safety.config import SafetyConfig
from services.safety.gate import CommandGate, Drop


def header(trial, step):
    return Header(robot="r1", trial=trial, step=step)


def trial(t, event="start"):
    return TrialControl(header=header(t, 0), event=event, goal=Point2D(x=5.0, y=0.0), goal_tolerance_m=0.3,
                        max_steps=50)


def situation(t, n, bearing=30.0):
    return Situation(header=header(t, n), x=[0.5] * 40, goal_distance_m=4.0, goal_bearing_deg=bearing,
                     odom=Pose2D(x=0.0, y=0.0, theta_deg=0.0))


def action(t, n, direction=-45.0):
    return Action(header=header(t, n), direction_deg=direction, source="reflex")


def report(t, n):
    return StepReport(header=header(t, n), travelled_m=0.254, commanded_m=0.254, clearance_m=1.0,
                      collision=False, stopped=False, retracted_m=0.0, substeps=5,
                      odom=Pose2D(x=0.254, y=0.0, theta_deg=0.0))


@pytest.fixture
def gate():
    g = CommandGate(SafetyConfig(), header)
    assert g.on_trial(trial(1)) is None
    assert g.on_situation(situation(1, 0)) is None
    return g


def test_action_of_the_latest_step_becomes_a_command_relative_to_the_goal(gate):
    cmd = gate.on_action(action(1, 0, direction=-45.0), learner_alive=True)
    assert isinstance(cmd, MotorCommand)
    assert (cmd.header.trial, cmd.header.step) == (1, 0)
    assert cmd.heading_deg == pytest.approx(-15.0) and cmd.distance_m == pytest.approx(0.254)
    assert gate.in_motion(1, 0)


@given(st.floats(-180, 180), st.floats(-180, 180))
def test_heading_is_goal_bearing_plus_direction_wrapped(bearing, direction):
    g = CommandGate(SafetyConfig(), header)
    g.on_trial(trial(1))
    g.on_situation(situation(1, 0, bearing=bearing))
    cmd = g.on_action(action(1, 0, direction=direction), learner_alive=True)
    assert -180.0 <= cmd.heading_deg <= 180.0
    assert (cmd.heading_deg - bearing - direction + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=1e-9)


def test_full_step_cycle_forwards_each_step_once(gate):
    assert isinstance(gate.on_action(action(1, 0), True), MotorCommand)
    assert gate.on_step_report(report(1, 0)) is None and gate.motion is None
    assert gate.on_situation(situation(1, 1)) is None
    assert isinstance(gate.on_action(action(1, 1), True), MotorCommand)


def test_action_of_an_older_trial_is_stale(gate):
    assert gate.on_action(action(0, 0), True).kind == "stale_trial"


def test_action_before_its_trial_starts_is_held_until_its_situation_arrives():
    g = CommandGate(SafetyConfig(), header)
    assert g.on_action(action(1, 0), True) is None  # its trial's start is on its way: held
    assert g.on_trial(trial(1)) is None and g.retry(True) is None  # still early: no situation yet
    assert g.on_situation(situation(1, 0)) is None
    cmd = g.retry(True)
    assert isinstance(cmd, MotorCommand) and (cmd.header.trial, cmd.header.step) == (1, 0)


def test_action_after_the_trial_ended_is_refused(gate):
    assert gate.on_trial(trial(1, event="end")) is None
    assert gate.on_action(action(1, 0), True).kind == "trial_ended"


def test_action_for_another_step_is_wrong_step(gate):
    assert gate.on_action(action(1, 2), True).kind == "wrong_step"  # two steps ahead: never valid
    gate.on_action(action(1, 0), True)
    gate.on_step_report(report(1, 0))
    gate.on_situation(situation(1, 1))
    assert gate.on_action(action(1, 2), True) is None  # the next step's: held
    gate.on_trial(trial(1, event="end"))
    assert gate.retry(True) == Drop("trial_ended", "action of trial 1 after its end", "action")


def test_action_before_its_situation_is_held_and_forwarded_when_it_arrives(gate):
    gate.on_action(action(1, 0), True)
    gate.on_step_report(report(1, 0))
    assert gate.on_action(action(1, 1), True) is None  # the learner's action overtook sensing's Situation
    assert gate.on_situation(situation(1, 1)) is None
    cmd = gate.retry(True)
    assert isinstance(cmd, MotorCommand) and cmd.header.step == 1


def test_second_action_for_a_forwarded_step_is_duplicate(gate):
    gate.on_action(action(1, 0), True)
    assert gate.on_action(action(1, 0, direction=10.0), True).kind == "duplicate"
    gate.on_step_report(report(1, 0))
    assert gate.on_action(action(1, 0), True).kind == "duplicate"


def test_action_while_the_previous_motion_is_unreported_is_held_until_its_report(gate):
    gate.on_action(action(1, 0), True)
    gate.on_situation(situation(1, 1))  # arrived before the step report of the motion
    assert gate.on_action(action(1, 1), True) is None and gate.retry(True) is None  # held, still early
    assert gate.on_action(action(1, 1), True) is None
    gate.on_step_report(report(1, 0))
    assert isinstance(gate.retry(True), MotorCommand)


def test_action_while_the_learner_is_lost_is_refused_and_can_come_again(gate):
    assert gate.on_action(action(1, 0), learner_alive=False).kind == "learner_lost"
    assert isinstance(gate.on_action(action(1, 0), learner_alive=True), MotorCommand)


def test_stale_and_duplicate_inputs_are_dropped(gate):
    assert gate.on_situation(situation(1, 0)).kind == "duplicate"
    gate.on_situation(situation(1, 2))
    assert gate.on_situation(situation(1, 1)).kind == "stale_step"
    assert gate.on_situation(situation(3, 0)).kind == "stale_trial"
    assert gate.on_step_report(report(1, 2)).kind == "no_motion"
    assert gate.on_step_report(report(2, 0)).kind == "stale_trial"
    assert gate.on_trial(trial(1)).kind == "duplicate"
    assert gate.on_trial(trial(0)).kind == "stale_trial"
    assert gate.on_trial(trial(0, event="end")).kind == "stale_trial"


def test_new_trial_clears_the_motion_and_the_forwarded_steps(gate):
    gate.on_action(action(1, 0), True)
    gate.on_trial(trial(2))
    assert gate.motion is None
    gate.on_situation(situation(2, 0))
    assert isinstance(gate.on_action(action(2, 0), True), MotorCommand)


def test_drops_name_their_reason(gate):
    drop = gate.on_action(action(1, 5), True)
    assert drop == Drop("wrong_step", "action 5, latest situation 0")
