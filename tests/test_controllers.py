"""The baseline controllers' decisions on hand-built situations, and VFH+'s histogram and valley logic."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from schemas import Header, Pose2D, Reinforcement, Situation
from services.controllers import make_controller
from services.controllers.apf import ApfConfig, ApfController, total_force
from services.controllers.controller import free_ranges
from services.controllers.reflex_baseline import ReflexController
from services.controllers.vfh import (
    VfhConfig,
    VfhController,
    binary_histogram,
    candidates,
    cost,
    enlargement_deg,
    masked_histogram,
    primary_histogram,
    sector_angles,
    valleys,
)
from services.learner.config import LearnerConfig
from services.learner.core import Learner, Observation
from services.sensing.core import code_ir, code_sonar, goal_units

FAR = 6.5
NAMES = ("reflexes", "apf", "vfh")


def situation(ranges, *, bearing=0.0, travel=0.0, distance=5.0, step=0) -> Situation:
    """A situation whose decoded free ranges are ``ranges`` (16 goal-relative directions)."""
    r = np.asarray(ranges, dtype=float)
    x = np.concatenate([code_ir(r), code_sonar(r), goal_units(distance)])
    return Situation(header=Header(robot="r1", trial=1, step=step), x=[float(v) for v in x],
                     goal_distance_m=distance, goal_bearing_deg=bearing,
                     odom=Pose2D(x=0.0, y=0.0, theta_deg=float((bearing + travel + 180) % 360 - 180)))


def ranges_with(near: dict[int, float]) -> list[float]:
    r = [FAR] * 16
    for i, v in near.items():
        r[i % 16] = v
    return r


def reinforcement(collision=False, step=0) -> Reinforcement:
    return Reinforcement(header=Header(robot="r1", trial=1, step=step), z=-3.0 if collision else -0.2,
                         components={}, goal_reached=False, collision=collision, goal_distance_m=5.0)


def test_hand_built_situations_decode_to_the_ranges_they_were_built_from():
    r = ranges_with({0: 0.3, 3: 1.2, 8: 2.5})
    assert free_ranges(situation(r)) == pytest.approx(r, abs=1e-6)


@pytest.mark.parametrize("name", NAMES)
def test_goal_ahead_and_free_means_straight_to_the_goal(name):
    assert make_controller(name).decide(situation([FAR] * 16)) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("name", NAMES)
def test_obstacle_ahead_turns_away_from_it(name):
    ctl = make_controller(name)
    out = ctl.decide(situation(ranges_with({15: 0.15, 0: 0.12, 1: 0.15})))
    assert abs(out) >= 30.0


@pytest.mark.parametrize("name", ("apf", "vfh"))
def test_obstacle_ahead_left_turns_right(name):
    out = make_controller(name).decide(situation(ranges_with({0: 0.6, 1: 0.35, 2: 0.35, 3: 0.5})))
    assert -120.0 < out < 0.0


def test_reflex_baseline_decides_like_teseo_on_an_unexperienced_situation():
    """TESEO's first step (empty network) is a reflex: the baseline must choose the same direction."""
    r = ranges_with({0: 0.3, 1: 0.4, 15: 0.5, 14: 0.7})
    s = situation(r, travel=22.5)
    teseo = Learner(LearnerConfig(), np.random.default_rng(0))
    teseo.start_trial("learn")
    first = teseo.observe(Observation.from_situation(s)).decision
    assert first.source == "reflex"
    ctl = ReflexController()
    assert ctl.decide(s) == pytest.approx(first.direction_deg)
    assert ctl.event_source == "reflex"


def test_reflex_baseline_never_grows_a_network():
    ctl = ReflexController()
    for n, front in enumerate(np.linspace(0.2, 3.0, 12)):
        ctl.decide(situation(ranges_with({0: front, 5: 0.4}), step=n), reinforcement(step=n - 1) if n else None)
    assert ctl.core.counts()["modules"] == 0 and ctl.core.counts()["exemplars"] == 0


def test_reflexes_after_a_collision_avoid_the_direction_that_collided():
    ctl = ReflexController()
    s = situation([FAR] * 16)
    assert ctl.decide(s) == 0.0  # the door post is invisible: the rangers say "free"
    after = ctl.decide(s, reinforcement(collision=True))
    assert abs(after) > 22.5  # the bumpers felt it: not straight on again
    ctl.reset()
    assert ctl.decide(s, reinforcement(collision=True)) == 0.0  # a new trial has no memory


def test_apf_total_force_is_attraction_minus_khatib_repulsion():
    cfg = ApfConfig(eta=0.1, rho_0_m=1.0)
    f = total_force(np.array(ranges_with({0: 0.5})), cfg)
    assert f == pytest.approx([1.0 - 0.1 * (1 / 0.5 - 1) / 0.25, 0.0])
    assert total_force(np.array(ranges_with({4: 1.0})), cfg) == pytest.approx([1.0, 0.0])  # at rho_0: none


def test_apf_is_trapped_in_a_dead_end_facing_the_goal():
    """Khatib's known failure: in a symmetric dead end the lateral forces cancel and the field only ever
    says "forward" or "back" along the goal line, so the robot oscillates and never goes round."""
    ctl = ApfController()
    sides = {3: 0.35, 4: 0.3, 5: 0.35, 11: 0.35, 12: 0.3, 13: 0.35}
    outs = [abs(ctl.decide(situation(ranges_with({**sides, 15: d + 0.1, 0: d, 1: d + 0.1}))))
            for d in np.linspace(0.1, 1.5, 29)]
    assert set(np.round(outs, 6)) <= {0.0, 180.0}
    assert outs[0] == 180.0 and outs[-1] == 0.0  # pushed back when near, pulled in when far: a trap


