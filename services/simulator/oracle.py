"""The shortest-path oracle: the benchmark's yardstick, never shown to the robot.

The shortest collision-free path of a disc of radius ``NOMAD.radius_m +
NOMAD.safety_distance_m`` is the shortest path of a point among the obstacles
inflated by that radius (their Minkowski sum with the disc). It is a polyline
through start, goal and convex vertices of the inflated obstacles, so a
visibility graph plus Dijkstra finds it exactly, any-angle (no grid bias).

The round parts of the inflated obstacles are polygons inscribed in the true
arcs (``_QUAD_SEGS`` segments per quarter circle: at most
R (1 - cos(pi / 64)) = 0.4 mm inside them); flat faces are exact. The length
is therefore exact to well under a millimetre per corner the path wraps around.
"""

from __future__ import annotations

import heapq
import math

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon
from shapely.geometry.polygon import orient

from services.robot import NOMAD
from services.simulator.world import Post, World, obstacle_corners

_QUAD_SEGS = 16


class OracleError(ValueError):
    """No collision-free path, or the start or goal is too close to an obstacle."""


def inflation_radius() -> float:
    return NOMAD.radius_m + NOMAD.safety_distance_m


def inflated_obstacles(world: World, radius: float | None = None):
    """The obstacles grown by ``radius`` (default robot radius + safety distance), as one shapely geometry."""
    radius = inflation_radius() if radius is None else radius
    shapes = []
    for _, obstacle in world.obstacles():
        if isinstance(obstacle, Post):
            shapes.append(Point(obstacle.center).buffer(obstacle.radius + radius, quad_segs=_QUAD_SEGS))
        else:
            shapes.append(Polygon(obstacle_corners(obstacle)).buffer(radius, quad_segs=_QUAD_SEGS))
    return shapely.union_all(shapes) if shapes else Polygon()


