"""The training suite (services/simulator/suites.py) and ``teseo worlds``: the table, the JSON."""

from __future__ import annotations

import itertools
import json
import math

import pytest
from shapely.geometry import LineString

from services.robot import NOMAD
from services.simulator.listing import oracle_main, worlds_main
from services.simulator.oracle import inflated_obstacles, inflation_radius, oracle_length_m, straight_length_m
from services.simulator.suites import OFFICE_WORLDS, SUITES, TRAINING_SUITE, suite_of
from services.simulator.world import bundled_worlds, load_world
from teseo.cli import main


@pytest.fixture(scope="module")
def listed() -> list[dict]:
    return worlds_main()


def test_the_training_suite_has_eight_bundled_worlds_apart_from_the_office_ones():
    assert len(TRAINING_SUITE) >= 8
    assert len(set(TRAINING_SUITE)) == len(TRAINING_SUITE)
    assert set(TRAINING_SUITE) <= set(bundled_worlds())
    assert not set(TRAINING_SUITE) & set(OFFICE_WORLDS)
    for a, b in itertools.combinations(SUITES.values(), 2):
        assert not set(a) & set(b)  # a world is in one suite at most


@pytest.mark.parametrize("name", TRAINING_SUITE)
def test_every_suite_world_loads_is_solvable_and_needs_more_than_the_straight_line(name):
    world = load_world(name)
    assert world.name == name and world.description
    oracle, straight = oracle_length_m(world), straight_length_m(world)
    print(f"{name}: straight {straight:.2f} m, oracle {oracle:.2f} m")
    assert 6.0 <= oracle <= 20.0  # 24-79 steps of 10 inches: fast trials within the 400-step limit
    # every challenge stands on the straight line: it runs into what the robot must get round
    assert inflated_obstacles(world).intersects(LineString([(world.start.x, world.start.y),
                                                            (world.goal.x, world.goal.y)]))


@pytest.mark.parametrize("name", TRAINING_SUITE)
def test_every_doorway_of_a_suite_world_lets_the_robot_and_its_safety_margin_through(name):
    posts = [p for p in load_world(name).posts if not (p.sonar_visible or p.ir_visible)]
    assert len(posts) % 2 == 0  # door-frame posts come in pairs, one pair per doorway, listed together
    for a, b in zip(posts[0::2], posts[1::2], strict=False):
        assert math.dist(a.center, b.center) < 1.1
        assert math.dist(a.center, b.center) - a.radius - b.radius >= 2 * inflation_radius()


def test_the_doors_are_office_corridors_with_invisible_posts_and_specular_jambs():
    for name in ("side_door", "go_south", "office_block", "narrow_doorway", "alcove_dead_end"):
        world = load_world(name)
        posts = [p for p in world.posts if not (p.sonar_visible or p.ir_visible)]
        assert posts and all(p.radius == pytest.approx(0.035) for p in posts), name
        assert any(w.specular for w in world.walls), name
    office_block = load_world("office_block")
    assert sum(1 for p in office_block.posts if not p.sonar_visible) == 16  # eight offices, every door open
    narrow = load_world("narrow_doorway")
    a, b = narrow.posts
    free = math.dist(a.center, b.center) - a.radius - b.radius
    assert 2 * inflation_radius() <= free < 0.78  # narrower than office_corridor's 0.78 m, still passable
    assert free > 2 * NOMAD.radius_m


def test_the_detour_worlds_are_long_detours():
    for name, at_least in (("side_door", 3.0), ("go_south", 4.0), ("alcove_dead_end", 1.3)):
        world = load_world(name)
        assert oracle_length_m(world) >= at_least * straight_length_m(world), name


def test_worlds_main_lists_every_bundled_world_with_its_suite_and_lengths(listed):
    assert [row["name"] for row in listed] == bundled_worlds()
    for row in listed:
        assert {"name", "path", "description", "suite", "straight_length_m", "oracle_length_m"} <= set(row)
        assert row["suite"] == suite_of(row["name"])
        assert row["oracle_length_m"] == oracle_main(row["name"])["oracle_length_m"]
    assert {row["name"] for row in listed if row["suite"] == "training"} == set(TRAINING_SUITE)


def test_teseo_worlds_prints_an_aligned_table_and_json_with_json(capsys, listed):
    assert main(["worlds"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:6] == ["world", "suite", "straight", "m", "oracle", "m"]
    assert len(lines) == 1 + len(listed)
    oracle_end = lines[0].index("oracle m") + len("oracle m")
    for line, row in zip(lines[1:], listed, strict=False):
        assert line.split()[0] == row["name"]
        assert line.split()[1] == (row["suite"] or "-")
        assert line[:oracle_end].endswith(f"{row['oracle_length_m']:.2f}")  # right-aligned under its header
    assert main(["worlds", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == listed
