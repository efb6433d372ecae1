"""The learner's mechanisms against hand-worked examples (paper sections IV-VI, eqs. 1-8)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from services.learner.config import LearnerConfig
from services.learner.core import Feedback, Learner, Observation
from services.learner.echoes import echo_points, in_goal_frame, segment_clear
from services.learner.network import Network
from services.learner.reflexes import (
    angular_distance,
    bump_blocked,
    choose_reflex,
    corridor_free,
    ranges_from_situation,
    unwrap_goal_turn,
)
from services.learner.shortcuts import shortcut_directions
from services.robot import NOMAD
from services.sensing.core import SensingConfig, code_ir, code_sonar

CFG = LearnerConfig()  # the defaults
#: The paper's rules with a plain Euclidean metric, learning at every step and the first untuned exploration
#: constants, so that the numbers below can be worked by hand; the [ours] mechanisms have tests of their own.
HAND = dataclasses.replace(CFG, metric_cap=1.0, goal_weight=1.0, metric_scale=1.0, self_transition="learn",
                           inherit_b=False, sigma_floor=0.05, sigma_per_count=0.1, sigma_max=0.5, k_d=0.2,
                           k_z=-1.0, backward_eta=None, d_max=1.5, delta_tolerance=0.0, as_step_max=0.5,
                           neighbour_scale=1.0, ir_weight=1.0, collision_is_bad=False, borrow_margin=0.0,
                           grow_from_neighbours=False, neighbours_beyond_fields=False,
                           reflex=dataclasses.replace(CFG.reflex, remember_bumps=False, echo_memory_steps=0,
                                                      network_guard_m=0.0, map_guard=False))


def situation(ranges_m: float | np.ndarray = 5.0, goal_units: np.ndarray | None = None) -> np.ndarray:
    """A 40-input situation with the given free range in every direction (IR and sonar coded)."""
    r = np.broadcast_to(np.asarray(ranges_m, dtype=float), (16,))
    g = np.zeros(8) if goal_units is None else goal_units
    if goal_units is None:
        g[3] = 1.0
    return np.concatenate([code_ir(np.minimum(r, 0.6)), code_sonar(r), g])


def open_obs(x=None, dist=5.0, travel=0.0) -> Observation:
    return Observation(situation() if x is None else x, dist, travel)


# ------------------------------------------------------------------ exemplars (IV.A)
@given(st.lists(st.floats(0, 1), min_size=40, max_size=40), st.floats(0.05, 2.0))
@settings(max_examples=50, deadline=None)
def test_activation_is_one_at_the_centre_zero_at_the_edge_and_in_unit_interval(centre, d):
    net = Network(40, HAND)
    j = net.new_module(0, -1.0)
    net.d[j] = d
    v = np.asarray(centre)
    net.add_exemplar(v, j)
    assert net.activations(v)[0] == pytest.approx(1.0)
    direction = np.ones(40) / np.sqrt(40)
    assert net.activations(v + direction * d * HAND.metric_scale)[0] == pytest.approx(0.0, abs=1e-12)
    assert net.activations(v + direction * 1.5 * d * HAND.metric_scale)[0] == 0.0  # compact support
    for scale in (0.1, 0.5, 0.9):
        a = net.activations(v + direction * scale * d * HAND.metric_scale)[0]
        assert 0.0 < a < 1.0


def test_only_the_module_owning_the_best_exemplar_wins():
    net = Network(40, HAND)
    x = situation()
    near, far = net.new_module(0, -1.0), net.new_module(4, -0.5)
    net.add_exemplar(x + 0.01, near)
    net.add_exemplar(x + 0.05, far)
    cls = net.classify(x)
    assert cls.winner == near
    assert set(cls.classifying) == {near, far}


def test_mu_is_the_weighted_sum_of_the_winning_modules_activations():  # eq. 1
    net = Network(40, HAND)
    j = net.new_module(0, -1.0)
    x = situation()
    for offset in (0.0, 0.02):
        net.add_exemplar(x + offset, j)
    net._w[:2] = [0.3, -0.5]
    a = net.activations(x)
    assert net.mu(j, a) == pytest.approx(0.3 * a[0] - 0.5 * a[1])


# ------------------------------------------------------------------ output unit (IV.B)
def _learner_with_two_modules(c: int) -> tuple[Learner, np.ndarray]:
    """Module 0 (pa 2, b -5) wins; module 1 (pa 14, b -1, better) also classifies the situation."""
    learner = Learner(HAND, np.random.default_rng(0))
    net = learner.net
    x = situation()
    j = net.new_module(2, -5.0)
    m = net.new_module(14, -1.0)
    net.add_exemplar(x, j)
    net.add_exemplar(x + 0.03, m)
    net.c[j] = c
    learner.start_trial()
    return learner, x


@pytest.mark.parametrize("c, expected_pa", [(1, 2), (2, 2), (4, 2), (0, 14), (3, 14), (6, 14)])
def test_pa_is_pa_j_unless_c_j_is_divisible_by_3(c, expected_pa):
    learner, x = _learner_with_two_modules(c)
    decision = learner.observe(open_obs(x)).decision
    assert decision.source == "network" and decision.module == 0
    assert decision.pa_deg == pytest.approx(expected_pa * 22.5)


@pytest.mark.parametrize("scale, expected_pa", [(1.0, 2), (2.0, 14)])
def test_pa_can_be_borrowed_from_a_neighbour_that_does_not_classify_the_situation(scale, expected_pa):
    learner = Learner(dataclasses.replace(HAND, neighbour_scale=scale), np.random.default_rng(0))
    net = learner.net
    x = situation()
    j, m = net.new_module(2, -5.0), net.new_module(14, -1.0)  # m has the better b
    net.add_exemplar(x, j)
    net.add_exemplar(x + 0.75 / np.sqrt(40), m)  # 1.5 field widths away: m does not classify x
    learner.start_trial()
    decision = learner.observe(open_obs(x)).decision  # c_j = 0: divisible by 3, pa is borrowed
    assert decision.module == 0 and decision.pa_deg == pytest.approx(expected_pa * 22.5)


@pytest.mark.parametrize("margin, expected_pa", [(0.0, 14), (3.9, 14), (4.0, 2), (6.0, 2)])
def test_pa_is_borrowed_only_from_a_neighbour_better_by_more_than_the_borrow_margin(margin, expected_pa):
    learner, x = _learner_with_two_modules(0)  # b_m - b_j = -1 - (-5) = 4
    learner.config = dataclasses.replace(HAND, borrow_margin=margin)
    decision = learner.observe(open_obs(x)).decision
    assert decision.module == 0 and decision.pa_deg == pytest.approx(expected_pa * 22.5)
    assert decision.reason == ("borrowed" if expected_pa == 14 else "own")


def _unexperienced_next_to(pa_m: int, b_m: float, margin: float, ranges_m=5.0):
    """A situation whose nearest exemplar is a free one (VI.C), with a neighbour m (pa_m, b_m) 1.5 field
    widths away, and grow_from_neighbours."""
    cfg = dataclasses.replace(HAND, neighbour_scale=2.0, grow_from_neighbours=True, borrow_margin=margin)
    learner = Learner(cfg, np.random.default_rng(0))
    x = situation(ranges_m)
    m = learner.net.new_module(pa_m, b_m)
    learner.net.add_exemplar(x + 0.75 / np.sqrt(40), m)
    learner.net.add_free_exemplar(x + 0.01, HAND.d_init, None)
    learner.start_trial()
    return learner, learner.observe(open_obs(x, dist=5.0)), m


@pytest.mark.parametrize("beyond_fields", [False, True])
def test_where_no_exemplar_is_active_a_neighbour_lends_its_pa_only_beyond_fields(beyond_fields):
    cfg = dataclasses.replace(HAND, neighbour_scale=2.0, grow_from_neighbours=True, borrow_margin=3.0,
                              neighbours_beyond_fields=beyond_fields)
    learner = Learner(cfg, np.random.default_rng(0))
    x = situation()
    m = learner.net.new_module(2, -1.0)
    learner.net.add_exemplar(x + 0.75 / np.sqrt(40), m)  # 1.5 field widths away: its field does not reach x
    learner.start_trial()
    out = learner.observe(open_obs(x, dist=5.0))
    assert out.grew and learner.net.n_exemplars == 2  # unexperienced (V.A): x is a new exemplar either way
    if beyond_fields:  # the reflex's b_f ~ -5.6; the neighbour's -1 beats it by more than the margin
        assert out.decision.source == "network" and out.decision.direction_deg == pytest.approx(45.0)
        assert out.decision.reason == "grown_from_neighbour" and out.decision.module != m
    else:
        assert out.decision.source == "reflex" and out.decision.direction_deg == 0.0
        assert out.decision.reason == "unexperienced"


def test_next_to_a_free_exemplar_growth_takes_a_clearly_better_neighbours_safe_pa():
    # the reflex heads for the goal (direction 0) with b_f = -(0.3 * 4.75 m) / 0.254 m ~ -5.6
    learner, out, m = _unexperienced_next_to(pa_m=2, b_m=-1.0, margin=3.0)
    assert out.grew and out.decision.source == "network" and out.decision.direction_deg == pytest.approx(45.0)
    j = out.decision.module
    assert j != m and learner.net.pa[j] == 2 and learner.net.n_free == 0  # the free exemplar, pa borrowed
    assert out.decision.reason == "grown_from_neighbour"
    _, out, _ = _unexperienced_next_to(pa_m=2, b_m=-1.0, margin=5.0)  # not better by more than the margin
    assert out.decision.source == "reflex" and out.decision.direction_deg == 0.0


def test_an_unsafe_neighbours_pa_is_not_borrowed_for_growth():
    ranges = np.full(16, 5.0)
    ranges[1:4] = 0.3  # a wall at 22.5-67.5 deg: the neighbour's pa 2 would drive into it
    _, out, _ = _unexperienced_next_to(pa_m=2, b_m=-1.0, margin=3.0, ranges_m=ranges)
    assert out.grew and out.decision.source == "reflex" and out.decision.direction_deg != pytest.approx(45.0)


@given(st.integers(0, 50), st.floats(-20, 20), st.integers(0, 2**32 - 1))
@settings(max_examples=100, deadline=None)
def test_s_is_always_within_45_degrees(c, w, seed):
    learner, x = _learner_with_two_modules(c)
    learner.rng = np.random.default_rng(seed)
    learner.net._w[0] = w
    d = learner.observe(open_obs(x)).decision
    assert -45.0 <= d.s_deg <= 45.0
    assert d.sigma == pytest.approx(min(HAND.sigma_floor + HAND.sigma_per_count * c, HAND.sigma_max))


def test_greedy_mode_uses_pa_j_and_the_mean():
    learner, x = _learner_with_two_modules(0)
    learner.net._w[0] = 0.2
    learner.start_trial("greedy")
    d = learner.observe(open_obs(x)).decision
    assert d.pa_deg == pytest.approx(45.0)
    assert d.s_deg == pytest.approx(0.2 * 45.0)
    assert learner.net.n_exemplars == 2  # no growth, no learning


# ------------------------------------------------------------------ reflexes (III)
R = CFG.reflex
HALF = 0.225 + R.margin_m  # the widened body's half width


def test_corridor_free_straight_ahead_is_the_range_less_the_margin():
    ranges = np.full(16, 6.5)
    ranges[0] = 1.0
    free = corridor_free(ranges, R.margin_m)
    assert free[0] == pytest.approx(1.0 - R.margin_m)  # echo at 1.225 m from the centre, body + margin 0.405
    assert free[4] == pytest.approx(6.5 - R.margin_m)  # the echo at 90 deg is beside the path, not on it


def test_corridor_free_counts_an_echo_beside_the_path_only_when_the_body_would_reach_it():
    ranges = np.full(16, 6.5)
    ranges[2] = 0.3  # 45 deg to the left, 0.525 m from the centre
    free = corridor_free(ranges, R.margin_m)
    r = 0.525
    along, lateral = r * np.cos(np.radians(45)), r * np.sin(np.radians(45))
    assert lateral < HALF  # 0.371 < 0.405: the widened body going straight would touch it
    assert free[0] == pytest.approx(along - np.sqrt(HALF**2 - lateral**2))
    ranges[2] = 0.4  # 0.625 m: lateral 0.442 > 0.405, it passes
    assert corridor_free(ranges, R.margin_m)[0] == pytest.approx(6.5 - R.margin_m)


def test_reflex_goes_to_the_goal_when_the_way_is_free():
    assert choose_reflex(np.full(16, 5.0), 0.0, R) == 0


def test_reflex_turns_toward_open_space_when_the_goal_is_blocked():
    ranges = np.full(16, 5.0)
    ranges[[15, 0, 1]] = 0.3  # a wall ahead: +-45 and +-67.5 deg would brush it with the widened body
    safe = corridor_free(ranges, R.margin_m) >= R.lookahead_m
    assert not safe[[14, 15, 0, 1, 2, 3, 13]].any() and safe[[4, 12]].all()
    assert choose_reflex(ranges, 0.0, R) in (4, 12)  # the least turn that is safe, toward the goal


def test_reflex_keeps_close_to_the_direction_of_travel():
    # travelling at 90 deg from the goal with everything free: at most a 45 deg turn toward the goal
    assert choose_reflex(np.full(16, 5.0), 90.0, R) == 2


def test_reflex_avoids_the_direction_that_just_collided():
    assert choose_reflex(np.full(16, 5.0), 0.0, R, blocked=0) in (2, 14)


def test_reflex_goes_round_on_the_side_it_has_been_going_round():
    # heading straight away from the goal, everything free: +-45 deg are equally near the goal by
    # the plain angle; the unwrapped goal angle says on which side the goal is
    free = np.full(16, 5.0)
    assert choose_reflex(free, 180.0, R, goal_turn_deg=-200.0) == 6  # goal clockwise: turn clockwise
    assert choose_reflex(free, 180.0, R, goal_turn_deg=200.0) == 10  # goal counter-clockwise


def test_reflex_takes_a_doorway_beside_it_when_inertia_leads_away_from_the_goal():
    free = np.full(16, 5.0)
    unsafe = np.ones(16, dtype=bool)
    unsafe[[4, 8]] = False  # open: 90 deg (a doorway, 50 deg from the travel direction) and 180 deg
    assert choose_reflex(free, 140.0, R, unsafe=unsafe) == 4
    unsafe[4] = True
    assert choose_reflex(free, 140.0, R, unsafe=unsafe) == 8


def test_reflex_squeezes_through_a_gap_the_widened_body_does_not_fit():
    ranges = np.full(16, 5.0)
    ranges[2] = 0.325  # an echo at 45 deg, 0.39 m beside the goal line: inside 0.405, outside 0.365
    assert corridor_free(ranges, R.margin_m)[0] < R.lookahead_m <= corridor_free(ranges, R.squeeze_margin_m)[0]
    assert choose_reflex(ranges, 0.0, R) == 0  # the goal straight ahead, squeezing past the obstacle
    no_squeeze = dataclasses.replace(R, squeeze_margin_m=R.margin_m)
    assert choose_reflex(ranges, 0.0, no_squeeze) == 15  # the widened body turns away from it


def test_reflex_leaves_a_dead_end_by_its_most_open_side():
    ranges = np.full(16, 0.45)  # walls all round, ...
    ranges[[6, 7, 8]] = 5.0  # ... a wide way out behind-left ...
    ranges[[11, 12, 13]] = 0.9  # ... and a short, nearer one behind-right (90 deg turn)
    safe = corridor_free(ranges, R.margin_m) >= R.lookahead_m
    np.testing.assert_array_equal(np.flatnonzero(safe), [7, 12])
    assert choose_reflex(ranges, 0.0, R) == 7  # the most open, though 12 is the lesser turn


def test_with_nothing_safe_the_reflex_takes_the_way_the_bare_body_can_travel_furthest():
    ranges = np.full(16, 0.2)  # boxes all round, nearer than the widened body's margin: nothing is safe
    ranges[4] = 4.0  # a long ray between two near echoes: the bare body meets them within a step
    ranges[[10, 11, 12]] = 1.5  # a shorter, wider way out
    bare = corridor_free(ranges, 0.0)
    assert not (corridor_free(ranges, R.margin_m) >= R.lookahead_m).any()
    assert bare[4] < 0.3 < bare[11]
    assert choose_reflex(ranges, 0.0, R) == 11


def test_the_goal_is_in_sight_for_the_body_widened_by_the_sight_margin():
    ranges = np.full(16, 5.0)
    ranges[[2, 14]] = 0.2  # a gap ahead that the bare body fits, by 0.075 m a side
    assert corridor_free(ranges, 0.0)[0] > 2.0 > corridor_free(ranges, 0.14)[0]
    assert choose_reflex(ranges, 0.0, dataclasses.replace(R, sight_margin_m=0.0), goal_distance_m=2.0) == 0
    assert choose_reflex(ranges, 0.0, dataclasses.replace(R, sight_margin_m=0.14), goal_distance_m=2.0) != 0


def test_bump_memory_forbids_the_heading_that_collided_only_near_where_it_did():
    bumps = [(1.0, 1.0, 90.0)]  # collided going north at (1, 1)
    near = bump_blocked(bumps, 1.1, 1.0, 0.0, R)
    np.testing.assert_array_equal(np.flatnonzero(near), [3, 4, 5])  # 67.5, 90, 112.5 deg (goal east)
    assert not bump_blocked(bumps, 1.0 + 1.1 * R.bump_radius_m, 1.0, 0.0, R).any()
    # the same heading, seen from a goal bearing of 90 deg, is direction 0
    np.testing.assert_array_equal(np.flatnonzero(bump_blocked(bumps, 1.0, 1.0, 90.0, R)), [0, 1, 15])


def test_goal_turn_unwraps_smooth_turns_and_restarts_after_a_jump():
    g = unwrap_goal_turn(None, 30.0, 270.0)
    assert g == pytest.approx(-30.0)  # travelling 30 deg left of the goal: the goal is 30 deg clockwise
    for travel, expected in ((100.0, -100.0), (170.0, -170.0), (-170.0, -190.0), (-120.0, -240.0)):
        g = unwrap_goal_turn(g, travel, 270.0)
        assert g == pytest.approx(expected)
    assert unwrap_goal_turn(-260.0, -80.0, 270.0) == pytest.approx(-270.0)  # clamped
    assert unwrap_goal_turn(g, 0.0, 270.0) == pytest.approx(0.0)  # a 120 deg jump: restart from the wrapped angle


def test_ranges_are_decoded_from_the_situation():
    ranges = np.linspace(0.2, 6.0, 16)
    np.testing.assert_allclose(ranges_from_situation(situation(ranges), SensingConfig()), ranges, atol=1e-9)


# ------------------------------------------------------------------ growth (V.A, VI.A)
def test_an_unexperienced_situation_triggers_a_reflex_and_a_new_module():
    learner = Learner(HAND, np.random.default_rng(0))
    learner.start_trial()
    out = learner.observe(open_obs(dist=5.0))
    assert out.decision.source == "reflex" and out.grew
    net = learner.net
    assert (net.n_modules, net.n_exemplars) == (1, 1)
    assert net.d[0] == 0.5 and net.c[0] == 0 and net.pa[0] == 0 and net.w[0] == 0.0
    # b_f: the next location is 0.254 m nearer a goal 5 m away with the way free
    assert net.b[0] == pytest.approx(-HAND.step_cost * (5.0 - 0.254) / 0.254)


def test_the_network_reproduces_the_reflex_in_the_situation_it_was_learned_from():
    learner = Learner(HAND, np.random.default_rng(0))
    ranges = np.full(16, 5.0)
    ranges[[15, 0, 1]] = 0.3
    x = situation(ranges)
    learner.start_trial()
    reflex = learner.observe(Observation(x, 5.0, 0.0)).decision
    learner.start_trial()
    again = learner.observe(Observation(x, 5.0, 0.0)).decision
    assert again.source == "network"
    assert again.pa_deg == pytest.approx(reflex.direction_deg % 360.0)
    assert abs(again.s_deg) < 3 * HAND.sigma_floor * 45.0


def _outside_but_overlapping(x: np.ndarray) -> np.ndarray:
    """A point 1.5 d away from x: outside its field (d = 0.5) but with overlapping fields (< 2 d)."""
    step = np.zeros(40)
    step[32:40] = 1.0 / np.sqrt(8)
    return x + step * 0.75 * HAND.metric_scale


def test_a_new_exemplar_joins_an_overlapping_module_with_the_same_pa():
    net = Network(40, HAND)
    x = situation()
    j = net.new_module(0, -1.0)
    net.add_exemplar(x, j)
    y = _outside_but_overlapping(x)
    assert net.classify(y).winner is None
    assert net.overlapping_module(y, 0) == j
    assert net.overlapping_module(y, 3) is None  # other pa: a new module
    far = x.copy()
    far[32:40] = 1.0 - far[32:40]
    assert net.overlapping_module(far, 0) is None  # no overlap: a new module


# ------------------------------------------------------------------ learning rules (V.B-D)
def _one_network_step(z: float, b_next: float, w: float = 0.0, c: int = 1, seed: int = 0):
    """Module 0 (pa 0, b -2) decides at x; the next situation falls in module 1 (b = b_next)."""
    learner = Learner(HAND, np.random.default_rng(seed))
    net = learner.net
    x, x_next = situation(), situation(3.0)
    j = net.new_module(0, -2.0)
    i = net.new_module(0, b_next)
    net.add_exemplar(x + 0.01, j)
    net.add_exemplar(x_next, i)
    net._w[0] = w
    net.c[j] = c
    learner.start_trial()
    before = net.state()
    d = learner.observe(Observation(x, 5.0, 0.0)).decision
    out = learner.observe(Observation(x_next, 4.8, 0.0), Feedback(z))
    return learner, before, d, out, x


def test_within_expectations_reward_tunes_updates_weights_td_and_adapts_d_c_pa():
    z, b_i = -0.2, -1.0
    learner, before, d, out, x = _one_network_step(z, b_i, c=1)
    net = learner.net
    delta = z + b_i - (-2.0)  # eq. 6's error: +0.8, better than expected
    assert out.learning.opportunity == "within_expectations" and out.learning.reward
    assert out.learning.delta == pytest.approx(delta)
    assert net.b[0] == pytest.approx(-2.0 + 0.75 * delta)  # eq. 6, eta = 0.75
    a = before["V"][0] - x  # eq. 4: v += eps * a * (x - v)
    act = (1 - (np.linalg.norm(a) / HAND.metric_scale / 0.5) ** 2) ** 2
    np.testing.assert_allclose(net.V[0], before["V"][0] + 0.1 * act * (x - before["V"][0]))
    sigma = HAND.sigma_floor + HAND.sigma_per_count * 1
    l_u = d.s_deg / 45.0  # |l| < 1 here, so s = l
    expected_w = 0.0 + 0.2 * delta * act * (l_u - 0.0) / sigma**2  # eqs. 7-8, alpha = 0.2
    if round(d.direction_deg / 22.5) % 16 == 0:  # pa unchanged, so no compensation of the weights
        assert net.w[0] == pytest.approx(expected_w)
    assert net.d[0] == pytest.approx(0.6) and net.c[0] == 0


def test_within_expectations_penalty_counts_and_narrows_down_to_k_d():
    learner, _before, d, out, x = _one_network_step(-0.2, -2.3, c=1)  # delta = -0.5 >= k_z = -1
    net = learner.net
    delta = -0.5
    assert out.learning.opportunity == "within_expectations" and not out.learning.reward
    assert net.b[0] == pytest.approx(-2.0 + 0.075 * delta)  # eta = 0.075
    assert net.c[0] == 2 and net.d[0] == pytest.approx(0.4)
    sigma = HAND.sigma_floor + HAND.sigma_per_count * 1
    act = net.activations(x)[0]  # (tuning moved the exemplar; the weight used the old activation)
    assert abs(net.w[0]) <= 0.02 * 0.5 * 1.0 * abs(d.s_deg / 45.0) / sigma**2 + 1e-12
    assert act > 0


def _one_module_deciding(cfg: LearnerConfig):
    """A learner with one module (b = -2) at the open situation, which has just chosen an action there."""
    learner = Learner(cfg, np.random.default_rng(0))
    net = learner.net
    j = net.new_module(0, -2.0)
    net.add_exemplar(situation(), j)
    learner.start_trial()
    learner.observe(open_obs())
    return learner, net, j


def test_a_delta_within_the_tolerance_is_neither_reward_nor_penalty():
    learner, net, j = _one_module_deciding(dataclasses.replace(HAND, delta_tolerance=0.3))
    out = learner.observe(open_obs(), Feedback(-0.2))  # delta = -0.2: within the noise
    assert out.learning.opportunity == "within_expectations"
    assert (net.c[j], net.d[j]) == (0, 0.5) and net.b[j] == pytest.approx(-2.0 - 0.075 * 0.2)  # TD only
    learner.observe(open_obs(), Feedback(-0.5))  # delta = -0.5 - b_j + b_j: a real disappointment
    assert net.c[j] == 1 and net.d[j] == pytest.approx(0.4)


def test_not_improved_counts_every_use_that_is_no_reward_but_narrows_only_on_a_penalty():
    learner, net, j = _one_module_deciding(dataclasses.replace(HAND, delta_tolerance=0.3, c_counts="not_improved"))
    learner.observe(open_obs(), Feedback(-0.2))  # delta = -0.2: no improvement, no real disappointment
    assert (net.c[j], net.d[j]) == (1, 0.5)


def test_learner_settings_come_from_the_services_extra_options():
    c = LearnerConfig.from_extra({"learner.borrow_margin": "0", "learner.reflex.margin_m": "0.2",
                                  "learner.backward_eta": "null", "learner.inherit_b": "true", "sim.x": "1"})
    assert (c.borrow_margin, c.reflex.margin_m, c.backward_eta, c.inherit_b) == (0, 0.2, None, True)
    assert LearnerConfig.from_extra({}) == LearnerConfig()
    with pytest.raises(ValueError, match="unknown learner setting 'learner.bowrow_margin'; .*known: .*borrow_margin"):
        LearnerConfig.from_extra({"learner.bowrow_margin": "0"})
    with pytest.raises(ValueError, match="unknown learner setting 'learner.reflex.nope'"):
        LearnerConfig.from_extra({"learner.reflex.nope": "0"})
    for key, raw in (("learner.k_z", "abc"), ("learner.escape_steps", "2.5"), ("learner.inherit_b", "1")):
        with pytest.raises(ValueError, match="needs a value like"):
            LearnerConfig.from_extra({key: raw})


def test_a_nullable_setting_that_is_none_can_be_given_a_number_again():
    unset = LearnerConfig(backward_eta=None)
    assert unset.with_overrides({"backward_eta": 0.5}).backward_eta == 0.5
    with pytest.raises(ValueError, match="needs a value like"):
        unset.with_overrides({"backward_eta": "fast"})


def test_a_misspelt_choice_in_the_config_is_refused():
    with pytest.raises(ValueError, match="c_counts"):
        dataclasses.replace(HAND, c_counts="penalties")


def test_d_never_goes_below_k_d():
    learner = Learner(dataclasses.replace(HAND, k_d=0.35), np.random.default_rng(0))
    net = learner.net
    j = net.new_module(0, -2.0)
    net.add_exemplar(situation(), j)
    for _ in range(10):
        learner.start_trial()
        learner.observe(open_obs())
        learner.observe(open_obs(), Feedback(-0.3))  # same module next: delta = z < 0, a penalty
        assert net.d[j] >= 0.35 - 1e-12
    assert net.d[j] == pytest.approx(0.35)


def test_rather_badly_leaves_a_free_exemplar_that_hands_the_next_visit_to_the_reflexes():
    learner, _before, _d, out, x = _one_network_step(-3.0, -2.0, c=1)  # delta = -3 < k_z
    net = learner.net
    assert out.learning.opportunity == "rather_badly"
    assert net.n_free == 1 and net.d[0] == pytest.approx(0.4)
    assert net.b[0] == -2.0  # no TD in VI.C
    free = int(np.flatnonzero(net.owner < 0)[0])
    np.testing.assert_array_equal(net.V[free], x)
    learner.start_trial()
    again = learner.observe(Observation(x, 5.0, 0.0))
    assert again.decision.source == "reflex" and again.grew
    assert net.n_free == 0 and net.owner[free] >= 0  # e_n was given to a module (V.A)


def test_a_collision_is_rather_badly_even_when_b_i_makes_delta_look_good():
    cfg = dataclasses.replace(HAND, collision_is_bad=True)
    learner, net, x, x_next, j, _i = two_modules(cfg, b_j=-9.0, b_i=-1.0)  # an aliased j: delta = -3 + 8 > 0
    learner.start_trial()
    learner.observe(Observation(x, 5.0, 0.0))
    out = learner.observe(Observation(x_next, 4.8, 0.0), Feedback(-3.0, collision=True))
    assert out.learning.delta > 0 and out.learning.opportunity == "rather_badly"
    assert net.b[j] == -9.0 and net.d[j] < cfg.d_init + 1e-12 and net.n_free == 1  # no TD, no reward


def test_a_remembered_bump_keeps_reflexes_and_network_off_that_direction_in_later_trials():
    reflex = dataclasses.replace(HAND.reflex, remember_bumps=True, bump_memory_steps=0)
    cfg = dataclasses.replace(HAND, collision_is_bad=True, reflex=reflex)
    learner, net, x, x_next, _j, _i = two_modules(cfg)  # j's pa: straight at the goal (index 0)
    learner.start_trial()
    assert round(learner.observe(Observation(x, 5.0, 0.0)).decision.direction_deg / 22.5) == 0
    learner.observe(Observation(x_next, 5.0, 0.0), Feedback(-3.0, collision=True))  # the step hit something
    assert list(net.bumps_near(x)) == [0] and net.bumps_near(situation(0.3)).size == 0
    learner.end_trial()
    learner.start_trial()  # a later trial, the same situation: j would go straight again; the reflexes act
    d = learner.observe(Observation(x, 5.0, 0.0)).decision
    assert d.source == "reflex" and angular_distance(round(d.direction_deg / 22.5), 0.0) > 22.5
    state = learner.state()
    again = Learner(cfg)
    again.load_state(state)
    assert list(again.net.bumps_near(x)) == [0]  # and with the checkpoint


def test_a_reflex_step_that_collides_is_remembered_too():
    reflex = dataclasses.replace(HAND.reflex, remember_bumps=True, bump_memory_steps=0)
    learner = Learner(dataclasses.replace(HAND, reflex=reflex), np.random.default_rng(0))
    x = situation()
    learner.start_trial()
    d = learner.observe(Observation(x, 5.0, 0.0)).decision  # nothing learned yet: the reflexes act
    assert d.source == "reflex"
    learner.observe(Observation(situation(3.0), 5.0, 0.0), Feedback(-3.0, collision=True))
    assert list(learner.net.bumps_near(x)) == [round(d.direction_deg / 22.5) % 16]


def test_a_network_action_along_a_remembered_bump_is_handed_to_the_reflexes():
    reflex = dataclasses.replace(HAND.reflex, remember_bumps=True, bump_memory_steps=0)
    cfg = dataclasses.replace(HAND, reflex=reflex)
    learner, net, x, _x_next, j, _i = two_modules(cfg)
    net.add_free_exemplar(x + 0.01, float(net.d[j]), bump=0)  # a bump of an earlier trial, beside j's exemplar
    learner.start_trial()
    out = learner.observe(Observation(x, 5.0, 0.0))  # j classifies x and would go straight (pa 0)
    assert out.decision.source == "reflex" and out.grew and round(out.decision.direction_deg / 22.5) % 16 not in (15, 0, 1)
    assert out.decision.reason == "remembered_bump"


def test_the_greedy_policy_keeps_off_a_remembered_bump_too_without_growing():
    reflex = dataclasses.replace(HAND.reflex, remember_bumps=True, bump_memory_steps=0)
    learner, net, x, _x_next, j, _i = two_modules(dataclasses.replace(HAND, reflex=reflex))
    net.add_free_exemplar(x + 0.01, float(net.d[j]), bump=0)
    before = net.n_exemplars
    learner.start_trial("greedy")
    out = learner.observe(Observation(x, 5.0, 0.0))
    assert out.decision.source == "reflex" and not out.grew and net.n_exemplars == before
    assert out.decision.reason == "remembered_bump"
    assert round(out.decision.direction_deg / 22.5) % 16 not in (15, 0, 1)


def test_goal_reached_updates_b_along_the_path_backwards():
    learner = Learner(HAND, np.random.default_rng(0))
    net = learner.net
    xs = [situation(r) for r in (6.0, 2.0, 1.0)]
    for k, x in enumerate(xs):
        net.new_module(0, -1.0)
        net.add_exemplar(x, k)
        net.c[k] = 1
    learner.start_trial()
    learner.observe(Observation(xs[0], 0.8, 0.0))
    learner.observe(Observation(xs[1], 0.5, 0.0), Feedback(-0.2))
    learner.observe(Observation(xs[2], 0.3, 0.0), Feedback(-0.3))
    b_mid = net.b.copy()
    out = learner.observe(Observation(xs[2], 0.1, 0.0), Feedback(-0.4, goal_reached=True))
    assert out.goal_update and out.decision is None
    # by hand: first the online TD of the last step (eq. 6), then the backward pass in reverse order
    b = b_mid
    delta_last = -0.4 + 0.0 - b_mid[2]
    b2_online = b_mid[2] + (0.75 if delta_last >= 0 else 0.075) * delta_last
    b2 = b2_online + (0.75 if -0.4 - b2_online >= 0 else 0.075) * (-0.4 - b2_online)
    b1 = b[1] + (0.75 if -0.3 + b2 - b[1] >= 0 else 0.075) * (-0.3 + b2 - b[1])
    b0 = b[0] + (0.75 if -0.2 + b1 - b[0] >= 0 else 0.075) * (-0.2 + b1 - b[0])
    np.testing.assert_allclose(net.b, [b0, b1, b2])


# ------------------------------------------------------------------ [ours]: metric, b_f, growth, sigma
def test_the_metric_caps_each_component_and_weighs_the_goal_code():
    cfg = dataclasses.replace(HAND, metric_cap=0.3, goal_weight=2.0, metric_scale=0.6)
    net = Network(40, cfg)
    j = net.new_module(0, -1.0)
    x = situation()
    net.add_exemplar(x, j)
    lost = x.copy()
    lost[20] = 0.0  # one sonar component jumps by ~1 (a lost echo reads the maximum range, or back)
    assert net.distances(lost)[0] == pytest.approx(0.3 / 0.6)  # capped at 0.3, then scaled
    goal = x.copy()
    goal[32:34] += [0.1, -0.1]  # the goal code moves by 0.1 on two units
    assert net.distances(goal)[0] == pytest.approx(2.0 * np.sqrt(0.02) / 0.6)


def test_the_metric_weighs_the_infrared_up():
    cfg = dataclasses.replace(HAND, metric_cap=0.3, ir_weight=4.0, metric_scale=0.8)
    net = Network(40, cfg)
    net.add_exemplar(situation(), net.new_module(0, -1.0))
    near = situation()
    near[3] -= 0.1  # an infrared sees something: 4 times what a sonar component moving as much counts
    far = situation()
    far[19] -= 0.1
    assert net.distances(near)[0] == pytest.approx(4.0 * 0.1 / 0.8)
    assert net.distances(far)[0] == pytest.approx(0.1 / 0.8)


def test_b_f_charges_the_part_of_the_goal_line_a_perceived_obstacle_blocks():
    cfg = dataclasses.replace(HAND, step_cost=0.25, obstacle_cost=0.6, obstacle_range_m=3.0)
    learner = Learner(cfg, np.random.default_rng(0))
    ranges = np.full(16, 5.0)
    ranges[0] = 1.0  # a wall 1 m ahead, on the line to a goal 5 m away
    learner.start_trial()
    out = learner.observe(Observation(situation(ranges), 5.0, 0.0))
    assert out.decision.direction_deg == 0.0  # 0.82 m free: still safe, the reflex goes on
    d_next = 5.0 - 0.254
    free = 1.0 - cfg.reflex.margin_m  # what the widened body can travel toward the goal
    blocked = min(d_next, 3.0) - free  # 2.18 m of the goal line within 3 m are behind the wall
    assert learner.net.b[0] == pytest.approx(-(0.25 * d_next + 0.6 * blocked) / 0.254)
    assert learner.net.b0[0] == learner.net.b[0]


def test_growth_compares_map_free_estimates_and_a_new_module_inherits_its_neighbours_b():
    cfg = dataclasses.replace(HAND, inherit_b=True, k_b=1.0)
    b_f = -HAND.step_cost * (5.0 - 0.254) / 0.254  # the estimate in the open, 5 m from the goal
    learner = Learner(cfg, np.random.default_rng(0))
    net = learner.net
    x = situation()
    j = net.new_module(0, b_f - 5.0, b0=b_f)  # experience made it 5 worse than its estimate
    net.add_exemplar(x, j)
    y = _outside_but_overlapping(x)
    assert net.overlapping_module(y, 0, b_f, cfg.k_b) == j  # the estimates agree: it may join
    assert net.overlapping_module(y, 0, b_f - 1.5, cfg.k_b) is None  # 1.5 apart: a new module
    k = net.new_module(4, -1.0)  # another module overlapping y, with another pa
    net.add_exemplar(x + 0.001, k)
    learner.start_trial()
    out = learner.observe(Observation(y, 5.0, 90.0))  # travelling at 90 deg: the reflex turns to 45 deg
    assert out.grew and out.decision.pa_deg == 45.0
    m = out.decision.module
    assert m not in (j, k)  # no module has pa 2: a new one ...
    assert net.b[m] == -1.0  # ... starting from the nearest overlapping module's b (k's), not from b_f
    assert net.b0[m] == pytest.approx(-HAND.step_cost * np.sqrt(25 + 0.254**2 - 2 * 5 * 0.254 * np.cos(
        np.radians(45))) / 0.254)  # but it keeps its own estimate for later growth tests


def two_modules(cfg: LearnerConfig, seed: int = 0, pa_j: int = 0, b_j: float = -2.0, b_i: float = -1.0):
    """A learner with module j at the open situation x and module i at x_next (3 m free all round)."""
    learner = Learner(cfg, np.random.default_rng(seed))
    net = learner.net
    x, x_next = situation(), situation(3.0)
    j, i = net.new_module(pa_j, b_j), net.new_module(0, b_i)
    net.add_exemplar(x, j)
    net.add_exemplar(x_next, i)
    return learner, net, x, x_next, j, i


def test_without_exploration_the_action_is_the_mean_and_as_leaves_the_weights():
    cfg = dataclasses.replace(HAND, sigma_floor=0.0, sigma_per_count=0.3)
    learner, net, x, x_next, j, _i = two_modules(cfg)
    net._w[0] = 0.2
    learner.start_trial()
    d = learner.observe(Observation(x, 5.0, 0.0)).decision  # c_j = 0: sigma = 0
    assert d.sigma == 0.0 and d.s_deg == pytest.approx(0.2 * 45.0)
    out = learner.observe(Observation(x_next, 4.8, 0.0), Feedback(-0.2))
    assert out.learning.reward  # delta = -0.2 - 1 + 2 = 0.8
    assert net.w[0] == pytest.approx(0.2)  # l = mu: eq. 8's eligibility is 0, nothing to credit
    assert net.b[j] == pytest.approx(-2.0 + 0.75 * 0.8) and net.d[j] == pytest.approx(0.6)  # TD and d did learn


def test_skip_learns_once_per_stay_with_its_whole_cost_but_never_skips_a_collision():
    cfg = dataclasses.replace(HAND, self_transition="skip")
    learner, net, x, x_next, j, _i = two_modules(cfg)
    learner.start_trial()
    learner.observe(Observation(x, 5.0, 0.0))
    stay = learner.observe(Observation(x, 4.9, 0.0), Feedback(-0.3))  # still in j
    assert stay.learning.opportunity == "" and net.b[j] == -2.0 and net.c[j] == 0
    out = learner.observe(Observation(x_next, 4.8, 0.0), Feedback(-0.4))  # leaves j for i
    assert out.learning.z == pytest.approx(-0.7) and out.learning.delta == pytest.approx(-0.7 - 1.0 + 2.0)
    learner.start_trial()
    learner.observe(Observation(x, 5.0, 0.0))
    hit = learner.observe(Observation(x, 5.0, 0.0), Feedback(-3.0, collision=True))  # still in j, but hit
    assert hit.learning.opportunity == "rather_badly" and hit.learning.delta == pytest.approx(-3.0)


def test_a_stay_keeps_its_entry_pa_and_noise_draw_and_learns_from_them():
    cfg = dataclasses.replace(HAND, self_transition="skip", explore_per_visit=True)
    learner, net, x, x_next, j, _i = two_modules(cfg, seed=3, pa_j=2, b_i=-1.6)
    net.c[j] = 1  # not divisible by 3: pa_j; sigma > 0
    learner.start_trial()
    first = learner.observe(Observation(x, 5.0, 0.0)).decision
    entry = learner._trial.pending
    again = learner.observe(Observation(x, 4.9, 0.0), Feedback(-0.3)).decision  # still in j
    assert (again.pa_deg, again.s_deg) == (first.pa_deg, first.s_deg)  # the same draw, not a new one
    out = learner.observe(Observation(x_next, 4.8, 0.0), Feedback(-0.4))  # leaves j: learns once
    assert out.learning.delta == pytest.approx(-0.7 - 1.6 + 2.0)  # a penalty (no pa move)
    phi = (entry.l_u - entry.mu_u) / entry.sigma_u ** 2  # eq. 8 with the entry's draw (a = 1 at x)
    assert net.w[0] == pytest.approx(cfg.alpha_penalty * out.learning.delta * phi)


def test_the_reflex_heads_straight_for_a_goal_it_can_reach():
    free = np.full(16, 5.0)
    # travelling at 90 deg from the goal, inertia keeps the robot within 45 deg of that ...
    assert choose_reflex(free, 90.0, R) == 2
    # ... unless the goal is in reach along a free line: then straight to it
    assert choose_reflex(free, 90.0, R, goal_distance_m=1.0) == 0
    near_wall = free.copy()
    near_wall[0] = 0.5  # an echo 0.5 m away on the goal line: the goal 1 m away is not in reach
    assert choose_reflex(near_wall, 90.0, R, goal_distance_m=1.0) != 0
    assert choose_reflex(free, 90.0, R, blocked=0, goal_distance_m=1.0) != 0  # nor if it just collided there


def test_the_backward_update_can_replay_the_trials_costs_exactly():
    cfg = dataclasses.replace(HAND, backward_eta=1.0)
    learner = Learner(cfg, np.random.default_rng(0))
    net = learner.net
    xs = [situation(r) for r in (6.0, 2.0, 1.0)]
    for k, x in enumerate(xs):
        net.new_module(0, -1.0)
        net.add_exemplar(x, k)
    learner.start_trial()
    learner.observe(Observation(xs[0], 0.8, 0.0))
    learner.observe(Observation(xs[1], 0.5, 0.0), Feedback(-0.2))
    learner.observe(Observation(xs[2], 0.3, 0.0), Feedback(-0.3))
    learner.observe(Observation(xs[2], 0.1, 0.0), Feedback(-0.4, goal_reached=True))
    np.testing.assert_allclose(net.b, [-0.9, -0.7, -0.4])  # every b_j is the cost it took to the goal


def test_a_loop_hands_control_to_the_reflexes_for_a_few_steps():
    cfg = dataclasses.replace(HAND, loop_radius_m=0.15, loop_min_steps=3, escape_steps=2)
    learner = Learner(cfg, np.random.default_rng(0))
    net = learner.net
    x = situation()
    j = net.new_module(0, -2.0)
    net.add_exemplar(x, j)
    learner.start_trial()
    poses = [(0.0, 0.0), (0.25, 0.0), (0.25, 0.25), (0.0, 0.25), (0.05, 0.05), (0.3, 0.05), (0.6, 0.05)]
    sources, fb = [], None
    for px, py in poses:
        obs = Observation(x, 5.0, 0.0, odom=(px, py, 0.0))
        d = learner.observe(obs, fb).decision
        sources.append((d.source, d.reason))
        fb = Feedback(-0.2)
    # the situation is always module j's, but at the 5th step the robot is back where it started
    assert sources == [("network", "own")] * 4 + [("reflex", "loop_escape")] * 2 + [("network", "own")]


# ------------------------------------------------------------------ [ours]: hindsight shortcuts
STEP_M = NOMAD.step_m  # 10 inches


def _l_path(n: int = 8) -> np.ndarray:
    """n steps east, then n steps north: the positions at each step and at the end."""
    east = [(k * STEP_M, 0.0) for k in range(n + 1)]
    north = [(n * STEP_M, k * STEP_M) for k in range(1, n + 1)]
    return np.array(east + north)


def test_a_shortcut_cuts_the_corner_of_a_path_the_rangers_saw_free():
    points = _l_path()
    n = len(points) - 1
    free = np.full((n, 16), 10.0)
    dirs = shortcut_directions(points, np.zeros(n), free, STEP_M, 16, 1.0)
    # from the start, the end saves most: 16 steps for 2.87 m (11.3 steps), at 45 deg
    assert dirs[0] == pytest.approx(45.0)
    assert all(d is None for d in dirs[8:])  # the last leg is straight: nothing to save
    # directions are goal-relative: with the goal due north (90 deg), the same line is at -45 deg
    assert shortcut_directions(points, np.full(n, 90.0), free, STEP_M, 16, 1.0)[0] == pytest.approx(-45.0)
    # a horizon too short to reach round the corner saves too little
    assert shortcut_directions(points, np.zeros(n), free, STEP_M, 9, 1.0)[0] is None


def test_a_point_within_a_step_is_no_shortcut():
    # odometry that never moved (a body without encoders, a scripted test): every later point is here,
    # and a line to it has no direction
    points = np.zeros((9, 2))
    assert shortcut_directions(points, np.zeros(8), np.full((8, 16), 10.0), STEP_M, 16, 1.0) == [None] * 8


def test_a_shortcut_only_follows_a_line_the_rangers_saw_free_for_its_whole_length():
    points = _l_path()
    n = len(points) - 1
    free = np.full((n, 16), 10.0)
    free[:, 2] = 1.0  # an echo 1 m away along 45 deg: every line between 22.5 and 67.5 deg is blocked beyond it
    dirs = shortcut_directions(points, np.zeros(n), free, STEP_M, 16, 1.0)
    assert dirs[0] == pytest.approx(np.degrees(np.arctan2(3, 8)))  # the farthest point below 22.5 deg: (8, 3) steps


def _dog_leg_trial(rate: float) -> tuple[Learner, list[np.ndarray]]:
    """Two modules, one step east and one north to the goal: going straight (45 deg) would save 0.6 steps."""
    learner = Learner(dataclasses.replace(CFG, shortcut_rate=rate, shortcut_min_saving=0.5), np.random.default_rng(0))
    xs = [situation(5.0), situation(2.0)]
    for k, x in enumerate(xs):
        learner.net.new_module(0, -0.5)
        learner.net.add_exemplar(x, k)
    learner.start_trial()
    learner.observe(Observation(xs[0], 5.0, 0.0, odom=(0.0, 0.0, 0.0)))
    learner.observe(Observation(xs[1], 5.0, 0.0, odom=(STEP_M, 0.0, 0.0)), Feedback(-0.2))
    learner.observe(Observation(xs[1], 0.1, 0.0, odom=(STEP_M, STEP_M, 0.0)), Feedback(-0.2, goal_reached=True))
    return learner, xs


def _move_deg(learner: Learner, j: int, x: np.ndarray) -> float:
    cfg = learner.config
    return float(learner.net.pa[j] * cfg.direction_step_deg + learner.net.mu(j, learner.net.activations(x)) * cfg.s_max_deg)


def test_at_the_goal_a_module_turns_its_move_part_of_the_way_toward_the_shortcut():
    learner, xs = _dog_leg_trial(0.4)
    # module 0's move (0 deg before) turns 0.4 of the way to 45 deg: pa_j the nearest prototypical action,
    # mu the rest
    assert _move_deg(learner, 0, xs[0]) == pytest.approx(18.0)
    assert learner.net.pa[0] == 1
    assert _move_deg(learner, 1, xs[1]) == 0.0  # one step from the end: nothing to cut
    off, xs = _dog_leg_trial(0.0)
    assert _move_deg(off, 0, xs[0]) == 0.0


def test_a_shortcut_leaves_a_module_whose_fields_no_longer_contain_the_situation():
    learner, xs = _dog_leg_trial(0.0)
    far = situation(0.3)  # beside a wall everywhere: in no field of module 0
    assert learner.net.activations(far)[learner.net.members(0)].max() == 0.0
    learner._turn_toward(0, far, 90.0)
    assert learner.net.pa[0] == 0 and _move_deg(learner, 0, xs[0]) == 0.0


def test_a_shortcut_keeps_the_widened_body_off_what_the_rangers_saw_at_the_steps_it_replaces():
    points = _l_path()
    n = len(points) - 1
    free = np.full((n, 16), 10.0)
    half = NOMAD.radius_m + CFG.reflex.margin_m
    jamb = np.array([[5 * STEP_M, 2 * STEP_M]])  # seen from step 5 only, 0.54 m from the start's 45 deg line
    echoes = [np.zeros((0, 2))] * n
    echoes[5] = jamb
    assert shortcut_directions(points, np.zeros(n), free, STEP_M, 16, 1.0, echoes, half)[0] == pytest.approx(45.0)
    echoes[5] = np.array([[4 * STEP_M, 3 * STEP_M]])  # 0.18 m from it: the body would touch it
    assert not segment_clear(points[0], points[-1], echoes[5], half)
    dirs = shortcut_directions(points, np.zeros(n), free, STEP_M, 16, 1.0, echoes, half)
    assert dirs[0] is not None and dirs[0] < 45.0  # a nearer point of the path, on a line that clears it
    assert shortcut_directions(points, np.zeros(n), free, STEP_M, 16, 1.0)[0] == pytest.approx(45.0)  # unseen


# ------------------------------------------------------------------ [ours]: the echo memory and the guard
def test_an_echo_seen_from_one_pose_is_where_it_was_when_seen_from_another():
    ranges = np.full(16, 9.0)
    ranges[4] = 0.5  # 90 deg from a goal bearing of 30 deg: absolute 120 deg, 0.725 m from the centre
    points = echo_points(ranges, (1.0, 2.0), 30.0, range_cap_m=1.5)
    r = 0.5 + NOMAD.radius_m
    assert points == pytest.approx(np.array([[1.0 + r * np.cos(np.radians(120)), 2.0 + r * np.sin(np.radians(120))]]))
    # one step along the goal's bearing later, the echo lies 90 deg left of the goal, a step behind
    here = (1.0 + STEP_M * np.cos(np.radians(30)), 2.0 + STEP_M * np.sin(np.radians(30)))
    assert in_goal_frame(points, here, 30.0) == pytest.approx(np.array([[-STEP_M, r]]))
    # by default only the infrared's echoes are kept: a sonar echo lies on its beam's axis, wherever in
    # the beam the reflector was, and seen again from elsewhere it lands where nothing is
    assert len(echo_points(ranges, (1.0, 2.0), 30.0, CFG.reflex.echo_range_m)) == 1
    ranges[4] = 1.0
    assert len(echo_points(ranges, (1.0, 2.0), 30.0, CFG.reflex.echo_range_m)) == 0


def test_a_remembered_echo_blocks_the_directions_it_lies_on_which_this_steps_rays_see_free():
    ranges = np.full(16, 5.0)
    free = corridor_free(ranges, CFG.reflex.margin_m)
    jamb = np.array([[0.5, 0.2]])  # between the rays at 0 and 22.5 deg
    seen = corridor_free(ranges, CFG.reflex.margin_m, remembered=jamb)
    assert seen[0] < 0.5 < free[0] and seen[1] < 0.5 < free[1]
    assert seen[8] == free[8]  # behind the robot nothing changed


def test_the_reflexes_steer_off_a_jamb_a_step_ago_saw_that_this_step_misses():
    learner = Learner(CFG, np.random.default_rng(0))
    learner.start_trial()
    seen = np.full(16, 5.0)
    seen[0] = 0.5  # a step ago: a jamb 0.5 m ahead (goal due east)
    learner.observe(Observation(situation(seen), 5.0, 0.0, odom=(0.0, 0.0, 0.0)), act=False)
    out = learner.observe(Observation(situation(5.0), 5.0, 0.0, odom=(0.0, 0.0, 0.0)))
    assert out.decision.source == "reflex" and round(out.decision.direction_deg / 22.5) % 16 not in (15, 0, 1)
    fresh = Learner(CFG, np.random.default_rng(0))  # the same step with nothing remembered: straight on
    fresh.start_trial()
    assert fresh.observe(Observation(situation(5.0), 5.0, 0.0)).decision.direction_deg == 0.0


def test_a_network_move_into_a_remembered_echo_is_handed_to_the_reflexes():
    reflex = dataclasses.replace(HAND.reflex, echo_memory_steps=4, network_guard_m=0.25)
    learner, _net, x, _x_next, _j, _i = two_modules(dataclasses.replace(HAND, reflex=reflex))
    learner.start_trial()
    ahead = np.full(16, 5.0)
    ahead[0] = 0.1  # a step ago, an echo right ahead (the situation then is in no field)
    learner.observe(Observation(situation(ahead), 5.0, 0.0), act=False)
    out = learner.observe(Observation(x, 5.0, 0.0))  # j classifies x and would go straight (pa 0)
    assert out.decision.source == "reflex" and out.decision.reason == "near_echo" and out.grew
    assert round(out.decision.direction_deg / 22.5) % 16 not in (15, 0, 1)
    learner.start_trial()  # a new trial remembers nothing: j's move stands
    assert learner.observe(Observation(x, 5.0, 0.0)).decision.reason == "own"


# ------------------------------------------------------------------ invariants and determinism
def _random_walk(seed: int, steps: int = 60) -> Learner:
    learner = Learner(HAND, np.random.default_rng(seed))
    rng = np.random.default_rng(1000 + seed)
    for _trial in range(3):
        learner.start_trial()
        learner.observe(open_obs())
        for n in range(steps):
            ranges = rng.uniform(0.2, 6.0, 16)
            obs = Observation(situation(ranges), 5.0 - 0.05 * n, float(rng.uniform(-180, 180)))
            learner.observe(obs, Feedback(float(rng.uniform(-3, 0))))
        learner.end_trial()
    return learner


@given(st.integers(0, 1000))
@settings(max_examples=10, deadline=None)
def test_counts_stay_consistent_and_d_within_bounds(seed):
    learner = _random_walk(seed, steps=30)
    net = learner.net
    owner = net.owner
    assert np.all(owner < net.n_modules)
    assert learner.counts()["exemplars"] + learner.counts()["free_exemplars"] == net.n_exemplars
    assert np.all(net.d >= HAND.k_d - 1e-12) and np.all(net.d <= HAND.d_max + 1e-12)
    assert np.all(np.isfinite(net.w)) and np.all(np.isfinite(net.b))
    assert all(np.any(owner == j) for j in range(net.n_modules))  # no empty module


def test_same_seed_same_network():
    a, b = _random_walk(7), _random_walk(7)
    for key, value in a.net.state().items():
        np.testing.assert_array_equal(value, b.net.state()[key])