def test_vfh_primary_histogram_enlarges_each_reading_by_robot_radius_and_safety():
    cfg = VfhConfig(window_m=1.5, beam_half_deg=0.0)
    h = primary_histogram(np.array(ranges_with({0: 0.5})), cfg)
    gamma = math.degrees(math.asin((cfg.robot_radius_m + cfg.safety_m) / (0.5 + cfg.robot_radius_m)))
    assert enlargement_deg(np.array([0.5]), cfg)[0] == pytest.approx(gamma)
    off = (sector_angles(cfg) + 180) % 360 - 180
    covered = np.abs(off) <= gamma
    assert h[covered] == pytest.approx(1 - (0.5 / 1.5) ** 2)
    assert np.all(h[~covered] == 0.0)
    assert enlargement_deg(np.array([0.0]), cfg)[0] == pytest.approx(90.0)  # touching: half the circle


def test_vfh_binary_histogram_keeps_its_state_between_the_thresholds():
    cfg = VfhConfig(tau_low=0.3, tau_high=0.6)
    primary = np.array([0.1, 0.4, 0.4, 0.7] + [0.0] * 68)
    first = binary_histogram(primary, None, cfg)
    assert first[:4].tolist() == [False, False, False, True]
    previous = np.zeros(72, dtype=bool)
    previous[1] = True
    again = binary_histogram(primary, previous, cfg)
    assert again[:4].tolist() == [False, True, False, True]


def test_vfh_hysteresis_memory_turns_with_the_goal_bearing():
    ctl = VfhController(VfhConfig(tau_low=0.0, tau_high=1.0))  # every sector keeps its memory
    ctl.previous_blocked = np.zeros(72, dtype=bool)
    ctl.previous_blocked[9] = True  # 45 deg left of the goal, when the goal bore 0 deg
    ctl.previous_bearing = 0.0
    assert np.flatnonzero(ctl._memory(45.0)).tolist() == [0]  # the goal now bears 45: that sector is ahead


def test_vfh_valleys_wrap_round_and_candidates_follow_the_paper():
    blocked = np.ones(72, dtype=bool)
    blocked[[70, 71, 0, 1, 2]] = False  # narrow, across sector 0
    blocked[20:50] = False  # wide (30 sectors)
    runs = valleys(blocked)
    assert sorted(runs) == [(20, 30), (70, 5)]
    c = candidates(runs, target=0.0, n=72, s_max=16)
    assert c[0] == pytest.approx(0.0) or 0.0 in c  # the narrow valley's centre is sector 0
    assert {28.0, 41.0} <= set(c)  # 8 sectors inside each border of the wide valley
    assert valleys(np.zeros(8, dtype=bool)) == [(0, 8)] and valleys(np.ones(8, dtype=bool)) == []
    assert candidates([(60, 30)], target=0.0, n=72, s_max=16) == [68.0, 9.0, 0.0]  # target inside: taken


def test_vfh_cost_prefers_the_target_then_the_heading():
    cfg = VfhConfig()
    assert cost(0.0, 0.0, 0.0, 0.0, 72, cfg) == 0.0
    assert cost(10.0, 0.0, 10.0, 10.0, 72, cfg) == pytest.approx(50.0)
    assert cost(62.0, 0.0, 0.0, 0.0, 72, cfg) == pytest.approx(10 * (5 + 2 + 2))  # wraps round
    with pytest.raises(ValueError):
        VfhConfig(mu1=3.0, mu2=2.0, mu3=2.0)


def test_vfh_trajectory_mask_blocks_what_a_turning_circle_cannot_pass():
    cfg = VfhConfig(turn_radius_m=0.5)
    free = np.zeros(72, dtype=bool)
    ranges = np.array(ranges_with({12: 0.05}))  # touching, 90 deg to the right of a robot heading 0
    masked = masked_histogram(free, ranges, 0.0, cfg)
    off = (sector_angles(cfg) + 180) % 360 - 180
    assert masked[(off < -90.0)].all() and not masked[(off > -90.0)].any()
    assert not masked_histogram(free, ranges, 0.0, VfhConfig()).any()  # turns in place: no mask


def test_vfh_with_everything_blocked_takes_the_least_dense_direction():
    r = [0.3] * 16
    r[7] = r[8] = r[9] = 1.0  # behind, less near, but still above tau_high
    ctl = VfhController(VfhConfig(window_m=1.5, tau_low=0.3, tau_high=0.5, beam_half_deg=0.0))
    assert abs(ctl.decide(situation(r))) == pytest.approx(180.0, abs=12)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0.0, FAR), min_size=16, max_size=16), st.floats(-180, 179.9), st.floats(-180, 179.9))
def test_every_controller_is_deterministic_and_answers_a_valid_direction(ranges, bearing, travel):
    for name in NAMES:
        a, b = make_controller(name), make_controller(name)
        s = situation(ranges, bearing=bearing, travel=travel)
        out = a.decide(s)
        assert -180.0 <= out <= 180.0 and math.isfinite(out)
        assert b.decide(s) == out


def test_unknown_controller_is_refused():
    with pytest.raises(ValueError, match="baselines"):
        make_controller("teseo")
