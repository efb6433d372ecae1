"""The body's rules alone (services/simulator/contract.py), the flat ranger geometry, and the wall spot the
conformance suite puts a body at (docs/hardware-bridge.md)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from services.simulator.contract import (
    RESENT_TOPICS,
    command_rejection,
    leftover_verdict_rejection,
    reset_rejection,
    substep_count,
    trial_duplicate,
    verdict_rejection,
)
from services.simulator.geometry import ray_distances, visibility
from services.simulator.world import load_world, parse_world, primitives
from teseo.tools.body_conformance import expected_ranges, wall_spot


def test_importing_the_contract_or_the_reference_bridge_loads_no_pybullet(subprocess_env):
    code = ("import sys; import services.simulator.contract, examples.bridge_skeleton; "
            "print('pybullet' in sys.modules, 'services.simulator.core' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], check=True, env=subprocess_env, capture_output=True,
                          text=True, timeout=60)
    assert done.stdout.split() == ["False", "False"]


def test_the_simulator_takes_its_rules_from_the_contract():
    from services.simulator import core, node

    assert core.command_rejection is command_rejection and node.verdict_rejection is verdict_rejection
    assert node.reset_rejection is reset_rejection


@pytest.mark.parametrize(("active", "expected", "trial", "step", "kind"), [
    (None, 0, 1, 0, "no_reset"), (2, 3, 1, 3, "other_trial"), (2, 3, 2, 2, "duplicate"),
    (2, 3, 2, 4, "wrong_step"), (2, 3, 2, 3, None)])
def test_command_rejection_names_each_kind(active, expected, trial, step, kind):
    assert command_rejection(active, expected, trial, step) == kind


def test_a_verdict_left_over_from_an_earlier_motion_is_wrong_step_never_early():
    assert leftover_verdict_rejection(1, 4, 1, 3, 2) == "wrong_step"
    assert leftover_verdict_rejection(1, 4, 0, 4, 1) == "other_trial"
    assert leftover_verdict_rejection(1, 4, 1, 4, 1) == "wrong_substep"  # this motion's, before any scan
    assert verdict_rejection(1, 4, {1}, 2, 1, 4, 1) == "duplicate"
    assert verdict_rejection(1, 4, {1}, 2, 1, 4, 3) == "wrong_substep"
    assert verdict_rejection(1, 4, {1}, 2, 1, 4, 2) is None


def test_reset_rules_and_the_repeated_start():
    assert reset_rejection(3, 0, 3) is None and reset_rejection(3, 1, 3) and reset_rejection(3, 0, 2)
    assert trial_duplicate(3, 2, 3) and not trial_duplicate(3, 3, 3) and not trial_duplicate(3, 2, 4)
    assert RESENT_TOPICS[0] == "body/step" and RESENT_TOPICS[-1] == "body/scan"  # the settled scan last
    assert "sim/truth" not in RESENT_TOPICS


def test_substep_count_is_the_simulators():
    assert substep_count(0.254) == 8 and substep_count(0.0325) == 1 and substep_count(0.0326) == 2


HALL = {"name": "box_hall", "walls": [{"a": [0, 0], "b": [4, 0]}, {"a": [4, 0], "b": [4, 2]},
                                      {"a": [4, 2], "b": [0, 2]}, {"a": [0, 2], "b": [0, 0]}],
        "posts": [{"center": [3.0, 1.0], "radius": 0.1, "ir_visible": False}],
        "start": {"x": 1.0, "y": 1.0}, "goal": {"x": 3.5, "y": 1.5}}


def test_ray_distances_meet_edges_and_posts_and_respect_visibility():
    world = parse_world(HALL)
    prims = primitives(world)
    origins = np.array([[1.0, 1.0]] * 3)
    dirs = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]])
    sonar = ray_distances(prims, visibility(world, "sonar"), origins, dirs, 6.5)
    ir = ray_distances(prims, visibility(world, "ir"), origins, dirs, 6.5)
    assert sonar == pytest.approx([1.9, 0.95, 0.95])  # the post's face at x = 2.9; walls 0.05 thick each side
    assert ir == pytest.approx([2.95, 0.95, 0.95])  # the infrared does not see that post
    assert np.isinf(ray_distances(prims, visibility(world, "ir"), origins, dirs, 0.5)).all()


def test_the_wall_spot_faces_a_wall_square_on_at_the_gap():
    world = load_world("office_corridor")
    x, y, heading = wall_spot(world, 0.2, 0.225)
    assert (x, y, heading) == pytest.approx((0.8, 0.475, -90.0))  # the south wall, as near the start as the west
    ahead = expected_ranges(world, (x, y), heading, 0.225)
    assert ahead["ir"][0] == pytest.approx(0.2) and ahead["sonar"][0] == pytest.approx(0.2)
    assert ahead["ir"][12] == pytest.approx(0.8 - 0.05 - 0.225)  # sensor 12 looks west, at the west wall
    assert ahead["ir"][4] == pytest.approx(5.0 - 0.05 - 0.8 - 0.225)  # sensor 4 east, across the office
