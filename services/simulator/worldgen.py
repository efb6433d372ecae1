"""Procedural indoor worlds: rooms, doors with invisible posts and specular jambs, corridors, boxes.

:func:`generate` turns ``(seed, kind)`` into a validated :class:`World` whose start and goal lie in
different rooms and which the oracle solves within :data:`ORACLE_RANGE_M`. Pure: a numpy Generator
seeded with ``[seed, attempt]`` draws everything, so the same seed and kind give the same world, and
:func:`world_json` the same bytes. A draw that the oracle cannot solve (or solves with a path outside
the range) is redrawn with the next attempt, deterministically; after :data:`MAX_ATTEMPTS` it fails
with :class:`WorldGenError`.

Every building is a grid of cells (column widths ``xs``, row heights ``ys``); each cell belongs to a
room (rectangular unions of cells) or to no room (solid: an L-shaped building). Walls stand on the grid
lines between different rooms; a door is cut into one cell edge. Kinds:

- ``office``: a corridor with offices on one or both sides, each with a door into the corridor, a few
  with a door into the next office; the goal in another office or at the corridor's far end;
- ``maze``: a 3-4 x 2-3 grid of small rooms joined by a random spanning tree of doors plus a few loops;
- ``clutter``: a hall split by a wall with one or two doors, boxes and pillars scattered in both halves;
- ``mixed``: 2-3 x 2 rooms of office size (two cells merged now and then, a corner cell missing now and
  then), a spanning tree of doors plus loops, boxes in the rooms.

Doors are office_corridor's doorway: 1.1 m between the jambs' ends, 0.4 m specular jambs, two posts of
radius 0.035 m 0.125 m inside the opening that neither sonar nor infrared sees.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from services.simulator.oracle import OracleError, oracle_length_m, straight_length_m
from services.simulator.world import World, WorldError, parse_world

KINDS: tuple[str, ...] = ("office", "maze", "clutter", "mixed")

DOOR_M = 1.1  # between the jambs' ends (office_corridor's doorway)
JAMB_M = 0.4  # specular wall on each side of a door
POST_INSET_M = 0.125  # post centre from the jamb's end, inside the opening
POST_RADIUS_M = 0.035
WALL_M = 0.1
DOOR_MARGIN_M = 1.0  # door centre this far from its cell edge's ends: the jambs fit, no door in a corner
ROOM_MARGIN_M = 0.6  # start and goal this far inside their room's walls
ORACLE_RANGE_M: tuple[float, float] = (5.0, 20.0)  # keeps a trial within the default 400 steps
MAX_ATTEMPTS = 60


class WorldGenError(ValueError):
    """No valid world for this seed and kind within :data:`MAX_ATTEMPTS` attempts, or a bad argument."""


def _r(value: float) -> float:
    """Millimetres: short, stable JSON."""
    return round(float(value), 3) + 0.0  # + 0.0 turns -0.0 into 0.0


# -- walls with doors -------------------------------------------------------------------------------

def door_wall(a: tuple[float, float], b: tuple[float, float], doors: list[float], *, posts: bool = True,
              width: float = DOOR_M, inset: float = POST_INSET_M) -> tuple[list[dict], list[dict]]:
    """Walls and posts of the straight wall a-b with a doorway centred at each of ``doors`` (metres from a).

    Each doorway: a gap of ``width``, a specular jamb of :data:`JAMB_M` on each side (clipped to the
    wall), and with ``posts`` two door-frame posts ``inset`` inside the gap that the rangers cannot see.
    """
    (ax, ay), (bx, by) = a, b
    length = math.hypot(bx - ax, by - ay)
    ux, uy = (bx - ax) / length, (by - ay) / length

    def at(t: float) -> list[float]:
        return [_r(ax + ux * t), _r(ay + uy * t)]

    walls: list[dict] = []
    posts_out: list[dict] = []

    def piece(t0: float, t1: float, specular: bool) -> None:
        t0, t1 = max(t0, 0.0), min(t1, length)
        if t1 - t0 > 1e-6:
            wall = {"a": at(t0), "b": at(t1), "thickness": WALL_M}
            walls.append({**wall, "specular": True} if specular else wall)

    cursor = 0.0
    for c in sorted(doors):
        lo, hi = c - width / 2.0, c + width / 2.0
        if lo < cursor - 1e-9 or hi > length + 1e-9:
            raise WorldGenError(f"a door at {c} m does not fit on the wall {a}-{b}")
        piece(cursor, lo - JAMB_M, False)
        piece(max(cursor, lo - JAMB_M), lo, True)
        piece(hi, hi + JAMB_M, True)
        if posts:
            for t in (lo + inset, hi - inset):
                posts_out.append({"center": at(t), "radius": POST_RADIUS_M, "sonar_visible": False,
                                  "ir_visible": False})
        cursor = hi + JAMB_M
    piece(cursor, length, False)
    return walls, posts_out


# -- the plan: a grid of cells, rooms, doors, boxes ---------------------------------------------------

@dataclass(frozen=True)
class _Door:
    axis: str  # "v": on the vertical line x = xs[line], along y; "h": on y = ys[line], along x
    line: int
    center: float


@dataclass
class _Plan:
    xs: list[float]
    ys: list[float]
    room: np.ndarray  # (nx, ny) room id of each cell, -1: no room (solid)
    doors: list[_Door] = field(default_factory=list)
    boxes: list[dict] = field(default_factory=list)
    pillars: list[dict] = field(default_factory=list)

    @property
    def n_rooms(self) -> int:
        return int(self.room.max()) + 1

    def rect(self, room: int) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1) of a room (rooms are rectangles of cells)."""
        ii, jj = np.nonzero(self.room == room)
        return self.xs[ii.min()], self.ys[jj.min()], self.xs[ii.max() + 1], self.ys[jj.max() + 1]

    def cell_room(self, i: int, j: int) -> int:
        nx, ny = self.room.shape
        return int(self.room[i, j]) if 0 <= i < nx and 0 <= j < ny else -1

    def edges(self) -> list[tuple[str, int, float, float, int, int]]:
        """Every cell edge: (axis, line, lo, hi, room on one side, room on the other)."""
        nx, ny = self.room.shape
        out = []
        for i in range(nx + 1):
            for j in range(ny):
                out.append(("v", i, self.ys[j], self.ys[j + 1], self.cell_room(i - 1, j), self.cell_room(i, j)))
        for j in range(ny + 1):
            for i in range(nx):
                out.append(("h", j, self.xs[i], self.xs[i + 1], self.cell_room(i, j - 1), self.cell_room(i, j)))
        return out

    def door_edges(self) -> dict[tuple[int, int], list[tuple[str, int, float, float]]]:
        """Room pair (a < b) -> the cell edges between them long enough for a door."""
        out: dict[tuple[int, int], list[tuple[str, int, float, float]]] = {}
        for axis, line, lo, hi, ra, rb in self.edges():
            if ra != rb and ra >= 0 and rb >= 0 and hi - lo >= 2 * DOOR_MARGIN_M:
                out.setdefault((min(ra, rb), max(ra, rb)), []).append((axis, line, lo, hi))
        return out

    def door_point(self, door: _Door) -> tuple[float, float]:
        return (self.xs[door.line], door.center) if door.axis == "v" else (door.center, self.ys[door.line])


