"""World files: the map the simulator builds (docs/architecture.md, "World files"), validated with pydantic.

A world is JSON: walls (segments with a thickness), posts (thin cylinders),
boxes (rotated rectangles), a start pose, a goal and its tolerance. Every
obstacle can be made hard (``specular``) or impossible (``sonar_visible`` /
``ir_visible`` false) for the rangers to see; the bumpers always feel it.

:func:`load_world` accepts a bundled name (``office_corridor``) or a path and
raises :class:`WorldError` whose message names the offending field, e.g.
``walls[3].thickness: Input should be greater than 0``.

:func:`primitives` flattens a world into the 2-D segments and circles that the
contact model (``geometry.py``) sweeps the robot's disc against.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from services.robot import NOMAD
from services.simulator.geometry import Primitives, clearance

WORLDS_DIR = Path(__file__).resolve().parent / "worlds"

Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
Vec2 = tuple[Finite, Finite]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Wall(_Model):
    """A straight wall: a rectangle of ``thickness`` centred on the segment a-b (ends not extended)."""

    a: Vec2
    b: Vec2
    thickness: Positive = 0.1
    specular: bool = False  # smooth surface: sonar gets no echo beyond the incidence limit
    sonar_visible: bool = True
    ir_visible: bool = True


class Post(_Model):
    """A thin vertical cylinder, e.g. a door-frame post."""

    center: Vec2
    radius: Positive
    specular: bool = False
    sonar_visible: bool = True
    ir_visible: bool = True


class Box(_Model):
    """A rectangular obstacle of ``size`` (x, y before rotation), rotated by ``yaw_deg`` about its centre."""

    center: Vec2
    size: tuple[Positive, Positive]
    yaw_deg: Finite = 0.0
    specular: bool = False
    sonar_visible: bool = True
    ir_visible: bool = True


class Start(_Model):
    x: Finite
    y: Finite
    theta_deg: Annotated[float, Field(ge=-180.0, le=180.0, allow_inf_nan=False)] = 0.0


class Goal(_Model):
    x: Finite
    y: Finite


class Beacon(_Model):
    """The goal is a modulated light beacon (section VIII) that the body's beacon sensor detects within
    ``range_m`` and in line of sight (walls, boxes and posts occlude it, whatever the rangers see)."""

    range_m: Positive


class World(_Model):
    name: Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_\-.]+$")]
    description: Annotated[str, Field(max_length=500)] = ""
    walls: list[Wall] = []
    posts: list[Post] = []
    boxes: list[Box] = []
    start: Start
    goal: Goal
    goal_tolerance: Annotated[float, Field(gt=0.0, le=5.0, allow_inf_nan=False)] = 0.3
    beacon: Beacon | None = None  # None: the paper's first experiments, the goal known by dead reckoning only

    def obstacles(self) -> list[tuple[str, Wall | Post | Box]]:
        """Every obstacle with its field name (``walls[2]``), in a fixed order."""
        return ([(f"walls[{i}]", w) for i, w in enumerate(self.walls)]
                + [(f"posts[{i}]", p) for i, p in enumerate(self.posts)]
                + [(f"boxes[{i}]", b) for i, b in enumerate(self.boxes)])

    def seen_by_a_ranger(self, name: str) -> bool:
        """Whether the infrared or the sonar sees the obstacle called ``name`` (``posts[0]``; a wall always, a
        door-frame post often not): issue 23's "no collision with what the sensors can see"."""
        obstacle = dict(self.obstacles()).get(name)
        if obstacle is None:
            raise KeyError(f"{self.name} has no obstacle {name!r}")
        return obstacle.ir_visible or obstacle.sonar_visible


class WorldError(ValueError):
    """An invalid world: ``field`` is the path of the offending field (``walls[3].thickness``)."""

    def __init__(self, source: str, field: str, reason: str):
        super().__init__(f"{source}: {field}: {reason}")
        self.source = source
        self.field = field
        self.reason = reason


# -- geometry of obstacles ------------------------------------------------------------------------

