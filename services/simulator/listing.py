"""What ``teseo oracle`` and ``teseo worlds`` print (the CLI calls these and prints JSON)."""

from __future__ import annotations

from services.simulator.oracle import oracle_length_m, straight_length_m
from services.simulator.suites import suite_of
from services.simulator.world import bundled_worlds, load_world, world_path


def oracle_main(world: str) -> dict:
    """``teseo oracle --world W``: the benchmark's shortest collision-free path length for world W."""
    w = load_world(world)
    return {"world": w.name, "oracle_length_m": round(oracle_length_m(w), 4),
            "straight_length_m": round(straight_length_m(w), 4)}


def worlds_main() -> list[dict]:
    """``teseo worlds``: the bundled worlds, with their file, description, suite and lengths (m).

    The oracle of all of them takes well under a second (bitangent visibility graph), so nothing is cached.
    """
    out = []
    for name in bundled_worlds():
        w = load_world(name)
        out.append({"name": name, "path": str(world_path(name)), "description": w.description,
                    "suite": suite_of(name), "straight_length_m": round(straight_length_m(w), 4),
                    "oracle_length_m": round(oracle_length_m(w), 4)})
    return out
