"""World files: bundled worlds load, invalid ones fail with the field named, the office's numbers hold."""

from __future__ import annotations

import json

import pytest

from services.simulator.listing import oracle_main, worlds_main
from services.simulator.oracle import oracle_length_m, straight_length_m
from services.simulator.world import WorldError, bundled_worlds, load_world, parse_world


def _room(**changes) -> dict:
    world = {
        "name": "room",
        "walls": [{"a": [0, 0], "b": [4, 0]}, {"a": [4, 0], "b": [4, 3]}, {"a": [4, 3], "b": [0, 3]},
                  {"a": [0, 3], "b": [0, 0]}],
        "posts": [{"center": [2.0, 1.5], "radius": 0.05}],
        "boxes": [{"center": [3.0, 2.2], "size": [0.4, 0.4], "yaw_deg": 30}],
        "start": {"x": 0.8, "y": 0.8, "theta_deg": 0},
        "goal": {"x": 3.3, "y": 0.7},
        "goal_tolerance": 0.3,
    }
    world.update(changes)
    return world


def test_every_bundled_world_loads_and_is_listed_with_a_description():
    names = bundled_worlds()
    assert {"office_corridor", "office_corridor_obstacle", "office_corridor_goal2", "tuning_room"} <= set(names)
    listed = worlds_main()
    assert [w["name"] for w in listed] == names
    for entry in listed:
        assert load_world(entry["path"]).name == entry["name"]
        assert entry["description"]


def test_office_corridor_straight_and_oracle_lengths_are_in_the_target_ranges():
    world = load_world("office_corridor")
    straight, oracle = straight_length_m(world), oracle_length_m(world)
    print(f"office_corridor: straight {straight:.3f} m, oracle {oracle:.3f} m")
    assert 8.0 <= straight <= 9.0
    assert 9.5 <= oracle <= 10.0
    assert oracle_main("office_corridor")["oracle_length_m"] == pytest.approx(oracle, abs=1e-3)


def test_office_corridor_has_the_papers_features():
    world = load_world("office_corridor")
    posts = world.posts
    assert len(posts) == 2 and not any(p.sonar_visible or p.ir_visible for p in posts)
    assert any(w.specular for w in world.walls)
    # The dead end lies on the straight line from the start to the goal: where the line crosses the
    # office's east wall (x = 5), it is inside the alcove's opening.
    s, g = world.start, world.goal
    y_at_east_wall = s.y + (g.y - s.y) * (5.0 - s.x) / (g.x - s.x)
    assert 1.8 + 0.3 < y_at_east_wall < 3.4 - 0.3


def test_the_obstacle_world_lengthens_the_route_and_goal2_moves_the_goal():
    base = load_world("office_corridor")
    assert oracle_length_m(load_world("office_corridor_obstacle")) > oracle_length_m(base) + 0.05
    goal2 = load_world("office_corridor_goal2")
    assert goal2.walls == base.walls and goal2.start == base.start and goal2.goal != base.goal


@pytest.mark.parametrize(("changes", "field"), [
    ({"walls": [{"a": [0, 0], "b": [4, 0], "thickness": -0.1}]}, "walls[0].thickness"),
    ({"walls": [{"a": [0, 0], "b": [4, 0], "thicknes": 0.1}]}, "walls[0].thicknes"),
    ({"walls": [{"a": [1, 1], "b": [1, 1]}]}, "walls[0]"),
    ({"posts": [{"center": [2.0, 1.5], "radius": 0}]}, "posts[0].radius"),
    ({"boxes": [{"center": [3.0], "size": [0.4, 0.4]}]}, "boxes[0].center[1]"),
    ({"start": {"x": 0.1, "y": 0.8}}, "start"),
    ({"goal": {"x": 3.0, "y": 2.2}}, "goal"),
    ({"goal_tolerance": 0}, "goal_tolerance"),
    ({"name": "a/b"}, "name"),
])
def test_an_invalid_world_fails_with_the_field_named(changes, field):
    with pytest.raises(WorldError) as err:
        parse_world(_room(**changes), "room.json")
    assert err.value.field == field
    assert str(err.value).startswith(f"room.json: {field}: ")


def test_a_world_file_that_is_not_json_or_missing_is_reported(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{ not json")
    with pytest.raises(WorldError, match="not valid JSON"):
        load_world(bad)
    with pytest.raises(FileNotFoundError, match="known: "):
        load_world("no_such_world")
    good = tmp_path / "room.json"
    good.write_text(json.dumps(_room()))
    assert load_world(str(good)).name == "room"