def rectangle_corners(center: tuple[float, float], size: tuple[float, float], yaw_deg: float) -> np.ndarray:
    """The 4 corners (counter-clockwise) of a rotated rectangle, shape (4, 2)."""
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    hx, hy = size[0] / 2.0, size[1] / 2.0
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + np.asarray(center, dtype=float)


def wall_rectangle(wall: Wall) -> tuple[tuple[float, float], tuple[float, float], float]:
    """(center, size, yaw_deg) of a wall's rectangle."""
    (ax, ay), (bx, by) = wall.a, wall.b
    length = math.hypot(bx - ax, by - ay)
    return ((ax + bx) / 2.0, (ay + by) / 2.0), (length, wall.thickness), math.degrees(math.atan2(by - ay, bx - ax))


def obstacle_corners(obstacle: Wall | Box) -> np.ndarray:
    if isinstance(obstacle, Wall):
        return rectangle_corners(*wall_rectangle(obstacle))
    return rectangle_corners(obstacle.center, obstacle.size, obstacle.yaw_deg)


def primitives(world: World) -> Primitives:
    rects, rect_owner, circ_c, circ_r, circ_owner = [], [], [], [], []
    for index, (_, obstacle) in enumerate(world.obstacles()):
        if isinstance(obstacle, Post):
            circ_c.append(obstacle.center)
            circ_r.append(obstacle.radius)
            circ_owner.append(index)
        else:
            rects.append(obstacle_corners(obstacle))
            rect_owner.append(index)
    return Primitives(np.array(rects, dtype=float).reshape(-1, 4, 2), np.array(rect_owner, dtype=int),
                      np.array(circ_c, dtype=float).reshape(-1, 2), np.array(circ_r, dtype=float),
                      np.array(circ_owner, dtype=int))


# -- loading and validation -----------------------------------------------------------------------

def _loc(loc: tuple) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(root)"


def _check_geometry(world: World, source: str) -> None:
    """Cross-field rules pydantic cannot express: no zero-length wall, start and goal not inside obstacles."""
    for i, wall in enumerate(world.walls):
        if math.hypot(wall.b[0] - wall.a[0], wall.b[1] - wall.a[1]) < 1e-9:
            raise WorldError(source, f"walls[{i}]", "a and b coincide (a wall needs a length)")
    prims = primitives(world)
    names = [name for name, _ in world.obstacles()]
    gap, owner = clearance(prims, np.array([world.start.x, world.start.y]), NOMAD.radius_m)
    if gap < 0.0:
        raise WorldError(source, "start", f"the robot's disc (radius {NOMAD.radius_m} m) at "
                         f"({world.start.x}, {world.start.y}) overlaps {names[owner]}")
    gap, owner = clearance(prims, np.array([world.goal.x, world.goal.y]), 0.0)
    if gap <= 0.0:
        raise WorldError(source, "goal", f"({world.goal.x}, {world.goal.y}) is inside {names[owner]}")


def parse_world(data: dict, source: str = "<world>") -> World:
    """Validate a world given as a dict (a parsed JSON file)."""
    try:
        world = World.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        raise WorldError(source, _loc(tuple(err["loc"])), err["msg"]) from None
    _check_geometry(world, source)
    return world


def world_path(name_or_path: str | Path) -> Path:
    """A bundled world's file (``office_corridor``) or an existing path."""
    path = Path(name_or_path)
    if path.suffix == ".json" or path.exists():
        if not path.exists():
            raise FileNotFoundError(f"world file {path} does not exist")
        return path
    candidate = WORLDS_DIR / f"{name_or_path}.json"
    if not candidate.exists():
        raise FileNotFoundError(f"no bundled world named {name_or_path!r}; known: {', '.join(bundled_worlds())}")
    return candidate


def load_world(name_or_path: str | Path) -> World:
    """Load and validate a world by bundled name or path; raises :class:`WorldError` naming the field."""
    path = world_path(name_or_path)
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise WorldError(str(path), "(file)", f"not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise WorldError(str(path), "(root)", "a world is a JSON object")
    return parse_world(data, str(path))


def bundled_worlds() -> list[str]:
    """Names of the worlds shipped with the simulator (``services/simulator/worlds/*.json``)."""
    return sorted(p.stem for p in WORLDS_DIR.glob("*.json"))