def _grid_line_point(plan: _Plan, axis: str, line: int, t: float) -> tuple[float, float]:
    return (plan.xs[line], t) if axis == "v" else (t, plan.ys[line])


def _walls(plan: _Plan) -> tuple[list[dict], list[dict]]:
    """The walls on every grid line between different rooms (merged into runs), cut by the doors."""
    runs: dict[tuple[str, int], list[list[float]]] = {}
    for axis, line, lo, hi, ra, rb in plan.edges():
        if ra == rb:
            continue  # inside one room, or between two solid cells
        line_runs = runs.setdefault((axis, line), [])
        if line_runs and abs(line_runs[-1][1] - lo) < 1e-9:
            line_runs[-1][1] = hi
        else:
            line_runs.append([lo, hi])
    walls: list[dict] = []
    posts: list[dict] = []
    for (axis, line), line_runs in runs.items():
        for lo, hi in line_runs:
            doors = [d.center - lo for d in plan.doors if (d.axis, d.line) == (axis, line) and lo < d.center < hi]
            w, p = door_wall(_grid_line_point(plan, axis, line, lo), _grid_line_point(plan, axis, line, hi), doors)
            walls += w
            posts += p
    return walls, posts


def _connect(rng: np.random.Generator, plan: _Plan, p_loop: float) -> None:
    """Doors: a random spanning tree of the rooms (every room reachable), plus each other pair with ``p_loop``."""
    pairs = plan.door_edges()
    keys = sorted(pairs)
    order = rng.permutation(len(keys))
    parent = list(range(plan.n_rooms))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for k in order.tolist():
        a, b = keys[k]
        joins = find(a) != find(b)
        if joins:
            parent[find(a)] = find(b)
        if joins or rng.random() < p_loop:
            _add_door(rng, plan, pairs[keys[k]])


