"""The trial map (services/learner/trial_map.py): what goes in, what comes back out, and the way it finds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.learner.checkpoint import dumps, loads
from services.learner.config import LearnerConfig
from services.learner.core import Feedback, Learner, Observation
from services.learner.trial_map import TrialMap, Weighing, descend, guard, landing_costs
from services.robot import NOMAD
from services.sensing.core import code_ir, code_sonar

NONE = 9.0  # a range beyond what either ranger counts as an echo
BEARINGS = np.arange(16) * 22.5


def _wall(trial_map: TrialMap, x: float, ys, sensor: str = "ir") -> None:
    """Echoes of a wall at x = ``x`` (cells at each of ``ys``), written as the rangers would leave them."""
    for y in ys:
        cell = trial_map.cell(x, y)
        getattr(trial_map, sensor)[cell] = 1
    trial_map._changed = True


def test_an_empty_map_gives_the_straight_way_and_the_step_toward_the_goal():
    m = TrialMap()
    cost = m.cost_to_go((3.0, 0.0), np.array([[0.0, 0.0], [1.0, 0.0]]), (0.0, 0.0))
    assert cost == pytest.approx([3.0, 2.0], abs=0.15)
    assert descend(m, (0.0, 0.0), 0.0, 3.0, np.ones(16, dtype=bool)) == 0


def test_a_wall_seen_by_the_infrared_is_gone_round_through_its_gap():
    m = TrialMap()
    _wall(m, 1.5, np.arange(-3.0, 1.5, 0.1))  # a wall across the way, open above y = 1.5
    [around] = m.cost_to_go((3.0, 0.0), np.array([[0.0, 0.0]]), (0.0, 0.0))
    assert around > 3.0 + 0.5  # the way bends round the wall's end
    step = descend(m, (0.0, 0.0), 0.0, 3.0, np.ones(16, dtype=bool))
    assert step in (1, 2, 3)  # turned toward the gap (counter-clockwise of the goal)


def test_a_sonar_echo_alone_costs_but_never_blocks():
    m = TrialMap()
    _wall(m, 1.5, np.arange(-3.0, 3.0, 0.1), sensor="sonar")  # a phantom wall, as a jamb seen obliquely makes
    [through] = m.cost_to_go((3.0, 0.0), np.array([[0.0, 0.0]]), (0.0, 0.0))
    assert math.isfinite(through) and through > 3.0 + m.sonar_weight * 0.2


def test_rays_take_back_a_stray_echo_but_not_a_bump_and_the_body_takes_back_both():
    m = TrialMap()
    ahead = np.full(16, NONE)
    ahead[0] = 0.3  # an infrared echo 0.3 m ahead of the body, along bearing 0
    m.see((0.0, 0.0), BEARINGS, ahead, np.full(16, NONE))
    echo = m.cell(m.radius_m + 0.3, 0.0)
    assert m.ir[echo] == 1
    m.see((0.0, 0.0), BEARINGS, np.full(16, NONE), np.full(16, NONE))  # seen through next time
    assert m.ir[echo] == 0 and m.obstacles() == []
    m.bump((0.0, 0.0), 0.0)  # something the rangers cannot see at the front of the body
    post = m.obstacles()
    assert len(post) == 1
    m.see((0.0, 0.0), BEARINGS, np.full(16, NONE), np.full(16, NONE))
    assert m.obstacles() == post  # the rays pass through a door post: a bump stays
    m.see((m.radius_m, 0.0), BEARINGS, np.full(16, NONE), np.full(16, NONE))  # the body stands there now
    assert m.obstacles() == []


def test_no_safe_step_that_leads_anywhere_gives_none():
    m = TrialMap()
    assert descend(m, (0.0, 0.0), 0.0, 3.0, np.zeros(16, dtype=bool)) is None


def test_a_map_that_walls_the_robot_in_is_forgotten_and_the_way_found_again():
    """Dead reckoning drifts between walls seen early and late in a trial; a map that closes every way
    from where the robot stands is wrong (the robot got there), so it starts afresh."""
    m = TrialMap()
    for x in np.arange(-1.0, 1.05, 0.1):  # a box of infrared echoes round the robot
        for y in (-1.0, 1.0):
            m.ir[m.cell(x, y)] = m.ir[m.cell(y, x)] = 1
    m._changed = True
    [walled] = m.cost_to_go((3.0, 0.0), np.array([[0.0, 0.0]]), (0.0, 0.0))
    assert walled == math.inf
    assert descend(m, (0.0, 0.0), 0.0, 3.0, np.ones(16, dtype=bool)) == 0  # straight for the goal again
    assert m.obstacles() == []


def test_a_new_trial_weakens_every_echo_to_one_hit_but_keeps_the_bumps():
    m = TrialMap()
    echo = m.cell(0.7, 0.0)  # within the infrared's reach along bearing 0
    m.ir[echo] = 7  # seen from many steps
    m.ir[m.cell(0.0, 2.0)] = 2
    m.bump((0.0, 0.0), 90.0)
    m.weaken()
    assert set(m.ir.values()) == {1} and len(m.bumps) == 1
    m.see((0.0, 0.0), BEARINGS, np.full(16, NONE), np.full(16, NONE))  # one ray through takes it back
    assert m.ir[echo] == 0


def test_an_unseen_cell_costs_more_on_a_way_that_weighs_it():
    m = TrialMap()
    m.see((0.0, 0.0), np.array([0.0]), np.array([NONE]), np.array([NONE]))  # one ray east, no echo: seen free
    here = np.array([[0.0, 0.0]])
    plain, tempered = Weighing(0.0, 0.15), Weighing(0.0, 0.15, unseen_weight=1.0)
    east, north = (2.0, 0.0), (0.0, 2.0)
    assert m.cost_to_go(east, here, (0.0, 0.0), plain) == pytest.approx(m.cost_to_go(north, here, (0.0, 0.0), plain))
    assert m.cost_to_go(east, here, (0.0, 0.0), tempered)[0] == pytest.approx(2.0, abs=0.1)  # along the ray
    assert m.cost_to_go(north, here, (0.0, 0.0), tempered)[0] == pytest.approx(4.0, abs=0.1)  # never seen: 2x


def test_the_follower_squeezes_through_a_gap_that_the_maps_margin_closes():
    """Two walls whose echo cells are 0.7 m apart (centre to centre): the body (0.45 m) fits, not with the
    map's 0.12 m on each side. The follower's way keeps only map_follow_margin_m (0.06 m) and goes through;
    the guard's keeps the whole margin and goes round (ReflexConfig.map_follow_margin_m)."""
    m = TrialMap()
    for k in [*range(-80, -3), *range(3, 80)]:  # cell centres y <= -0.35 and y >= 0.35, at x = 1.55
        m.ir[(15, k)] = 1
    m._changed = True
    here, goal = np.array([[0.0, 0.0]]), (3.0, 0.0)
    around = 2 * math.hypot(1.5, 8.0)  # round a wall's end, 8 m off
    assert m.weighing.margin_m == pytest.approx(0.06)
    [squeezed] = m.cost_to_go(goal, here, (0.0, 0.0))  # the follower's weighing
    [kept_off] = m.cost_to_go(goal, here, (0.0, 0.0), Weighing(4.0, 0.15))  # the map's margin
    assert 3.0 < squeezed < around - 5.0  # through the gap, dearer than its length (the soft band)
    assert kept_off > around
    unsqueezed = LearnerConfig().with_overrides({"reflex.map_follow_margin_m": 0.12}).reflex
    assert TrialMap.from_config(unsqueezed, ir_seen_m=m.ir_seen_m).weighing.margin_m == pytest.approx(0.12)


