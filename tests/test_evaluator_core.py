"""Evaluator: the cost formula's properties (a)-(d) as property tests, and the report/situation join."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from schemas import Header, Point2D, Pose2D, Reinforcement, Situation, StepReport, TrialControl
from services.evaluator.core import (
    Drop,
    EvaluatorConfig,
    EvaluatorCore,
    arrival_radius_m,
    cost_terms,
    reinforcement,
)

CFG = EvaluatorConfig()
clearances = st.floats(0.0, 6.5)
lengths = st.floats(0.0, 1.0)


def report(clearance=1.0, *, collision=False, stopped=False, travelled=0.254, retracted=0.0, t=1, n=0):
    return StepReport(header=Header(robot="r1", trial=t, step=n), travelled_m=travelled, commanded_m=0.254,
                      clearance_m=clearance, collision=collision, stopped=stopped, retracted_m=retracted,
                      substeps=5, odom=Pose2D(x=0.0, y=0.0, theta_deg=0.0))


def z(*args, **kwargs) -> float:
    return reinforcement(report(*args, **kwargs))[0]


@given(clearances, lengths, lengths, st.booleans(), st.booleans())
def test_z_is_always_within_bounds_and_is_the_sum_of_its_components(c, travelled, retracted, stopped, collision):
    value, components = reinforcement(report(c, collision=collision, stopped=stopped, travelled=travelled,
                                             retracted=retracted))
    assert -3.0 <= value <= 0.0
    assert all(-3.0 <= v <= 0.0 for v in components.values())
    assert value == pytest.approx(max(-3.0, sum(components.values())))
    Reinforcement(header=Header(robot="r1", trial=1, step=0), z=value, components=components,  # schema accepts
                  goal_reached=False, collision=collision, goal_distance_m=1.0)


@given(clearances, lengths, lengths, st.booleans())
def test_a_collision_costs_minus_three_and_nothing_else_does(c, travelled, retracted, stopped):
    assert z(c, collision=True, stopped=stopped, travelled=travelled, retracted=retracted) == -3.0
    assert z(c, collision=False, stopped=stopped, travelled=travelled, retracted=retracted) > -3.0


@given(clearances, lengths, lengths, st.booleans())
def test_every_step_costs_at_least_the_minimum(c, travelled, retracted, stopped):
    assert z(c, stopped=stopped, travelled=travelled, retracted=retracted) <= -CFG.step_cost


@given(st.lists(st.tuples(clearances, st.booleans()), min_size=1, max_size=60), st.integers(1, 60))
def test_a_trajectory_with_fewer_of_the_same_steps_costs_less(steps, cut):
    costs = [z(c, stopped=s, travelled=0.1 if s else 0.254, retracted=0.1 if s else 0.0) for c, s in steps]
    shorter = costs[:max(0, len(costs) - cut)]
    assert sum(shorter) > sum(costs)
    assert sum(costs) <= -CFG.step_cost * len(costs)


@given(clearances, clearances, st.booleans())
def test_cost_grows_as_clearance_falls(c1, c2, stopped):
    lo, hi = sorted((c1, c2))
    assert z(lo, stopped=stopped) <= z(hi, stopped=stopped)
    if hi - lo > 1e-3:
        assert z(lo, stopped=stopped) < z(hi, stopped=stopped)  # strictly: the far term never flattens


@given(st.floats(0.0, 0.3), st.floats(0.01, 0.1))
def test_cost_rises_steeply_below_half_a_metre(c, dc):
    near_slope = (z(c + dc) - z(c)) / dc
    far_slope = max((z(c2 + 0.05) - z(c2)) / 0.05 for c2 in (0.5, 0.75, 1.0, 2.0, 4.0))
    assert near_slope > 10 * far_slope
    assert (z(0.5) - z(0.0)) / 0.5 > 20 * (z(1.5) - z(0.5)) / 1.0


@given(clearances, lengths, lengths, st.booleans())
def test_a_stopped_or_retracted_step_costs_more_than_a_free_one(c, travelled, retracted, flag):
    free = z(c)
    assert z(c, stopped=True, travelled=travelled, retracted=retracted) < free
    if retracted > 0:
        assert z(c, stopped=flag, travelled=travelled, retracted=retracted) < free


def test_hand_computed_values_and_components():
    value, comp = reinforcement(report(1.0))
    assert comp == pytest.approx({"step": -0.1, "length": -0.05, "clearance": -0.1 * math.exp(-1.0), "stop": 0.0})
    assert value == pytest.approx(-0.15 - 0.1 * math.exp(-1.0))
    near = 1.5 * (1 - 0.2 / 0.5) ** 2 + 0.1 * math.exp(-0.2)
    value, comp = reinforcement(report(0.2, stopped=True, travelled=0.1, retracted=0.1))
    assert comp["clearance"] == pytest.approx(-near) and comp["stop"] == -0.5
    assert comp["length"] == pytest.approx(-0.05 * 0.2 / 0.254)
    assert reinforcement(report(0.0, collision=True)) == (-3.0, {"collision": -3.0})


def test_typical_free_steps_cost_a_little():
    assert -0.3 <= z(0.6) <= -0.1 and -0.3 <= z(3.0) <= -0.1
    assert cost_terms(report(6.5))["clearance"] < 0.01


def test_config_keeps_a_collision_the_worst_outcome():
    with pytest.raises(ValueError):
        EvaluatorConfig(near_cost=2.5)
    with pytest.raises(ValueError):
        EvaluatorConfig(step_cost=0.0)
    assert EvaluatorConfig.from_extra({"evaluator.stop_cost": "0.8"}).stop_cost == 0.8


# -- the join -------------------------------------------------------------------------

def trial(t=1, event="start", tol=0.3):
    return TrialControl(header=Header(robot="r1", trial=t, step=0), event=event, goal=Point2D(x=2.0, y=0.0),
                        goal_tolerance_m=tol, max_steps=50)


def situation(n, dist=1.0, t=1):
    return Situation(header=Header(robot="r1", trial=t, step=n), x=[0.5] * 40, goal_distance_m=dist,
                     goal_bearing_deg=0.0, odom=Pose2D(x=0.0, y=0.0, theta_deg=0.0))


@pytest.fixture
def core():
    c = EvaluatorCore()
    assert c.on_trial(trial()) is None
    assert c.on_situation(situation(0)) == []
    return c


def test_report_then_situation_gives_the_reinforcement_of_the_step(core):
    assert core.on_step_report(report(1.0, n=0)) == []
    [r] = core.on_situation(situation(1, dist=0.8))
    assert (r.header.trial, r.header.step) == (1, 0)
    assert r.z == pytest.approx(z(1.0)) and not r.goal_reached and r.goal_distance_m == 0.8 and not r.collision


def test_the_reinforcement_passes_on_where_the_bumpers_felt_the_collision(core):
    core.on_step_report(report(0.1, n=0, collision=True).model_copy(update={"contact_deg": 54.0}))
    [r] = core.on_situation(situation(1))
    assert r.collision and r.contact_deg == 54.0


def test_situation_then_report_gives_the_same(core):
    assert core.on_situation(situation(1, dist=0.25)) == []
    [r] = core.on_step_report(report(0.3, n=0, collision=True))
    assert r.header.step == 0 and r.z == -3.0 and r.collision and not r.goal_reached  # 0.25 > 0.15


def test_goal_reached_uses_the_trials_tolerance():
    c = EvaluatorCore(EvaluatorConfig(arrival_fraction=1.0))  # the paper's criterion
    c.on_trial(trial(tol=0.5))
    c.on_step_report(report(n=0))
    assert c.on_situation(situation(1, dist=0.5))[0].goal_reached


def test_the_robot_declares_arrival_within_half_the_tolerance_but_never_under_half_a_step():
    assert arrival_radius_m(0.3) == pytest.approx(0.15)
    assert arrival_radius_m(0.2) == pytest.approx(0.127)  # half of the 0.254 m step
    assert arrival_radius_m(0.1) == pytest.approx(0.1)  # never beyond the tolerance itself
    c = EvaluatorCore()
    c.on_trial(trial(tol=0.3))
    c.on_step_report(report(n=0))
    assert not c.on_situation(situation(1, dist=0.2))[0].goal_reached
    c.on_step_report(report(n=1))
    assert c.on_situation(situation(2, dist=0.14))[0].goal_reached


def test_duplicates_and_stale_inputs_are_dropped(core):
    core.on_step_report(report(n=0))
    assert core.on_step_report(report(n=0))[0].kind == "duplicate"  # pending
    core.on_situation(situation(1))
    assert core.on_step_report(report(n=0))[0].kind == "duplicate"  # evaluated
    assert core.on_situation(situation(1))[0].kind == "duplicate"
    core.on_step_report(report(n=2))
    core.on_situation(situation(3))
    assert core.on_step_report(report(n=1))[0].kind == "stale_step"
    assert core.on_situation(situation(2))[0].kind == "stale_step"
    assert core.on_step_report(report(n=5, t=0))[0].kind == "stale_trial"
    assert core.on_step_report(report(n=5, t=2))[0].kind == "no_trial"
    assert core.on_trial(trial(1)).kind == "duplicate"
    assert core.on_trial(trial(1, event="end")) is None
    assert core.on_situation(situation(9)) == [Drop("trial_ended", "situation of trial 1 after its end")]


def test_nothing_before_a_trial_starts():
    assert EvaluatorCore().on_step_report(report(n=0))[0].kind == "no_trial"


def test_a_new_trial_forgets_pending_steps(core):
    core.on_step_report(report(n=0))
    core.on_trial(trial(2))
    assert core.on_situation(situation(1, t=2)) == []
    [r] = core.on_step_report(report(n=0, t=2))
    assert r.header.trial == 2
