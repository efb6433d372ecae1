"""The procedural world generator (services/simulator/worldgen.py) and ``teseo worlds generate``."""

from __future__ import annotations

import json
import math

import pytest

from services.simulator import worldgen
from services.simulator.oracle import OracleError, inflation_radius, oracle_length_m, oracle_path
from services.simulator.world import load_world, parse_world
from services.simulator.worldgen import KINDS, Generated, WorldGenError, door_wall, generate, world_json
from teseo.cli import main
from teseo.commands import worlds as worlds_command

SEEDS = range(5)  # x 4 kinds: 20 worlds


@pytest.fixture(scope="module")
def generated() -> list[Generated]:
    return [generate(seed, kind) for kind in KINDS for seed in SEEDS]


def _door_posts(world) -> list[tuple]:
    """The door-frame posts of each doorway: the invisible posts, two by two (door_wall writes them so)."""
    posts = [p for p in world.posts if not (p.sonar_visible or p.ir_visible)]
    assert len(posts) % 2 == 0
    pairs = list(zip(posts[0::2], posts[1::2], strict=False))
    for a, b in pairs:  # the two of a doorway, 1.1 - 2 x 0.125 m apart
        assert math.dist(a.center, b.center) == pytest.approx(worldgen.DOOR_M - 2 * worldgen.POST_INSET_M, abs=2e-3)
    return pairs


def test_the_command_offers_the_generators_kinds():
    assert worlds_command.KINDS == KINDS


def test_same_seed_and_kind_give_the_same_bytes_and_other_seeds_other_worlds():
    for kind in KINDS:
        first, again, other = generate(7, kind), generate(7, kind), generate(8, kind)
        assert world_json(first.data) == world_json(again.data)
        assert first.world.walls != other.world.walls or first.world.start != other.world.start


def test_every_world_is_valid_and_solvable_within_the_oracle_range(generated):
    lo, hi = worldgen.ORACLE_RANGE_M
    for gen in generated:
        reloaded = parse_world(json.loads(world_json(gen.data)), gen.world.name)
        assert reloaded == gen.world  # the file is the world
        assert lo <= oracle_length_m(reloaded) <= hi
        assert gen.oracle_m == pytest.approx(oracle_length_m(reloaded))
        assert f"oracle {gen.oracle_m:.2f} m" in gen.world.description


def test_every_door_has_two_invisible_posts_that_let_the_robot_through_and_specular_jambs(generated):
    for gen in generated:
        world = gen.world
        pairs = _door_posts(world)
        assert pairs, world.name
        specular = [w for w in world.walls if w.specular]
        assert len(specular) == 2 * len(pairs)  # one jamb on each side of every door
        for a, b in pairs:
            assert a.radius == b.radius == worldgen.POST_RADIUS_M
            assert math.dist(a.center, b.center) - 2 * a.radius >= 2 * inflation_radius()
        for wall in specular:
            assert math.dist(wall.a, wall.b) == pytest.approx(worldgen.JAMB_M, abs=1e-3)


def _with_doors_closed(world):
    """The world with a wall across every doorway (through its two posts, from jamb to jamb)."""
    data = world.model_dump()
    for a, b in _door_posts(world):
        (ax, ay), (bx, by) = a.center, b.center
        mx, my, d = (ax + bx) / 2, (ay + by) / 2, math.dist(a.center, b.center)
        ux, uy, half = (bx - ax) / d, (by - ay) / d, worldgen.DOOR_M / 2 + 0.01
        data["walls"].append({"a": [mx - ux * half, my - uy * half], "b": [mx + ux * half, my + uy * half],
                              "thickness": 0.1})
    return parse_world(data)


def test_start_and_goal_lie_in_different_rooms(generated):
    for gen in generated:
        assert gen.start_room != gen.goal_room
        w = gen.world
        for (x, y), room in (((w.start.x, w.start.y), gen.start_room), ((w.goal.x, w.goal.y), gen.goal_room)):
            x0, y0, x1, y1 = gen.rooms[room]
            assert x0 < x < x1 and y0 < y < y1
        # independently of the generator's bookkeeping: only the doors join them (a thin disc cannot get
        # from start to goal once every doorway is walled up)
        with pytest.raises(OracleError):
            oracle_path(_with_doors_closed(w), radius=0.05)