def _add_door(rng: np.random.Generator, plan: _Plan, edges: list[tuple[str, int, float, float]]) -> None:
    axis, line, lo, hi = edges[int(rng.integers(len(edges)))]
    center = lo + DOOR_MARGIN_M + rng.random() * (hi - lo - 2 * DOOR_MARGIN_M)
    plan.doors.append(_Door(axis, line, _r(center)))


def _door_graph(plan: _Plan) -> list[set[int]]:
    neighbours: list[set[int]] = [set() for _ in range(plan.n_rooms)]
    for door in plan.doors:
        x, y = plan.door_point(door)
        eps = 0.2  # the rooms on either side of the door's line
        if door.axis == "v":
            a, b = _room_at(plan, x - eps, y), _room_at(plan, x + eps, y)
        else:
            a, b = _room_at(plan, x, y - eps), _room_at(plan, x, y + eps)
        neighbours[a].add(b)
        neighbours[b].add(a)
    return neighbours


def _room_at(plan: _Plan, x: float, y: float) -> int:
    i = int(np.searchsorted(plan.xs, x)) - 1
    j = int(np.searchsorted(plan.ys, y)) - 1
    return plan.cell_room(i, j)


def _hops(plan: _Plan) -> np.ndarray:
    """Rooms x rooms: the number of doors on the fewest-doors route (BFS)."""
    neighbours = _door_graph(plan)
    n = plan.n_rooms
    hops = np.full((n, n), -1, dtype=int)
    for s in range(n):
        hops[s, s], frontier = 0, [s]
        while frontier:
            nxt = []
            for a in frontier:
                for b in sorted(neighbours[a]):
                    if hops[s, b] < 0:
                        hops[s, b] = hops[s, a] + 1
                        nxt.append(b)
            frontier = nxt
    return hops


def _point_in(rng: np.random.Generator, plan: _Plan, room: int) -> tuple[float, float]:
    x0, y0, x1, y1 = plan.rect(room)
    m = ROOM_MARGIN_M
    return _r(rng.uniform(x0 + m, x1 - m)), _r(rng.uniform(y0 + m, y1 - m))


def _pick_rooms(rng: np.random.Generator, plan: _Plan, min_hops: int, max_hops: int) -> tuple[int, int]:
    """A start room and a goal room, ``min_hops``..``max_hops`` doors apart if such a pair exists."""
    hops = _hops(plan)
    pairs = [(a, b) for a in range(plan.n_rooms) for b in range(plan.n_rooms) if min_hops <= hops[a, b] <= max_hops]
    if not pairs:
        pairs = [(a, b) for a in range(plan.n_rooms) for b in range(plan.n_rooms) if hops[a, b] >= 1]
    return pairs[int(rng.integers(len(pairs)))]


