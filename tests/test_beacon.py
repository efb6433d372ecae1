"""The goal beacon (section VIII): the body's sensor, sensing's correction of the goal, a run with it."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest

from schemas import N_BUMPERS, BeaconReading, Header, Point2D, Pose2D, Scan, Situation, TrialControl
from services.local_robot import LocalRobot, run_learning_trial
from services.options import ServiceOptions
from services.sensing.core import SensingCore, beacon_goal
from services.simulator.beacon import BeaconNoise, beacon_range, in_line_of_sight, sight
from services.simulator.config import SimConfig
from services.simulator.core import Body
from services.simulator.world import load_world, parse_world, primitives
from teseo.analysis.run_folder import read_jsonl
from teseo.experiment.plan import ExperimentConfig, run

EXACT = BeaconNoise(bearing_deg=0.0, range_fraction=0.0, miss_p=0.0)
ROOM = {"name": "beacon_room",
        "walls": [{"a": [0, 0], "b": [6, 0]}, {"a": [6, 0], "b": [6, 4]}, {"a": [6, 4], "b": [0, 4]},
                  {"a": [0, 4], "b": [0, 0]}],
        "posts": [{"center": [3.0, 2.0], "radius": 0.035, "sonar_visible": False, "ir_visible": False}],
        "start": {"x": 1.0, "y": 2.0}, "goal": {"x": 5.0, "y": 2.0}, "beacon": {"range_m": 4.5}}


def test_an_invisible_post_occludes_the_beacon_though_no_ranger_sees_it():
    prims = primitives(parse_world(ROOM))
    assert not in_line_of_sight(prims, (1.0, 2.0), (5.0, 2.0))  # the post is on the line
    assert in_line_of_sight(prims, (1.0, 1.0), (5.0, 2.0))
    assert not in_line_of_sight(prims, (1.0, 1.0), (7.0, 1.0))  # through the east wall


def test_a_sighting_gives_the_bearing_from_the_heading_and_the_range_within_range_only():
    prims, rng = primitives(parse_world(ROOM)), np.random.default_rng(0)
    seen = sight(prims, (4.0, 1.0, 90.0), (5.0, 2.0), 4.5, EXACT, rng)
    assert seen.detected and seen.bearing_deg == pytest.approx(-45.0) and seen.range_m == pytest.approx(math.sqrt(2))
    assert not sight(prims, (0.4, 3.6, 0.0), (5.0, 2.0), 4.5, EXACT, rng).detected  # 4.9 m: out of range
    assert not sight(prims, (4.0, 1.0, 0.0), (5.0, 2.0), 4.5, BeaconNoise(0, 0, miss_p=1.0), rng).detected
    bearing_only = BeaconNoise(0.0, 0.0, 0.0, measures_range=False)
    assert sight(prims, (4.0, 1.0, 0.0), (5.0, 2.0), 4.5, bearing_only, rng).range_m is None


def test_the_world_says_whether_the_goal_is_a_beacon_unless_the_configuration_does():
    world, office = parse_world(ROOM), load_world("office_corridor")
    assert beacon_range(world, None) == 4.5 and beacon_range(world, 0.0) is None and beacon_range(world, 3.0) == 4.5
    assert beacon_range(office, None) is None and beacon_range(office, 3.0) == 3.0
    assert SimConfig().beacon_range_m == 5.0  # on by default (docs/simulator.md)


def test_a_beacon_leaves_the_rangers_and_the_odometry_noise_as_they_were():
    world = load_world("office_corridor")
    plain, lit = Body(world, SimConfig(beacon_range_m=0.0), seed=5), Body(world, SimConfig(beacon_range_m=8.0), seed=5)
    try:
        for heading in (0.0, 45.0, 60.0):
            for body in (plain, lit):
                body.begin(heading, 0.254)
                while not body.motion_done:
                    body.substep()
                body.finish()
                if body is lit:
                    body.beacon()
            a, b = plain.scan(), lit.scan()
            assert np.array_equal(a.sonar_m, b.sonar_m) and a.odom == b.odom
        assert plain.beacon() is None and lit.beacon() is not None
    finally:
        plain.close()
        lit.close()


# -- sensing --------------------------------------------------------------------------------------

def _scan(step: int, x: float = 0.0, y: float = 0.0, theta: float = 0.0) -> Scan:
    return Scan(header=Header(robot="r1", trial=1, step=step), phase="settled", sonar_m=[3.0] * 16,
                ir_m=[0.6] * 16, bumpers=[False] * N_BUMPERS, odom=Pose2D(x=x, y=y, theta_deg=theta),
                turret_deg=0.0)


def _reading(step: int, detected: bool = True, bearing: float = 90.0, range_m: float | None = 2.0):
    return BeaconReading(header=Header(robot="r1", trial=1, step=step), detected=detected, bearing_deg=bearing,
                         range_m=range_m)


def _sensing(beacon: bool = True) -> SensingCore:
    core = SensingCore()
    core.on_trial(TrialControl(header=Header(robot="r1", trial=1, step=0), event="start",
                               goal=Point2D(x=5.0, y=0.0), goal_tolerance_m=0.3, max_steps=50, beacon=beacon))
    return core


def test_sensing_waits_for_the_beacon_reading_in_either_order_and_moves_the_goal_where_it_is_seen():
    core = _sensing()
    assert core.on_scan(_scan(0)) is None  # the reading is due
    sit = core.on_beacon(_reading(0))  # the goal 2 m to the left of the robot's heading
    assert isinstance(sit, Situation)
    assert sit.goal_distance_m == pytest.approx(2.0) and sit.goal_bearing_deg == pytest.approx(90.0)
    assert core.on_beacon(_reading(1, detected=False)) is None  # the reading first, then its scan
    sit = core.on_scan(_scan(1, x=1.0))  # not seen: dead reckoning from the corrected goal
    assert (core.goal.x, core.goal.y) == pytest.approx((0.0, 2.0)) and sit.goal_distance_m == pytest.approx(math.sqrt(5))
    assert core.on_beacon(_reading(1)).kind == "duplicate"


def test_without_a_beacon_sensing_codes_each_scan_at_once():  # the paper's first experiments
    core = _sensing(beacon=False)
    assert isinstance(core.on_scan(_scan(0)), Situation)


def test_a_bearing_only_reading_keeps_the_dead_reckoned_distance():
    goal = beacon_goal(Pose2D(x=0.0, y=0.0, theta_deg=0.0), _reading(0, bearing=90.0, range_m=None),
                       Point2D(x=3.0, y=0.0))
    assert (goal.x, goal.y) == pytest.approx((0.0, 3.0))


# -- with the robot -------------------------------------------------------------------------------

def test_with_a_beacon_the_robot_ends_where_the_goal_truly_is():
    robot = LocalRobot("office_corridor", seed=3, sim=SimConfig(beacon_range_m=5.0))
    from services.learner.core import Learner

    learner = Learner(rng=np.random.default_rng(3))
    try:
        rows = [run_learning_trial(robot, learner, trial, 400, 3) for trial in (1, 2)]
    finally:
        robot.close()
    assert all(r["reached"] and not r["false_arrival"] for r in rows)
    assert all(r["final_goal_distance_m"] <= 0.3 for r in rows)


def test_a_run_with_the_beacon_goes_over_zenoh_without_a_stall(tmp_path):
    out = tmp_path / "beacon"
    options = ServiceOptions(seed=1, extra={"sim.beacon_range_m": "5.0"})
    result = run(ExperimentConfig(options=options, trials=1, max_steps=12, out=str(out), inproc=True),
                 out=io.StringIO(), err=io.StringIO())
    (trial,) = read_jsonl(out / "trials.jsonl")
    assert result.aborted == 0 and trial["steps"] == 12 and trial["reason"] == "step_limit"
