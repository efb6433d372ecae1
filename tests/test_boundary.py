"""The boundary follower (services/learner/boundary.py): never trapped where a way out exists."""

from __future__ import annotations

import numpy as np
import pytest

from services.learner.boundary import BoundaryFollower
from services.learner.config import LearnerConfig, ReflexConfig
from services.learner.core import Learner
from services.local_robot import LocalRobot, run_learning_trial
from services.simulator.config import SimConfig

CFG = ReflexConfig(follow_after_steps=3, follow_progress_m=0.3, follow_open_m=0.9, lookahead_m=0.5)
ALL = np.ones(16, dtype=bool)


def _open(*closed: int, far: float = 5.0, near: float = 0.3) -> np.ndarray:
    """Free ranges: ``far`` everywhere but the ``closed`` directions (goal-relative indices)."""
    free = np.full(16, far)
    free[list(closed)] = near
    return free


def _step(follower: BoundaryFollower, free: np.ndarray, allowed: np.ndarray, travel_deg: float, d: float,
          xy: tuple[float, float], goal_turn_deg: float) -> int | None:
    """One step as the learner takes it (Learner._follow): watch, then the move while the follower leads."""
    if not follower.watch(d, xy):
        return None
    return follower.direction(free, allowed, travel_deg, d, xy, goal_turn_deg)


def _trap(follower: BoundaryFollower, free: np.ndarray, d: float = 3.0, steps: int = 10) -> int | None:
    """No progress, in one place: past the revisit window (boundary.REVISIT_AFTER), the robot is trapped."""
    choice = None
    for _ in range(steps):
        choice = _step(follower, free, ALL, 0.0, d, (0.0, 0.0), 0.0)
    return choice


def test_while_the_robot_gets_nearer_the_goal_the_follower_leaves_the_decision_to_the_others():
    follower = BoundaryFollower(CFG)
    for k in range(10):
        assert _step(follower, _open(0), ALL, 0.0, 5.0 - 0.5 * k, (0.0, 0.0), 0.0) is None
    assert follower.phase == "watching"


def test_a_long_detour_that_never_comes_back_is_not_a_trap():
    follower = BoundaryFollower(CFG)
    for k in range(30):  # no progress for 30 steps, but along a line, 0.25 m a step
        assert _step(follower, _open(), ALL, 0.0, 3.0, (0.25 * k, 0.0), 0.0) is None
    assert follower.phase == "watching"


def test_no_progress_heads_for_the_goal_while_the_way_is_open():
    follower = BoundaryFollower(CFG)
    assert _trap(follower, _open()) == 0 and follower.phase == "approach"


def test_blocked_on_the_way_it_follows_the_wall_on_the_goals_side_and_turns_along_it():
    follower = BoundaryFollower(CFG)
    # a wall across the goal direction: 0 and its neighbours, and the whole left side, are closed
    choice = _trap(follower, _open(0, 1, 2, 3, 4, 5, 6, 7, 15))
    assert follower.phase == "follow" and follower.hand == 1
    assert choice == 14  # the first open direction after the closed ones, sweeping from behind-left


def test_a_door_on_the_followed_side_is_turned_into():
    follower = BoundaryFollower(CFG)
    _trap(follower, _open(0, 1, 2, 3, 4, 5, 6, 7, 15))
    # travelling along direction 12 (90 deg clockwise from the goal), the wall on the left (the goal's side)
    # with a door in it, 1 m deep (not deep enough to leave for the goal): behind-left closed (1, 2, 3),
    # the door open (0, 15), the wall ahead-left closed (13, 14)
    free = _open(1, 2, 3, 13, 14)
    free[[0, 15]] = 1.0
    assert _step(follower, free, ALL, 12 * 22.5 - 360.0, 3.5, (0.0, -1.0), 0.0) == 0
    assert follower.phase == "follow"


def test_it_leaves_the_boundary_when_the_way_to_the_goal_ends_nearer_than_the_hit_point():
    follower = BoundaryFollower(CFG)
    _trap(follower, _open(0, 1, 2, 3, 4, 5, 6, 7, 15), d=3.0)
    assert follower.hit_m == pytest.approx(3.0)
    # farther than the hit point, the way to the goal free for 1.5 m: the approach would stop 0.5 m short,
    # 3.5 - (1.5 - 0.5) = 2.5 m from the goal, a step nearer than the hit point: leave
    free = _open(4, 5, 6)
    free[0] = 1.5
    assert _step(follower, free, ALL, 0.0, 3.5, (1.0, 1.0), 0.0) == 0
    assert follower.phase == "approach"


def test_beating_the_best_distance_ends_the_engagement():
    follower = BoundaryFollower(CFG)
    _trap(follower, _open(0, 1, 2, 3, 4, 5, 6, 7, 15), d=3.0)
    assert follower.active
    assert _step(follower, _open(), ALL, 0.0, 2.5, (0.0, 0.0), 0.0) is None and follower.phase == "watching"


def test_switched_off_it_never_leads():
    follower = BoundaryFollower(ReflexConfig(follow_after_steps=0))
    assert all(_step(follower, _open(0), ALL, 0.0, 3.0, (0.0, 0.0), 0.0) is None for _ in range(50))


@pytest.mark.slow
def test_a_room_whose_only_door_leads_away_from_the_goal_is_left_on_the_first_trial():
    """go_south: the goal is north of the start room, whose door is in its south wall. With a perfect
    localiser, so that only the navigation is judged."""
    def trial(config: LearnerConfig | None, max_steps: int) -> dict:
        robot = LocalRobot("go_south", seed=2, sim=SimConfig(localiser="pose"))
        try:
            return run_learning_trial(robot, Learner(config, rng=np.random.default_rng(2)), 1, max_steps, 2)
        finally:
            robot.close()

    assert trial(None, 400)["reached"]
    paper = trial(LearnerConfig().with_overrides({"reflex.follow_after_steps": 0}), 200)
    assert not paper["reached"] and paper["failure"] == "step_limit"


def test_the_papers_learner_has_every_mechanism_of_ours_off_and_learns():
    paper = LearnerConfig.paper()
    assert (paper.shortcut_rate, paper.escape_steps, paper.reflex.follow_after_steps, paper.reflex.echo_memory_steps,
            paper.reflex.network_guard_m, paper.reflex.bump_memory_steps) == (0.0, 0, 0, 0, 0.0, 0)
    assert not (paper.grow_from_neighbours or paper.neighbours_beyond_fields or paper.reflex.remember_bumps
                or paper.reflex.map_guard or paper.reflex.map_across_trials)
    assert (paper.self_transition, paper.backward_eta, paper.d_init, paper.epsilon) == ("learn", None, 0.5, 0.1)
    robot = LocalRobot("office_corridor", seed=1)
    try:
        learner = Learner(paper, rng=np.random.default_rng(1))
        row = run_learning_trial(robot, learner, 1, 400, 1)
    finally:
        robot.close()
    assert row["steps"] > 0 and learner.counts()["modules"] > 0