def test_the_map_guard_lets_a_step_along_the_way_pass_and_turns_one_into_a_known_dead_end():
    m = TrialMap()
    _wall(m, 1.5, np.arange(-3.0, 1.5, 0.1))  # a wall across the straight line, open above y = 1.5
    safe = np.ones(16, dtype=bool)
    band = {"slack_m": 0.13, "weighing": Weighing(soft_weight=4.0, soft_margin_m=0.15)}
    way = int(np.argmin(landing_costs(m, (0.0, 0.0), 0.0, 3.0, np.arange(16) * 22.5, weighing=band["weighing"])))
    assert 0 < way <= 4  # round the wall's open end, on the left
    assert guard(m, (0.0, 0.0), 0.0, 3.0, way * 22.5 + 10.0, safe, **band) is None  # near the way: passes
    assert guard(m, (0.0, 0.0), 0.0, 3.0, -67.5, safe, **band) == way  # down the wall, away from its end
    assert guard(TrialMap(), (0.0, 0.0), 0.0, 3.0, 45.0, safe, **band) is None  # an empty map: 45 deg passes
    assert guard(m, (0.0, 0.0), 0.0, 3.0, 180.0, np.zeros(16, dtype=bool), **band) is None  # nothing safe


def _door_with_a_bump(m: TrialMap) -> None:
    """A wall across the way at x = 1.5 with a 0.9 m door (y -0.45..0.45), and a bump in the door's middle,
    where a collision with a post puts one when the step's heading was not the contact's bearing."""
    _wall(m, 1.5, [y for y in np.arange(-4.0, 4.0, 0.1) if abs(y) > 0.45])
    m.bump((1.5 - m.radius_m - m.cell_m / 2.0, 0.0), 0.0)


