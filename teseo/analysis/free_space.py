"""Free space of a world for the robot's centre: the start's room, points of a policy field, sampled starts.

Pure geometry on the known map (shapely), for ``teseo eval``'s random starts and the policy plot.

The office is not a field of the world file: it is the start's *room*, derived from the
map (:func:`start_room`): the free space for the robot's centre, opened morphologically
with a disc of ``ROOM_OPENING_M``, so that a passage narrower than about two robot
diameters (a doorway) separates rooms, while open areas keep their shape.
"""

from __future__ import annotations

import math

import numpy as np

from services.robot import NOMAD

#: Opening radius (m) that separates rooms: a passage whose free width for the robot's centre is
#: below 2 * this (a doorway: 0.33 m in office_corridor) is cut, a corridor (1.25 m) is not.
ROOM_OPENING_M = 0.45
#: Extra margin (m) beyond robot radius + safety distance for sampled starts: the oracle needs the
#: start outside the inflated obstacles, and the body must not start inside the emergency zone.
START_MARGIN_M = 0.02


# -- regions of the map (pure geometry) ---------------------------------------------------------------

def free_space(world, margin: float):
    """Where the robot's centre can be with ``margin`` (m) to every obstacle: the connected part with the start."""
    from shapely.geometry import Point, box

    from services.simulator.oracle import inflated_obstacles

    walls = inflated_obstacles(world, 0.0)
    free = box(*walls.bounds).difference(inflated_obstacles(world, margin))
    return _component(free, Point(world.start.x, world.start.y))


def _component(geometry, point):
    parts = list(getattr(geometry, "geoms", [geometry]))
    parts = [p for p in parts if not p.is_empty]
    if not parts:
        return geometry
    inside = [p for p in parts if p.contains(point)]
    return inside[0] if inside else min(parts, key=lambda p: p.distance(point))


def start_room(world, opening_m: float = ROOM_OPENING_M):
    """The room of the world's start (the office): a shapely polygon of robot-centre positions."""
    from shapely.geometry import Point

    free = free_space(world, NOMAD.radius_m)
    core = _component(free.buffer(-opening_m), Point(world.start.x, world.start.y))
    return core.buffer(opening_m).intersection(free)


def start_region(world, opening_m: float = ROOM_OPENING_M):
    """Where a sampled start may be: the start's room, at least radius + safety distance (+ margin) from everything."""
    return start_room(world, opening_m).intersection(
        free_space(world, NOMAD.radius_m + NOMAD.safety_distance_m + START_MARGIN_M))


def field_points(world, spacing_m: float = 0.4, corridor_m: float = 3.0, opening_m: float = ROOM_OPENING_M,
                 resolution_m: float = 0.05) -> list[tuple[float, float]]:
    """Grid locations for the policy field: the start's room plus the free space within ``corridor_m``
    of it along free paths — for office_corridor, the office and the first part of the corridor.

    The path distance is measured on a fine raster (``resolution_m``, fine enough to pass a doorway);
    every point keeps 2 cm between the body and any obstacle, so that no pose overlaps one.
    """
    free = free_space(world, NOMAD.radius_m + 0.02)
    room = start_room(world, opening_m)
    dist = _path_distance(free, room, resolution_m, corridor_m)
    x0, y0, x1, y1 = free.bounds
    xs = np.arange(math.ceil(x0 / spacing_m) * spacing_m, x1, spacing_m)
    ys = np.arange(math.ceil(y0 / spacing_m) * spacing_m, y1, spacing_m)
    gx, gy = (a.ravel() for a in np.meshgrid(xs, ys))
    inside = _contains(free, gx, gy)
    near = dist.at(gx, gy) <= corridor_m
    return [(float(x), float(y)) for x, y in zip(gx[inside & near], gy[inside & near], strict=False)]


def _contains(geometry, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    import shapely

    shapely.prepare(geometry)
    return shapely.contains_xy(geometry, x, y)


class _Raster:
    """A distance map on a regular raster; :meth:`at` reads the nearest cell (inf outside)."""

    def __init__(self, origin: tuple[float, float], h: float, values: np.ndarray):
        self.origin, self.h, self.values = origin, h, values

    def at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        j = np.rint((np.asarray(x) - self.origin[0]) / self.h).astype(int)
        i = np.rint((np.asarray(y) - self.origin[1]) / self.h).astype(int)
        ok = (i >= 0) & (i < self.values.shape[0]) & (j >= 0) & (j < self.values.shape[1])
        out = np.full(np.shape(x), np.inf)
        out[ok] = self.values[i[ok], j[ok]]
        return out


def _path_distance(free, source, h: float, limit: float) -> _Raster:
    """Distance (m) from ``source`` to every cell of ``free`` along 8-connected raster paths, up to ``limit``."""
    x0, y0, x1, y1 = free.bounds
    xs, ys = np.arange(x0, x1 + h, h), np.arange(y0, y1 + h, h)
    gx, gy = np.meshgrid(xs, ys)
    ok = _contains(free, gx.ravel(), gy.ravel()).reshape(gx.shape)
    dist = np.where(ok & _contains(source, gx.ravel(), gy.ravel()).reshape(gx.shape), 0.0, np.inf)
    moves = [(di, dj, h * math.hypot(di, dj)) for di in (-1, 0, 1) for dj in (-1, 0, 1) if di or dj]
    for _ in range(int(limit / h) * 2 + 2):  # a wavefront advances at least one cell per sweep
        padded = np.pad(dist, 1, constant_values=np.inf)
        best = dist.copy()
        for di, dj, w in moves:
            shifted = padded[1 + di:1 + di + dist.shape[0], 1 + dj:1 + dj + dist.shape[1]]
            best = np.minimum(best, shifted + w)
        best[~ok] = np.inf
        best[best > limit + h] = np.inf
        if np.array_equal(best, dist):
            break
        dist = best
    return _Raster((float(xs[0]), float(ys[0])), h, dist)


def sample_starts(world, n: int, rng: np.random.Generator, opening_m: float = ROOM_OPENING_M,
                  max_tries: int = 100_000) -> list[tuple[tuple[float, float, float], float]]:
    """``n`` random poses in the start's room, uniform in position and heading, each with its oracle length."""
    import shapely
    from shapely.geometry import Point

    from services.simulator.oracle import OracleError, oracle_length_m
    from services.simulator.world import Start

    region = start_region(world, opening_m)
    if region.is_empty:
        raise ValueError(f"{world.name}: the start's room leaves no room for a start")
    shapely.prepare(region)
    x0, y0, x1, y1 = region.bounds
    out = []
    for _ in range(max_tries):
        if len(out) == n:
            return out
        x, y = float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1))
        theta = float(rng.uniform(-180.0, 180.0))
        if not region.contains(Point(x, y)):
            continue
        if math.hypot(x - world.goal.x, y - world.goal.y) <= world.goal_tolerance:
            continue
        try:
            length = oracle_length_m(world.model_copy(update={"start": Start(x=x, y=y, theta_deg=theta)}))
        except OracleError:
            continue
        out.append(((x, y, theta), length))
    raise ValueError(f"{world.name}: found only {len(out)} of {n} starts in {max_tries} tries")


# -- the metrics (pure) -----------------------------------------------------------------------------------
