"""The rejoin mechanism's pieces (docs/faults.md): a service that came back joins the trial in progress.

The runner repeats the trial's start with ``header.step`` = the step to join at; the services
already in the trial resend their last message of it; the learner's join opens at the first
Situation at or after that step; a replayed reset never puts the body back mid-trial.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
import zenoh

from runtime.bus import Bus
from runtime.session import isolated_config
from schemas import (
    Action,
    Header,
    Point2D,
    Pose2D,
    Reinforcement,
    SafetyState,
    Situation,
    StepReport,
    TrialControl,
)
from schemas import topics as T
from services.learner.node import build
from services.node import Node
from services.options import ServiceOptions
from services.sensing.core import code_ir, code_sonar, goal_units
from services.simulator.core import reset_rejection
from services.step_node import StepJoin
from teseo.experiment.book import TrialBook, TrialSpec
from tests.helpers import status, wait_until


def _h(trial: int, step: int, stamp: int = 0) -> Header:
    return Header(robot="r1", trial=trial, step=step, stamp_ns=stamp)


def _situation(trial: int, step: int) -> Situation:
    ranges = [6.5] * 16
    x = [float(v) for v in [*code_ir(np.minimum(ranges, 0.6)), *code_sonar(ranges), *goal_units(5.0)]]
    return Situation(header=_h(trial, step), x=x, goal_distance_m=5.0, goal_bearing_deg=0.0,
                     odom=Pose2D(x=0.0, y=0.0, theta_deg=0.0))


def _z(trial: int, step: int) -> Reinforcement:
    return Reinforcement(header=_h(trial, step), z=-0.2, components={"step": -0.2}, goal_reached=False,
                         collision=False, goal_distance_m=4.0)


def _start(trial: int, step: int = 0) -> TrialControl:
    return TrialControl(header=_h(trial, step), event="start", goal=Point2D(x=5.0, y=0.0), goal_tolerance_m=0.3,
                        max_steps=50)


def test_a_rejoined_join_opens_at_the_first_situation_at_or_after_its_step_without_a_reinforcement():
    join = StepJoin()
    join.start(1, 50, first_step=5)
    assert join.offer(_z(1, 4)) == "stale_step"  # closes a step this learner did not decide
    assert join.offer(_situation(1, 3)) == "stale_step"
    assert join.ready() is None
    assert join.offer(_situation(1, 6)) is None  # the motion of step 5 had run already
    assert join.ready() == (_situation(1, 6), None)
    join.advance()
    assert join.offer(_situation(1, 7)) is None and join.ready() is None  # now it waits for z(6) as usual
    assert join.offer(_z(1, 6)) is None and join.ready() == (_situation(1, 7), _z(1, 6))


def test_a_normal_start_still_waits_for_step_zero_exactly():
    join = StepJoin()
    join.start(1, 50)
    assert join.offer(_situation(1, 2)) == "out_of_sequence"
    assert join.offer(_situation(1, 0)) is None and join.ready() == (_situation(1, 0), None)


@pytest.mark.parametrize(("active", "expected_step", "trial", "refused"), [
    (None, 0, 1, False),  # the first reset
    (1, 7, 2, False),  # the next trial
    (2, 0, 2, False),  # a repeat before the first motion: same seed, same scan
    (2, 3, 2, True),  # a replay once the robot has moved
    (3, 0, 2, True),  # an older trial
])
def test_a_reset_is_refused_for_an_older_trial_or_once_the_trial_has_moved(active, expected_step, trial, refused):
    assert (reset_rejection(active, expected_step, trial) is not None) is refused


def _spec() -> TrialSpec:
    return TrialSpec(trial=2, goal=(5.0, 0.0), goal_tolerance_m=0.3, max_steps=50)


def _report(step: int) -> StepReport:
    return StepReport(header=_h(2, step), travelled_m=0.254, commanded_m=0.254, clearance_m=1.0, collision=False,
                      stopped=False, retracted_m=0.0, substeps=8, odom=Pose2D(x=0.0, y=0.0, theta_deg=0.0))


def test_the_runner_joins_a_returning_learner_at_the_first_step_not_yet_decided():
    book = TrialBook(_spec())
    assert book.resume_step() == 0
    for n in range(3):
        book.offer(_report(n))
    assert book.resume_step() == 3  # the body waits for the command of step 3
    book.offer(Action(header=_h(2, 3), direction_deg=0.0, source="reflex"))
    assert book.resume_step() == 4  # step 3 is moving: join at the situation after it


def test_a_copy_of_a_safety_state_is_not_counted_twice_but_a_new_change_is():
    book = TrialBook(_spec())
    lost = SafetyState(header=_h(2, 1, stamp=10), state="learner_lost")
    assert book.offer(lost) and not book.offer(lost)  # a copy
    assert book.offer(lost.model_copy(update={"header": _h(2, 1, stamp=11)}))
    assert not book.offer(lost.model_copy(update={"header": _h(2, 0, stamp=9)}))  # an older one, late
    assert book.summary("goal", 0.0)["safety_states"] == {"learner_lost": 2}


class _Recorder:
    robot = "r1"

    def __init__(self):
        self.sent: list[tuple[str, int]] = []

    def put(self, topic, msg) -> None:
        self.sent.append((topic.name, msg.header.step))


def test_resend_repeats_the_last_message_of_each_topic_of_the_trial_in_their_original_order():
    bus = _Recorder()
    node = Node(bus)
    for topic, step in ((T.SCAN, 0), (T.STEP, 4), (T.SCAN, 5)):  # any model with a header will do here
        node.publish(topic, _report(step))
    bus.sent.clear()
    assert node.resend(2) == 2 and bus.sent == [("body/step", 4), ("body/scan", 5)]
    assert node.resend(3) == 0  # nothing of another trial


def test_the_learner_rejoins_a_trial_in_progress_and_resends_its_last_action_when_the_start_comes_again():
    with zenoh.open(isolated_config()) as session:
        node = build(Bus(session, "r1", "learner"), ServiceOptions(seed=1)).start()
        tester = Bus(session, "r1", "tester")
        actions: list[Action] = []
        tester.subscribe(T.ACTION, actions.append)
        try:
            tester.put(T.TRIAL, _start(3, step=5))  # a learner that came back, at step 5 of trial 3
            assert wait_until(lambda: status(tester, "learner").header.trial == 3)
            tester.put(T.REINFORCEMENT, _z(3, 4))
            tester.put(T.SITUATION, _situation(3, 5))
            assert wait_until(lambda: len(actions) == 1) and actions[0].header.step == 5
            tester.put(T.TRIAL, _start(3, step=6))  # repeated for someone else who came back
            assert wait_until(lambda: len(actions) == 2)
            assert actions[1] == actions[0]  # the very same message: the gate drops it as a duplicate
            time.sleep(0.05)
            assert status(tester, "learner").rejected == {"reinforcement:stale_step": 1, "trial:duplicate": 1}
        finally:
            tester.close()
            node.close()