def test_a_bump_closes_a_door_but_not_the_way_the_robot_has_trodden_through_it():
    goal, here = (3.0, 0.0), np.array([[0.0, 0.0]])
    untrodden = TrialMap(trodden_way=True)
    _door_with_a_bump(untrodden)
    [round_the_wall] = untrodden.cost_to_go(goal, here, (0.0, 0.0))
    assert round_the_wall == math.inf or round_the_wall > 3.0 + 4.0  # the door is shut to the planner
    trodden = TrialMap(trodden_way=True)
    for x in np.arange(0.0, 3.01, NOMAD.step_m):  # an earlier trial drove straight through the door
        trodden.see((float(x), 0.0), BEARINGS, np.full(16, NONE), np.full(16, NONE))
    trodden.weaken()  # a new trial
    _door_with_a_bump(trodden)
    [through] = trodden.cost_to_go(goal, here, (0.0, 0.0))
    assert 3.0 <= through < round_the_wall - 2.0  # down the trodden line, through the door
    off = TrialMap(trodden_way=False)
    for x in np.arange(0.0, 3.01, NOMAD.step_m):
        off.see((float(x), 0.0), BEARINGS, np.full(16, NONE), np.full(16, NONE))
    _door_with_a_bump(off)
    assert not off.trodden and off.cost_to_go(goal, here, (0.0, 0.0))[0] == pytest.approx(round_the_wall)


def test_an_echo_on_the_trodden_way_still_blocks_it():
    m = TrialMap(trodden_way=True)
    for x in np.arange(0.0, 3.01, NOMAD.step_m):
        m.see((float(x), 0.0), BEARINGS, np.full(16, NONE), np.full(16, NONE))
    assert m.cell(1.5, 0.0) in m.trodden and m.cell(1.6, 0.0) in m.trodden  # the segments between steps too
    _wall(m, 1.5, np.arange(-4.0, 4.0, 0.1))  # a wall where the last trial's dead reckoning drove
    [way] = m.cost_to_go((3.0, 0.0), np.array([[0.0, 0.0]]), (0.0, 0.0))
    assert way > 2 * math.hypot(1.5, 4.0)  # round the wall's ends, not along the trodden line through it


def test_a_position_fix_that_jumps_treads_no_line_between():
    m = TrialMap(trodden_way=True)
    m.see((0.0, 0.0), BEARINGS, np.full(16, NONE), np.full(16, NONE))
    m.see((2.0, 0.0), BEARINGS, np.full(16, NONE), np.full(16, NONE))  # 8 steps away at once: a fix
    assert m.cell(0.0, 0.0) in m.trodden and m.cell(2.0, 0.0) in m.trodden
    assert m.cell(1.0, 0.0) not in m.trodden


def test_the_map_round_trips_through_a_checkpoint():
    m = TrialMap(trodden_way=True)
    m.see((0.0, 0.0), BEARINGS, np.full(16, NONE), np.full(16, NONE))  # cells seen free
    m.see((0.25, 0.0), BEARINGS, np.full(16, NONE), np.full(16, NONE))  # and trodden
    _wall(m, 1.5, [0.0, 0.1])
    m.sonar[m.cell(2.0, 2.0)] = 3
    m.bump((0.0, 0.0), 0.0)
    again = TrialMap()
    again.load_state(loads(dumps(m.state())))
    assert m.seen_free and m.trodden
    assert (again.ir, again.sonar, again.bumps, again.seen_free, again.trodden) == (
        m.ir, m.sonar, m.bumps, m.seen_free, m.trodden)
    older = m.state()
    del older["trodden"]  # a checkpoint written before the trodden way
    again.load_state(older)
    assert again.trodden == set()


def _wall_ahead_obs(distance_m: float) -> Observation:
    """A wall 0.3 m ahead of the body, the goal straight behind it."""
    ranges = np.full(16, 5.0)
    ranges[0] = 0.3
    g = np.zeros(8)
    g[3] = 1.0
    return Observation(np.concatenate([code_ir(np.minimum(ranges, 0.6)), code_sonar(ranges), g]), distance_m, 0.0)


@pytest.mark.parametrize("across", [True, False])
def test_the_learner_keeps_its_map_from_trial_to_trial_and_in_its_checkpoint(across):
    cfg = LearnerConfig().with_overrides({"reflex.map_across_trials": across})
    learner = Learner(cfg)
    learner.observe(_wall_ahead_obs(3.0))
    learner.observe(_wall_ahead_obs(3.0), Feedback(z=-1.0))
    learner.end_trial()
    learner.start_trial()
    held = learner.trial_map
    assert held is not None and (len(held.obstacles()) > 0) == across
    state = loads(dumps(learner.state()))
    assert ("map" in state) == across
    again = Learner(cfg)
    again.load_state(state)
    assert again.trial_map is not None and again.trial_map.obstacles() == held.obstacles()


@pytest.mark.parametrize("at_contact", [True, False])
def test_a_bump_goes_on_the_map_where_the_bumpers_felt_it(at_contact):
    cfg = LearnerConfig().with_overrides({"reflex.map_bump_at_contact": at_contact})
    learner = Learner(cfg)
    learner.observe(_wall_ahead_obs(3.0))
    learner.observe(_wall_ahead_obs(3.0), Feedback(z=-3.0, collision=True, contact_deg=54.0))
    m = learner.trial_map
    reach = m.radius_m + m.cell_m / 2.0
    side = math.radians(54.0 if at_contact else 0.0)  # the observation's heading and goal bearing are 0
    assert m.bumps == {m.cell(reach * math.cos(side), reach * math.sin(side))}