def test_a_good_share_needs_a_detour(generated):
    detours = sum(gen.detour >= 1.3 for gen in generated)
    print(f"{detours} of {len(generated)} need oracle >= 1.3 x the straight line")
    assert detours >= len(generated) // 4


def test_bad_arguments_and_impossible_ranges_fail_clearly(monkeypatch):
    with pytest.raises(WorldGenError, match="unknown kind 'cave'"):
        generate(0, "cave")
    with pytest.raises(WorldGenError, match="seed must be an integer >= 0"):
        generate(-1, "maze")
    monkeypatch.setattr(worldgen, "MAX_ATTEMPTS", 3)
    monkeypatch.setattr(worldgen, "ORACLE_RANGE_M", (0.0, 0.5))
    with pytest.raises(WorldGenError, match="no valid maze world for seed 4 in 3 draws"):
        generate(4, "maze")


def test_door_wall_cuts_doors_with_jambs_and_posts():
    walls, posts = door_wall((0.0, 0.0), (5.0, 0.0), [2.0])
    assert [(w["a"], w["b"], w.get("specular", False)) for w in walls] == [
        ([0.0, 0.0], [1.05, 0.0], False), ([1.05, 0.0], [1.45, 0.0], True),
        ([2.55, 0.0], [2.95, 0.0], True), ([2.95, 0.0], [5.0, 0.0], False)]
    assert [p["center"] for p in posts] == [[1.575, 0.0], [2.425, 0.0]]  # as office_corridor's doorway
    assert not any(p["sonar_visible"] or p["ir_visible"] for p in posts)
    with pytest.raises(WorldGenError, match="does not fit"):
        door_wall((0.0, 0.0), (1.0, 0.0), [0.5])


# -- teseo worlds generate ---------------------------------------------------------------------------------

def test_generate_writes_the_same_file_for_the_same_seed(tmp_path, capsys):
    one, two = tmp_path / "a.json", tmp_path / "b.json"
    assert main(["worlds", "generate", "--seed", "3", "--kind", "office", "--out", str(one)]) == 0
    assert main(["worlds", "generate", "--seed", "3", "--kind", "office", "--out", str(two)]) == 0
    assert one.read_bytes() == two.read_bytes() == world_json(generate(3, "office").data).encode()
    assert load_world(one).name == "gen_office_3"
    assert capsys.readouterr().out.startswith(f"{one}: oracle ")


def test_generate_count_writes_one_file_per_seed_into_a_folder(tmp_path, capsys):
    out = tmp_path / "worlds"
    assert main(["worlds", "generate", "--seed", "10", "--count", "3", "--kind", "clutter", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == [f"gen_clutter_{s}.json" for s in (10, 11, 12)]
    assert len(capsys.readouterr().out.splitlines()) == 3


@pytest.mark.parametrize("argv, message", [
    (["--seed", "1", "--kind", "cave", "--out", "x.json"], "argument --kind: invalid choice: 'cave'"),
    (["--seed", "-2", "--out", "x.json"], "argument --seed: -2 is negative"),
    (["--seed", "one", "--out", "x.json"], "argument --seed: 'one' is not an integer"),
    (["--out", "x.json"], "the following arguments are required: --seed"),
    (["--seed", "1", "--count", "0", "--out", "d"], "argument --count: 0 is not a positive integer"),
    (["--seed", "1", "--out", "world.txt"], "is not a .json file"),
    (["--seed", "1", "--out", "no/such/folder/w.json"], "does not exist"),
])
def test_generate_refuses_bad_options_with_one_line_and_exit_2(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exit_info:
        main(["worlds", "generate", *argv])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("teseo worlds generate: error: ") and message in err
    assert not list(tmp_path.iterdir())  # nothing written


def test_generate_count_refuses_a_file_for_a_folder(tmp_path, capsys):
    path = tmp_path / "w.json"
    path.write_text("{}")
    with pytest.raises(SystemExit) as exit_info:
        main(["worlds", "generate", "--seed", "1", "--count", "2", "--out", str(path)])
    assert exit_info.value.code == 2
    assert "is a file; --count 2 needs a folder" in capsys.readouterr().err
