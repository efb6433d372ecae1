"""The body in motion: synchro drive, turret, contacts and bumpers, retraction, odometry drift, determinism."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from services.robot import NOMAD, wrap_deg
from services.simulator.config import SimConfig
from services.simulator.core import Body, command_rejection, trial_seed, verdict_rejection
from services.simulator.world import load_world, parse_world

R = NOMAD.radius_m
CFG = SimConfig()


def _open_world(walls=(), posts=(), goal=(20.0, 0.0)) -> dict:
    return {"name": "open", "walls": list(walls), "posts": list(posts), "start": {"x": 0.0, "y": 0.0},
            "goal": {"x": goal[0], "y": goal[1]}}


WALL_AHEAD = {"a": [2.05, -30], "b": [2.05, 30], "thickness": 0.1}  # face at x = 2


def _body(world: dict, noise_scale: float = 0.0, seed: int = 1, **config) -> Body:
    return Body(parse_world(world), dataclasses.replace(CFG, **config), noise_scale=noise_scale, seed=seed)


@pytest.fixture(scope="module")
def tuning_body():
    body = Body(load_world("tuning_room"), noise_scale=1.0, seed=5)
    yield body
    body.close()


def test_a_free_step_translates_ten_inches_along_the_commanded_heading_in_sub_steps():
    body = _body(_open_world())
    outcome, subs, settled = body.step(30.0)
    assert [r.substep for r in subs] == list(range(1, 9))  # 8 sub-steps of 3.175 cm
    assert body.true_pose[:2] == pytest.approx((NOMAD.step_m * math.cos(math.pi / 6), NOMAD.step_m * 0.5))
    assert body.true_pose[2] == pytest.approx(30.0)
    assert outcome.travelled_m == pytest.approx(NOMAD.step_m) and outcome.path_m == pytest.approx(NOMAD.step_m)
    assert not (outcome.collision or outcome.stopped) and outcome.retracted_m == 0.0
    assert outcome.clearance_m == NOMAD.sonar_range_m[1]  # nothing within range anywhere
    assert settled.substep == 0 and not settled.bumpers.any()


def test_the_turret_keeps_sensor_zero_on_the_goal_as_dead_reckoning_estimates_it():
    body = _body(_open_world(goal=(3.0, 3.0)))
    body.reset((3.0, 3.0), (0.0, 0.0, 0.0))
    for heading in (0.0, 0.0, -90.0, 170.0):
        _, subs, settled = body.step(heading)
        for reading in [*subs, settled]:
            x, y, _ = reading.odom
            assert reading.turret_deg == pytest.approx(math.degrees(math.atan2(3.0 - y, 3.0 - x)))


def test_a_slow_turret_lags_behind_the_goal_bearing():
    body = _body(_open_world(goal=(0.0, 0.5)), turret_max_rate_dps=20.0)
    body.reset((0.0, 0.5), (-0.6, 0.0, 0.0))
    start_turret = body.scan().turret_deg
    _, subs, _ = body.step(0.0)
    dt = NOMAD.step_m / 8 / CFG.speed_mps
    steps = np.diff([start_turret] + [r.turret_deg for r in subs])
    assert np.all(np.abs(steps) <= 20.0 * dt + 1e-9)
    bearing = math.degrees(math.atan2(0.5 - subs[-1].odom[1], -subs[-1].odom[0]))
    assert abs(wrap_deg(bearing - subs[-1].turret_deg)) > 5.0  # still catching up


def test_a_collision_stops_the_translation_at_the_contact_and_presses_the_bumper_facing_it():
    body = _body(_open_world(walls=[WALL_AHEAD]))
    body.reset((20.0, 0.0), (1.6, 0.0, 0.0))
    outcome, subs, settled = body.step(0.0)
    assert outcome.collision and not outcome.stopped
    assert body.true_pose[0] == pytest.approx(2.0 - R, abs=1e-12)  # touching, not inside
    assert outcome.path_m == pytest.approx(2.0 - R - 1.6)
    assert len(subs) == 6  # 0.175 m = 5.5 sub-steps: the motion ended at the contact, in the 6th
    assert np.flatnonzero(subs[-1].bumpers).tolist() == [0] == np.flatnonzero(settled.bumpers).tolist()
    assert body.touching() == ["walls[0]"] and outcome.hit == ("walls[0]",)  # the truth says what was hit
    assert outcome.contact_deg == pytest.approx(0.0, abs=1e-9)  # felt dead ahead
    assert body.scene.closest_gap(*body.true_pose[:2]) == pytest.approx(0.0, abs=2e-3)  # pybullet agrees
    assert outcome.clearance_m == pytest.approx(0.0, abs=1e-9)  # the infrared touching the wall
    assert body.step(180.0)[0].contact_deg is None  # no contact, no direction


@pytest.mark.parametrize(("heading", "bumper"), [(30.0, 18), (-30.0, 2), (60.0, 17)])
def test_the_bumper_facing_an_oblique_contact_fires(heading, bumper):
    body = _body(_open_world(walls=[WALL_AHEAD]))
    body.reset((20.0, 0.0), (1.6, 0.0, 0.0))
    outcome, _, settled = body.step(heading, 1.0)
    assert outcome.collision
    # The contact is straight ahead in x, i.e. -heading relative to the base; bumper k is at 18 k.
    assert np.flatnonzero(settled.bumpers).tolist() == [bumper]
    assert outcome.contact_deg == pytest.approx(wrap_deg(18.0 * bumper))  # the step says where it was felt


def test_a_post_invisible_to_every_ranger_is_still_felt_by_the_bumpers():
    post = {"center": [1.0, 0.0], "radius": 0.035, "sonar_visible": False, "ir_visible": False}
    body = _body(_open_world(posts=[post]))
    body.reset((20.0, 0.0), (0.5, 0.0, 0.0))
    readings = [body.step(0.0)[0] for _ in range(2)]
    assert readings[-1].collision and body.touching() == ["posts[0]"]
    assert readings[-1].hit == ("posts[0]",)
    assert body.true_pose[0] == pytest.approx(1.0 - 0.035 - R, abs=1e-12)
    assert body.scan().bumpers[0]
    assert not body.world.seen_by_a_ranger("posts[0]")


def test_stop_and_retract_backs_up_and_the_retraction_stops_at_a_wall_behind():
    body = _body(_open_world(walls=[WALL_AHEAD]))
    body.reset((20.0, 0.0), (1.0, 0.0, 0.0))
    outcome, subs, settled = body.step(0.0, verdict=lambda r: 0.2 if r.substep == 3 else None)
    assert outcome.stopped and outcome.substeps == 3 and len(subs) == 3
    assert outcome.retracted_m == pytest.approx(0.2)
    assert body.true_pose[0] == pytest.approx(1.0 + 3 * NOMAD.step_m / 8 - 0.2)
    assert outcome.path_m == pytest.approx(3 * NOMAD.step_m / 8 + 0.2)
    behind = {"a": [0.45, -30], "b": [0.45, 30], "thickness": 0.1}  # face at x = 0.5
    body = _body(_open_world(walls=[WALL_AHEAD, behind]))
    body.reset((20.0, 0.0), (0.8, 0.0, 0.0))
    outcome, _, settled = body.step(0.0, verdict=lambda r: 1.0)
    assert body.true_pose[0] == pytest.approx(0.5 + R, abs=1e-12)
    assert outcome.retracted_m == pytest.approx(0.8 + NOMAD.step_m / 8 - 0.5 - R)
    assert settled.bumpers[10]  # the bumper at the back (180 degrees) touches the wall behind


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(x=st.floats(0.6, 6.4), y=st.floats(0.6, 4.4), headings=st.lists(st.floats(-180, 180), min_size=1, max_size=6))
def test_the_body_never_penetrates_an_obstacle(tuning_body, x, y, headings):
    gap, _ = tuning_body.contact.clearance(np.array([x, y]))
    if gap < 0:
        return
    tuning_body.reset((6.2, 0.9), (x, y, 0.0))
    for heading in headings:
        tuning_body.step(heading, 0.6, verdict=lambda r: 0.1 if r.bumpers.any() else None)
        assert tuning_body.contact.clearance(np.array(tuning_body.true_pose[:2]))[0] >= -1e-9


def test_odometry_drifts_within_its_configured_bounds():
    body = _body(_open_world(goal=(50.0, 0.0)), noise_scale=1.0, seed=11)
    heading_bound = 0.0
    previous_odom, previous_truth = np.array(body.odom_pose), np.array(body.true_pose)
    rng = np.random.default_rng(0)
    for _ in range(40):
        heading = float(rng.uniform(-60, 60))
        turn = abs(wrap_deg(heading - body.odom_pose[2]))
        heading_bound += turn * CFG.odom_steer_error + CFG.odom_heading_error_deg
        _outcome, _, _ = body.step(heading)
        odom, truth = np.array(body.odom_pose), np.array(body.true_pose)
        true_len = np.linalg.norm(truth[:2] - previous_truth[:2])
        odom_len = np.linalg.norm(odom[:2] - previous_odom[:2])
        assert abs(odom_len - true_len) <= CFG.odom_scale_error * true_len + 1e-12
        assert odom[2] == pytest.approx(heading)  # the odometry believes the commanded heading
        assert abs(wrap_deg(truth[2] - odom[2])) <= heading_bound + 1e-9
        previous_odom, previous_truth = odom, truth
    assert np.linalg.norm(odom[:2] - truth[:2]) > 0.01  # it does drift
    exact = _body(_open_world(goal=(50.0, 0.0)), noise_scale=0.0)
    for _ in range(10):
        exact.step(20.0)
    assert exact.odom_pose == pytest.approx(exact.true_pose, abs=1e-12)


def test_a_localised_body_errs_but_its_odometry_reports_the_true_pose_or_heading():
    world = _open_world(goal=(50.0, 0.0))
    localised = _body(world, noise_scale=1.0, seed=11, localiser="pose")
    compass = _body(world, noise_scale=1.0, seed=11, localiser="heading")
    exact = _body(world, noise_scale=0.0)
    for heading in (20.0, -40.0, 10.0, 60.0, 0.0, -15.0):
        for body in (localised, compass, exact):
            body.step(heading)
        assert localised.odom_pose == pytest.approx(localised.true_pose, abs=1e-12)
        assert compass.odom_pose[2] == pytest.approx(compass.true_pose[2], abs=1e-12)
    assert np.linalg.norm(np.subtract(localised.true_pose[:2], exact.true_pose[:2])) > 1e-4  # the body still errs
    assert localised.odom_pose[2] != pytest.approx(-15.0, abs=1e-3)  # and the odometry knows how far it turned
    assert np.linalg.norm(np.subtract(compass.odom_pose[:2], compass.true_pose[:2])) > 1e-4  # the encoders' error
    with pytest.raises(ValueError, match="localiser"):
        SimConfig(localiser="gps")


def _run(seed: int) -> tuple[list, list]:
    body = Body(load_world("office_corridor"), seed=seed)
    scans, poses = [], []
    for heading in (45.0, 45.0, 80.0, 10.0, -100.0, 45.0):
        _outcome, subs, settled = body.step(heading, verdict=lambda r: 0.1 if r.bumpers.any() else None)
        scans += [np.concatenate([r.sonar_m, r.ir_m, r.bumpers, r.odom, [r.turret_deg]]) for r in [*subs, settled]]
        poses.append(body.true_pose)
    body.close()
    return scans, poses


def test_the_same_seed_and_commands_give_bit_identical_scans_and_poses():
    scans_a, poses_a = _run(7)
    scans_b, poses_b = _run(7)
    assert poses_a == poses_b
    assert all(np.array_equal(a, b) for a, b in zip(scans_a, scans_b, strict=True))
    scans_c, _ = _run(8)
    assert not all(np.array_equal(a, b) for a, b in zip(scans_a, scans_c, strict=False))


def test_a_reset_seed_replays_the_noise_and_a_missing_seed_depends_only_on_the_trial():
    body = Body(load_world("office_corridor"), seed=0)
    first = body.reset((8.6, 4.9), seed=3).sonar_m
    body.step(45.0)
    assert np.array_equal(body.reset((8.6, 4.9), seed=3).sonar_m, first)
    assert trial_seed(0, 4) == trial_seed(0, 4) != trial_seed(0, 5) != trial_seed(1, 4)


def test_a_reset_pose_overlapping_an_obstacle_is_refused():
    body = Body(load_world("office_corridor"))
    with pytest.raises(ValueError, match="overlaps walls"):
        body.reset((8.6, 4.9), (0.1, 1.0, 0.0))


def test_the_body_executes_only_the_command_it_expects_and_only_this_motions_verdicts():
    assert command_rejection(None, 0, 1, 0) == "no_reset"
    assert command_rejection(2, 5, 1, 5) == "other_trial"
    assert command_rejection(2, 5, 2, 4) == "duplicate"
    assert command_rejection(2, 5, 2, 6) == "wrong_step"
    assert command_rejection(2, 5, 2, 5) is None
    assert verdict_rejection(2, 5, {1, 2}, 3, 2, 5, 3) is None
    assert verdict_rejection(2, 5, {1, 2}, 3, 2, 5, 2) == "duplicate"
    assert verdict_rejection(2, 5, {1, 2}, 3, 2, 5, 4) == "wrong_substep"
    assert verdict_rejection(2, 5, set(), 3, 2, 4, 1) == "wrong_step"
    assert verdict_rejection(2, 5, set(), 3, 1, 5, 1) == "other_trial"


def test_simulator_settings_are_overridden_from_service_options_extra():
    cfg = SimConfig.from_extra({"sim.turret_max_rate_dps": "30", "sim.sonar_cone_rays": "3",
                                "sensing.other": "ignored"})
    assert cfg.turret_max_rate_dps == 30.0 and cfg.sonar_cone_rays == 3
    assert SimConfig.from_extra({"sim.turret_max_rate_dps": "none"}).turret_max_rate_dps is None
    with pytest.raises(ValueError, match="unknown simulator setting"):
        SimConfig.from_extra({"sim.no_such_field": "1"})
