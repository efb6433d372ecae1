"""LocalRobot: the onboard cores composed without Zenoh behave as the services do."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from services.learner.core import Learner
from services.local_robot import LocalRobot, run_learning_trial
from services.robot import wrap_deg
from services.simulator.world import parse_world


@pytest.fixture(scope="module")
def robot():
    r = LocalRobot("office_corridor", seed=3)
    yield r
    r.close()


def test_a_free_step_toward_the_goal_moves_10_inches_and_costs_a_little(robot):
    _control, truth, situation = robot.start_trial(0, max_steps=10, seed=1)
    assert situation.header.step == 0 and truth.path_m == 0.0
    assert situation.goal_distance_m == pytest.approx(8.83, abs=0.05)
    result = robot.step(0.0)
    assert result.situation.header.step == 1
    assert result.truth.path_m == pytest.approx(0.254, abs=1e-6)
    assert not result.report.collision and not result.emergency_stop and result.truth.hit == []
    assert -0.5 < result.reinforcement.z < 0.0
    assert result.reinforcement.header.step == 0
    assert result.situation.goal_distance_m < situation.goal_distance_m - 0.2


def test_driving_into_a_wall_is_stopped_by_the_emergency_routine(robot):
    robot.start_trial(1, max_steps=40, seed=2)
    stops = 0
    collisions = 0
    for _ in range(10):  # the south wall is 0.8 m away: head straight for it (absolute -90 deg)
        result = robot.step(float(wrap_deg(-90.0 - robot.situation.goal_bearing_deg)))
        stops += result.emergency_stop
        collisions += result.report.collision
    assert stops > 0 and collisions == 0
    assert result.truth.pose.y > 0.225  # never inside the wall


def test_same_seed_same_steps():
    def run():
        r = LocalRobot("office_corridor", seed=5)
        r.start_trial(0, max_steps=5, seed=9)
        out = [r.step(d).situation.x for d in (0.0, 30.0, -30.0)]
        r.close()
        return out

    assert run() == run()


def test_a_learner_copied_before_a_trial_retraces_it_under_a_new_trial_number_and_the_same_seed():
    """What bench/route_reliability.py's reruns rest on: the robot refuses a trial number it has had, and
    a new number with the same seed gives the same noise draws, so a copy of the learner retraces the
    trial it was copied before."""
    robot = LocalRobot("office_corridor", seed=3)
    learner = Learner(rng=np.random.default_rng(3))
    before = copy.deepcopy(learner)

    def positions(number: int, learner: Learner) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        run_learning_trial(robot, learner, 1, 25, seed=3, number=number,
                           on_step=lambda _d, step: out.append((step.truth.pose.x, step.truth.pose.y)))
        return out

    try:
        first = positions(1, learner)
        with pytest.raises(ValueError, match="refused"):
            robot.start_trial(1, max_steps=25, seed=11)
        assert len(first) == 25 and positions(2, before) == first
        assert learner.net.n_modules > 0  # the trial grew the network: the copy had to grow it the same way
    finally:
        robot.close()


def test_a_trial_counts_its_collisions_with_what_a_ranger_sees_apart_from_the_invisible_posts():
    """Issue 23: "no collision with what the sensors can see". An invisible post on the straight line to the
    goal is hit, and counted as a collision but not as a visible one; a wall, a box and a visible post are
    seen by a ranger, the invisible post by none (World.seen_by_a_ranger)."""
    world = parse_world({"name": "post_ahead", "start": {"x": 0.0, "y": 0.0}, "goal": {"x": 3.0, "y": 0.0},
                         "walls": [{"a": [-1.0, -1.5], "b": [4.0, -1.5], "thickness": 0.1}],
                         "boxes": [{"center": [1.5, 1.2], "size": [0.3, 0.3]}],
                         "posts": [{"center": [1.0, 0.0], "radius": 0.035, "sonar_visible": False, "ir_visible": False},
                                   {"center": [2.5, -1.0], "radius": 0.05}]})
    assert [world.seen_by_a_ranger(n) for n in ("walls[0]", "boxes[0]", "posts[1]", "posts[0]")] == [
        True, True, True, False]
    with pytest.raises(KeyError, match="posts\\[7\\]"):
        world.seen_by_a_ranger("posts[7]")
    robot = LocalRobot(world, seed=1)
    try:
        row = run_learning_trial(robot, Learner(rng=np.random.default_rng(1)), 1, 40, seed=1)
    finally:
        robot.close()
    assert row["collisions"] >= 1 and row["visible_collisions"] == 0