def _place_clutter(rng: np.random.Generator, plan: _Plan, room: int, n_boxes: int, n_pillars: int,
                   keep_clear: list[tuple[tuple[float, float], float]]) -> None:
    """Boxes and pillars in a room, off the doorways, the start and the goal, not on each other."""
    x0, y0, x1, y1 = plan.rect(room)
    placed: list[tuple[tuple[float, float], float]] = [(b["center"], math.hypot(*b["size"]) / 2) for b in plan.boxes]
    placed += [(p["center"], p["radius"]) for p in plan.pillars]
    for k in range(n_boxes + n_pillars):
        pillar = k >= n_boxes
        for _ in range(30):
            if pillar:
                size, reach = None, _r(rng.uniform(0.08, 0.2))
            else:
                size = (_r(rng.uniform(0.3, 0.9)), _r(rng.uniform(0.3, 0.9)))
                reach = math.hypot(*size) / 2
            m = reach + 0.1
            if x1 - x0 <= 2 * m or y1 - y0 <= 2 * m:
                break
            c = (_r(rng.uniform(x0 + m, x1 - m)), _r(rng.uniform(y0 + m, y1 - m)))
            yaw = float(rng.integers(0, 90))
            if any(math.dist(c, q) < r + reach for q, r in keep_clear):
                continue
            if any(math.dist(c, q) < r + reach + 0.1 for q, r in placed):
                continue
            if size is None:  # a pillar
                plan.pillars.append({"center": list(c), "radius": reach})
            else:
                plan.boxes.append({"center": list(c), "size": list(size), "yaw_deg": yaw})
            placed.append((c, reach))
            break


def _widths(rng: np.random.Generator, n: int, lo: float, hi: float) -> list[float]:
    """Grid lines 0, w1, w1 + w2, ... for n cells of widths in [lo, hi] (decimetres)."""
    widths = np.round(rng.uniform(lo, hi, size=n), 1)
    return [0.0] + [_r(v) for v in np.cumsum(widths)]


# -- the kinds --------------------------------------------------------------------------------------

def _office(rng: np.random.Generator) -> tuple[_Plan, tuple[float, float], tuple[float, float], int, int]:
    n_offices = int(rng.integers(2, 5))
    both_sides = rng.random() < 0.6
    extra_end = rng.random() < 0.5  # the corridor runs on past the offices
    xs = _widths(rng, n_offices, 2.4, 3.6)
    if extra_end:
        xs.append(_r(xs[-1] + round(rng.uniform(1.5, 3.0), 1)))
    depth_s, corridor, depth_n = (round(rng.uniform(lo, hi), 1) for lo, hi in ((3.0, 4.0), (1.6, 2.2), (3.0, 4.0)))
    ys = [0.0, depth_s, _r(depth_s + corridor)] + ([_r(depth_s + corridor + depth_n)] if both_sides else [])
    nx, ny = len(xs) - 1, len(ys) - 1
    room = np.full((nx, ny), -1, dtype=int)
    room[:, 1] = 0  # the corridor
    offices = [(i, j) for j in ((0, 2) if both_sides else (0,)) for i in range(n_offices)]
    for k, (i, j) in enumerate(offices):
        room[i, j] = k + 1
    plan = _Plan(xs, ys, room)
    pairs = plan.door_edges()
    for k, (i, j) in enumerate(offices):
        edge = ("h", 1 if j == 0 else 2, xs[i], xs[i + 1])
        _add_door(rng, plan, [edge])
        right = (i + 1, j) in offices and rng.random() < 0.25  # a door into the next office
        if right:
            _add_door(rng, plan, pairs[(k + 1, offices.index((i + 1, j)) + 1)])
    start_room = int(rng.integers(1, len(offices) + 1))
    si = offices[start_room - 1][0]
    start = _point_in(rng, plan, start_room)
    if rng.random() < 0.4:  # the paper's task: to the corridor's far end
        goal_room = 0
        gx = xs[-1] - 0.8 if si < nx / 2 else 0.8
        goal = (_r(gx), _r(ys[1] + (ys[2] - ys[1]) / 2))
    else:
        others = [k + 1 for k, (i, _) in enumerate(offices) if k + 1 != start_room and i != si] or \
            [k + 1 for k in range(len(offices)) if k + 1 != start_room]
        goal_room = others[int(rng.integers(len(others)))]
        goal = _point_in(rng, plan, goal_room)
    return plan, start, goal, start_room, goal_room