def _convex_vertices(geometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices where the obstacle region is locally convex (the only places a shortest path bends),
    with their two neighbours on the boundary, each shape (V, 2)."""
    points, before, after = [], [], []
    for poly in getattr(geometry, "geoms", [geometry]):
        if poly.is_empty:
            continue
        poly = orient(poly, 1.0)  # exterior CCW, holes CW: the obstacle is always on the left
        for ring in [poly.exterior, *poly.interiors]:
            v = np.asarray(ring.coords)[:-1]
            prev, nxt = np.roll(v, 1, axis=0), np.roll(v, -1, axis=0)
            a, b = v - prev, nxt - v
            convex = (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]) > 1e-12
            points.append(v[convex])
            before.append(prev[convex])
            after.append(nxt[convex])
    if not points:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2))
    return np.concatenate(points), np.concatenate(before), np.concatenate(after)


def _tangent(nodes: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """(n, n) bools: whether the line from node i towards node j leaves both boundary neighbours of i on
    one side.

    A shortest path that bends at a vertex only leaves it along such a line (it wraps the obstacle),
    so the other pairs can be dropped before the costly intersection test without changing the path.
    Nodes 0 and 1 (start, goal) have no neighbours: every direction is allowed there.
    """
    d = nodes[None, :, :] - nodes[2:, None, :]  # from each corner to every node
    pa, pb = before - nodes[2:], after - nodes[2:]
    ca = d[..., 0] * pa[:, None, 1] - d[..., 1] * pa[:, None, 0]
    cb = d[..., 0] * pb[:, None, 1] - d[..., 1] * pb[:, None, 0]
    keep = np.ones((len(nodes), len(nodes)), dtype=bool)
    keep[2:] = ca * cb >= -1e-12
    return keep


def oracle_path(world: World, radius: float | None = None) -> list[tuple[float, float]]:
    """The shortest collision-free path start -> goal for the inflated disc, as a list of points."""
    obstacles = inflated_obstacles(world, radius)
    start, goal = (world.start.x, world.start.y), (world.goal.x, world.goal.y)
    solid = obstacles.buffer(-1e-6) if not obstacles.is_empty else obstacles  # boundary contact is allowed
    for label, point in (("start", start), ("goal", goal)):
        if not solid.is_empty and solid.contains(Point(point)):
            raise OracleError(f"{world.name}: the {label} {point} is nearer than robot radius + safety "
                              "distance to an obstacle")
    if solid.is_empty or not solid.intersects(LineString([start, goal])):
        return [start, goal]
    corners, before, after = _convex_vertices(obstacles)
    nodes = np.vstack([np.array([start, goal]), corners])
    n = len(nodes)
    tangent = _tangent(nodes, before, after)
    i, j = np.nonzero(np.triu(tangent & tangent.T, k=1))  # bitangent pairs, i < j
    lines = shapely.linestrings(np.stack([nodes[i], nodes[j]], axis=1))
    shapely.prepare(solid)
    free = ~shapely.intersects(solid, lines)
    i, j = i[free], j[free]
    w = np.linalg.norm(nodes[i] - nodes[j], axis=1)
    adjacency: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    for a, b, d in zip(i.tolist(), j.tolist(), w.tolist(), strict=True):
        adjacency[a].append((b, d))
        adjacency[b].append((a, d))
    dist = [math.inf] * n
    parent = [-1] * n
    dist[0] = 0.0
    heap = [(0.0, 0)]
    while heap:
        d, a = heapq.heappop(heap)
        if a == 1:
            break
        if d > dist[a]:
            continue
        for b, wab in adjacency[a]:
            if d + wab < dist[b]:
                dist[b], parent[b] = d + wab, a
                heapq.heappush(heap, (d + wab, b))
    if not math.isfinite(dist[1]):
        raise OracleError(f"{world.name}: no collision-free path from start to goal for a disc of radius "
                          f"{inflation_radius() if radius is None else radius:.3f} m")
    path, a = [], 1
    while a != -1:
        path.append((float(nodes[a][0]), float(nodes[a][1])))
        a = parent[a]
    return path[::-1]


def path_length(points: list[tuple[float, float]]) -> float:
    p = np.asarray(points, dtype=float)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def oracle_length_m(world: World) -> float:
    """Length (m) of :func:`oracle_path`: the benchmark's shortest collision-free path."""
    return path_length(oracle_path(world))


def straight_length_m(world: World) -> float:
    """Straight-line start-goal distance (ignores obstacles)."""
    return math.hypot(world.goal.x - world.start.x, world.goal.y - world.start.y)


def reachable(world: World, a: tuple[float, float], b: tuple[float, float], radius: float = NOMAD.radius_m) -> bool:
    """Whether a disc of ``radius`` at ``a`` can get to ``b`` at all (both in one connected piece of the free
    space, which is bounded by the world's extent): False when ``b`` is inside an obstacle, too near one for
    the body, beyond a wall with no way round, or outside the world. ``a`` may touch an obstacle (a
    collision): it is taken to its piece of the free space if within 2 cm of one."""
    obstacles = inflated_obstacles(world, radius)
    x0, y0, x1, y1 = obstacles.bounds if not obstacles.is_empty else (min(a[0], b[0]), min(a[1], b[1]),
                                                                    max(a[0], b[0]), max(a[1], b[1]))
    free = shapely.box(x0, y0, x1, y1).difference(obstacles)
    pieces = list(getattr(free, "geoms", [free]))
    here = [p for p in pieces if p.distance(Point(a)) <= 0.02]
    return any(p.covers(Point(b)) for p in here)


#: A trial's step limit is at least this (teseo run's limit before it scaled: about 10x the office's oracle).
MIN_STEP_LIMIT = 400
#: ... and this many times the oracle's length in steps: room for trial 1's detours (the boundary follower
#: may go round a whole building's walls) in any world, not only in the one the 400 was chosen on.
STEP_LIMIT_PER_ORACLE = 10.0


def step_limit(world: World) -> int:
    """The default step limit of a trial in ``world``, scaled from its oracle (:func:`step_limit_for`)."""
    return step_limit_for(oracle_length_m(world))


def step_limit_for(oracle_m: float | None) -> int:
    """``max(MIN_STEP_LIMIT, ceil(STEP_LIMIT_PER_ORACLE * oracle / step))``; MIN_STEP_LIMIT without an oracle."""
    if oracle_m is None or not math.isfinite(oracle_m):
        return MIN_STEP_LIMIT
    return max(MIN_STEP_LIMIT, math.ceil(STEP_LIMIT_PER_ORACLE * oracle_m / NOMAD.step_m))
