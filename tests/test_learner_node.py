"""The learner service alone over a real Zenoh router, fed a scripted run of situations and reinforcements."""

from __future__ import annotations

import time

import numpy as np
import pytest
import zenoh

from runtime.bus import Bus
from runtime.session import load_config
from schemas import Empty, Header, Point2D, Pose2D, Reinforcement, Situation, TrialControl
from schemas import topics as T
from services.learner import checkpoint
from services.learner.node import LearnerNode, build
from services.options import ServiceOptions
from services.sensing.core import code_ir, code_sonar, goal_units
from tests.helpers import status, wait_until


def _h(trial, step):
    return Header(robot="r1", trial=trial, step=step)


def _situation(trial, step, distance=5.0):
    ranges = [6.5] * 16
    x = [float(v) for v in [*code_ir(np.minimum(ranges, 0.6)), *code_sonar(ranges), *goal_units(distance)]]
    return Situation(header=_h(trial, step), x=x, goal_distance_m=distance, goal_bearing_deg=30.0,
                     odom=Pose2D(x=0.0, y=0.0, theta_deg=30.0))


def _z(trial, step, z=-0.2, goal=False):
    return Reinforcement(header=_h(trial, step), z=z, components={"step": z}, goal_reached=goal,
                         collision=False, goal_distance_m=0.1 if goal else 4.0)


def _start(trial, max_steps=50, mode="learn"):
    return TrialControl(header=_h(trial, 0), event="start", goal=Point2D(x=5.0, y=0.0), goal_tolerance_m=0.3,
                        max_steps=max_steps, mode=mode)


def _end(trial):
    return TrialControl(header=_h(trial, 0), event="end", goal=Point2D(x=5.0, y=0.0), goal_tolerance_m=0.3,
                        max_steps=50, reason="goal")


@pytest.fixture
def learner(router_endpoint, client_session, tmp_path):
    with zenoh.open(load_config("local", connect=[router_endpoint])) as session:
        node = build(Bus(session, "r1", "learner"), ServiceOptions(seed=1, checkpoint_dir=str(tmp_path)))
        assert isinstance(node, LearnerNode)
        tester = Bus(client_session, "r1", "tester")
        actions, events = [], []
        tester.subscribe(T.ACTION, actions.append)
        tester.subscribe(T.LEARNER_EVENT, events.append)
        seen = set()
        tester.watch_alive(lambda service, alive: seen.add(service) if alive else seen.discard(service))
        node.start()
        assert wait_until(lambda: "learner" in seen)
        time.sleep(0.1)  # let the tester's subscriptions reach the router
        yield node, tester, actions, events, tmp_path
        tester.close()
        node.close()


def test_a_scripted_trial_acts_learns_and_checkpoints(learner):
    node, tester, actions, events, ckpt = learner
    tester.put(T.TRIAL, _start(1))
    assert wait_until(lambda: status(tester, "learner").header.trial == 1)
    tester.put(T.SITUATION, _situation(1, 0))
    assert wait_until(lambda: len(actions) == 1)
    first = actions[0]
    assert (first.header.trial, first.header.step, first.source) == (1, 0, "reflex")
    assert first.direction_deg == pytest.approx(0.0)  # everything free: the reflex heads for the goal
    assert wait_until(lambda: len(events) == 1)  # published just after the action: it may arrive later
    assert events[0].unexperienced and events[0].modules == 1

    # step 1 waits for both its situation and the reinforcement of step 0, in either order
    tester.put(T.SITUATION, _situation(1, 1, 4.95))  # a little nearer: still module 0's field
    time.sleep(0.2)
    assert len(actions) == 1
    tester.put(T.REINFORCEMENT, _z(1, 0))
    assert wait_until(lambda: len(actions) == 2)
    assert actions[1].source == "network" and actions[1].module == 0  # the same open situation again
    tester.put(T.REINFORCEMENT, _z(1, 1, goal=True))
    tester.put(T.SITUATION, _situation(1, 2, 0.1))
    assert wait_until(lambda: len(events) == 3)
    assert events[2].goal_update and events[2].source == "none"
    assert len(actions) == 2  # no action once the goal is reached

    tester.put(T.TRIAL, _end(1))
    assert wait_until(lambda: (ckpt / checkpoint.LATEST).exists())
    saved = checkpoint.load(ckpt)
    assert len(saved["network"]["w"]) == node.core.net.n_exemplars
    snap = tester.query(T.SNAPSHOT, Empty(header=_h(0, 0)))[0]
    assert len(snap.modules) == node.core.net.n_modules and snap.modules[0].pa_deg == 0.0


def test_stale_duplicate_and_garbage_input_is_refused_and_counted(learner):
    node, tester, actions, events, _ = learner
    tester.put(T.SITUATION, _situation(1, 0))  # no trial yet
    tester.put(T.TRIAL, _start(2, max_steps=1))
    assert wait_until(lambda: status(tester, "learner").header.trial == 2)
    tester.put_raw(T.SITUATION.name, b"\x92\x01\x02")  # msgpack, but not a map
    tester.put(T.SITUATION, _situation(1, 0))  # another trial
    tester.put(T.SITUATION, _situation(2, 3))  # out of sequence
    tester.put(T.SITUATION, _situation(2, 0))
    tester.put(T.SITUATION, _situation(2, 0))  # duplicate
    assert wait_until(lambda: len(actions) == 1)
    tester.put(T.REINFORCEMENT, _z(2, 0))
    tester.put(T.SITUATION, _situation(2, 1))  # max_steps reached: learn, but no action
    assert wait_until(lambda: len(events) == 2)
    rejected = status(tester, "learner").rejected
    assert rejected == {"situation:no_trial": 1, "situation:not_a_map": 1, "situation:stale_trial": 1,
                        "situation:out_of_sequence": 1, "situation:duplicate": 1}
    assert len(actions) == 1 and node.bus.errors == []


def test_resume_continues_from_the_last_checkpoint(tmp_path):
    from services.learner.core import Learner

    core = Learner()
    core.net.new_module(3, -4.0)
    core.net.add_exemplar(np.full(40, 0.5), 0)
    checkpoint.save(tmp_path, core.state())

    class _NullBus:
        robot = "r1"

    node = LearnerNode(_NullBus(), ServiceOptions(checkpoint_dir=str(tmp_path), resume=True))
    assert node.core.net.n_modules == 1 and node.core.net.b[0] == -4.0


def test_the_learner_service_takes_its_settings_from_the_extra_options():
    class _NullBus:
        robot = "r1"

    node = LearnerNode(_NullBus(), ServiceOptions(extra={"learner.borrow_margin": "1.5", "sensing.goal_scale_m": "5"}))
    assert node.core.config.borrow_margin == 1.5