def _maze(rng: np.random.Generator) -> tuple[_Plan, tuple[float, float], tuple[float, float], int, int]:
    nx, ny = int(rng.integers(3, 5)), int(rng.integers(2, 4))
    plan = _Plan(_widths(rng, nx, 2.2, 3.2), _widths(rng, ny, 2.2, 3.2), np.arange(nx * ny).reshape(nx, ny))
    _connect(rng, plan, p_loop=0.15)
    start_room, goal_room = _pick_rooms(rng, plan, 2, 5)
    return plan, _point_in(rng, plan, start_room), _point_in(rng, plan, goal_room), start_room, goal_room


def _clutter(rng: np.random.Generator) -> tuple[_Plan, tuple[float, float], tuple[float, float], int, int]:
    width, height = round(rng.uniform(7.0, 10.0), 1), round(rng.uniform(5.0, 7.5), 1)
    split = _r(round(width * rng.uniform(0.4, 0.6), 1))
    row = _r(round(rng.uniform(2.2, height - 2.2), 1))
    plan = _Plan([0.0, split, width], [0.0, row, height], np.array([[0, 0], [1, 1]]))
    edges = plan.door_edges()[(0, 1)]
    for k in rng.permutation(len(edges))[: int(rng.integers(1, 3))].tolist():
        _add_door(rng, plan, [edges[k]])
    start_room = int(rng.integers(2))
    goal_room = 1 - start_room
    start, goal = _point_in(rng, plan, start_room), _point_in(rng, plan, goal_room)
    keep = [(plan.door_point(d), 1.2) for d in plan.doors] + [(start, 0.9), (goal, 0.9)]
    for r in (0, 1):
        _place_clutter(rng, plan, r, int(rng.integers(4, 9)), int(rng.integers(0, 3)), keep)
    return plan, start, goal, start_room, goal_room


def _mixed(rng: np.random.Generator) -> tuple[_Plan, tuple[float, float], tuple[float, float], int, int]:
    nx, ny = int(rng.integers(2, 4)), 2
    room = np.arange(nx * ny).reshape(nx, ny)
    if rng.random() < 0.3:  # an L-shaped building: no room in one corner
        i, j = [(0, 0), (0, ny - 1), (nx - 1, 0), (nx - 1, ny - 1)][int(rng.integers(4))]
        room[i, j] = -1
    if nx >= 2 and rng.random() < 0.4:  # a long room: two cells of a row merged
        i, j = int(rng.integers(nx - 1)), int(rng.integers(ny))
        if room[i, j] >= 0 and room[i + 1, j] >= 0:
            room[i + 1, j] = room[i, j]
    ids = sorted(set(room[room >= 0].tolist()))  # renumber 0..n-1
    room = np.vectorize(lambda v: ids.index(v) if v >= 0 else -1)(room)
    plan = _Plan(_widths(rng, nx, 2.8, 4.0), _widths(rng, ny, 2.8, 4.0), room)
    _connect(rng, plan, p_loop=0.3)
    start_room, goal_room = _pick_rooms(rng, plan, 2, 4)
    start, goal = _point_in(rng, plan, start_room), _point_in(rng, plan, goal_room)
    keep = [(plan.door_point(d), 1.2) for d in plan.doors] + [(start, 0.9), (goal, 0.9)]
    for r in range(plan.n_rooms):
        _place_clutter(rng, plan, r, int(rng.integers(0, 4)), 0, keep)
    return plan, start, goal, start_room, goal_room


_KIND_PLANS = {"office": _office, "maze": _maze, "clutter": _clutter, "mixed": _mixed}


# -- generate ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Generated:
    """A generated world, its JSON data (what :func:`world_json` writes) and what the generator knows of it."""

    world: World
    data: dict
    attempt: int  # 0: the seed's first draw; k: the k-th redraw
    oracle_m: float
    straight_m: float
    rooms: tuple[tuple[float, float, float, float], ...]  # (x0, y0, x1, y1) of each room
    start_room: int
    goal_room: int

    @property
    def detour(self) -> float:
        return self.oracle_m / self.straight_m


def _draw(seed: int, kind: str, attempt: int) -> tuple[dict, _Plan, int, int]:
    rng = np.random.default_rng(np.random.SeedSequence([seed, attempt]))
    plan, start, goal, start_room, goal_room = _KIND_PLANS[kind](rng)
    walls, posts = _walls(plan)
    data = {
        "name": f"gen_{kind}_{seed}",
        "description": "",
        "walls": walls,
        "posts": posts + plan.pillars,
        "boxes": plan.boxes,
        "start": {"x": start[0], "y": start[1], "theta_deg": float(rng.integers(-180, 180))},
        "goal": {"x": goal[0], "y": goal[1]},
        "goal_tolerance": 0.3,
    }
    return data, plan, start_room, goal_room


def generate(seed: int, kind: str = "mixed") -> Generated:
    """The world of ``seed`` and ``kind``: valid, start and goal in different rooms, oracle in range."""
    if kind not in KINDS:
        raise WorldGenError(f"unknown kind {kind!r} (choose from {', '.join(KINDS)})")
    if not isinstance(seed, int) or seed < 0:
        raise WorldGenError(f"the seed must be an integer >= 0, not {seed!r}")
    lo, hi = ORACLE_RANGE_M
    for attempt in range(MAX_ATTEMPTS):
        data, plan, start_room, goal_room = _draw(seed, kind, attempt)
        try:
            world = parse_world(data, data["name"])
            oracle = oracle_length_m(world)
        except (WorldError, OracleError):
            continue  # e.g. a box left no way through: redraw
        if not lo <= oracle <= hi:
            continue
        straight = straight_length_m(world)
        n_doors = len(plan.doors)
        data["description"] = (
            f"Generated by `teseo worlds generate --seed {seed} --kind {kind}`"
            + (f" (draw {attempt + 1})" if attempt else "")
            + f": {plan.n_rooms} rooms, {n_doors} doors with invisible posts and specular jambs, "
            f"{len(plan.boxes)} boxes, {len(plan.pillars)} pillars; start in room {start_room}, goal in room "
            f"{goal_room}; oracle {oracle:.2f} m, straight line {straight:.2f} m.")
        world = parse_world(data, data["name"])
        rooms = tuple(tuple(float(v) for v in plan.rect(r)) for r in range(plan.n_rooms))
        return Generated(world, data, attempt, oracle, straight, rooms, start_room, goal_room)  # type: ignore[arg-type]
    raise WorldGenError(f"no valid {kind} world for seed {seed} in {MAX_ATTEMPTS} draws "
                        f"(oracle-solvable, oracle {lo:g}-{hi:g} m)")


def world_json(data: dict) -> str:
    """A world's JSON as the bundled files write it: one obstacle per line, keys in a fixed order."""
    def items(key: str) -> str:
        rows = data.get(key, [])
        if not rows:
            return "[]"
        return "[\n" + ",\n".join("    " + json.dumps(row) for row in rows) + "\n  ]"

    lines = [f'  "name": {json.dumps(data["name"])}', f'  "description": {json.dumps(data.get("description", ""))}']
    lines += [f'  "{key}": {items(key)}' for key in ("walls", "posts", "boxes")]
    lines += [f'  "start": {json.dumps(data["start"])}', f'  "goal": {json.dumps(data["goal"])}',
              f'  "goal_tolerance": {json.dumps(data.get("goal_tolerance", 0.3))}']
    return "{\n" + ",\n".join(lines) + "\n}\n"
