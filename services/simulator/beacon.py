"""The goal beacon's sensor (the paper's section VIII), pure: truth in, a noisy sighting out.

"The goal is designated by a modulated light beacon and the robot is equipped with sensors
especially designed to detect that light. Whenever TESEO detects the goal it uses the beaconing
system; otherwise, it relies on dead-reckoning."

The sensor sees the beacon when it is within ``range_m`` of the robot's centre and nothing lies
on the straight line between them: every wall, box and post occludes the light, including the
door posts that the rangers cannot see (light is not sound: what the rangers miss, the beacon's
line of sight does not). A detection gives the goal's bearing relative to the robot's true
heading, with Gaussian noise, and its range, with noise proportional to it; a share of the
sightings is missed at random. Its noise has its own random stream, so a world with a beacon
draws the rangers' and the odometry's noise exactly as one without.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.robot import wrap_deg
from services.simulator.geometry import Primitives, ray_distances
from services.simulator.world import World


@dataclass(frozen=True)
class BeaconNoise:
    """The sensor's imperfections (SimConfig's ``beacon_*`` fields)."""

    bearing_deg: float  # standard deviation of the bearing
    range_fraction: float  # standard deviation of the range, as a fraction of it
    miss_p: float  # probability that a sighting in view is missed
    measures_range: bool = True  # False: a bearing-only sensor


@dataclass(frozen=True)
class Sighting:
    detected: bool
    bearing_deg: float = 0.0  # relative to the robot's heading, counter-clockwise
    range_m: float | None = None


def beacon_range(world: World, configured_m: float | None) -> float | None:
    """The beacon sensor's range in ``world`` given SimConfig.beacon_range_m: 0 none, whatever the world says;
    else the world's ``beacon.range_m`` if it declares one, else ``configured_m`` (None: none)."""
    if configured_m is not None and configured_m <= 0:
        return None
    if world.beacon is not None:
        return world.beacon.range_m
    return configured_m


def in_line_of_sight(prims: Primitives, origin: tuple[float, float], target: tuple[float, float]) -> bool:
    """Whether the straight segment origin -> target meets no obstacle (every obstacle occludes)."""
    d = np.subtract(target, origin, dtype=float)
    distance = float(math.hypot(d[0], d[1]))
    if distance < 1e-9:
        return True
    everything = np.ones(len(prims.rect_owner) + len(prims.circ_owner), dtype=bool)  # indexed by owner
    hit = ray_distances(prims, everything, np.asarray(origin, dtype=float), d / distance, distance)
    return not bool(np.isfinite(hit[0]))


def sight(prims: Primitives, truth: tuple[float, float, float], goal: tuple[float, float], range_m: float,
          noise: BeaconNoise, rng: np.random.Generator, noise_scale: float = 1.0) -> Sighting:
    """What the sensor reports with the body truly at ``truth`` (x, y, heading) and the beacon at ``goal``.

    Always draws the same number of random values (3), seen or not, so that the stream does not depend
    on the geometry."""
    draws = rng.standard_normal(2)
    missed = rng.random() < noise.miss_p * noise_scale
    dx, dy = goal[0] - truth[0], goal[1] - truth[1]
    distance = math.hypot(dx, dy)
    if missed or distance > range_m or not in_line_of_sight(prims, truth[:2], goal):
        return Sighting(False)
    true_bearing = math.degrees(math.atan2(dy, dx)) - truth[2] if distance > 1e-9 else 0.0
    bearing = float(wrap_deg(true_bearing + noise.bearing_deg * noise_scale * draws[0]))
    measured = max(0.0, distance * (1.0 + noise.range_fraction * noise_scale * draws[1]))
    return Sighting(True, bearing, measured if noise.measures_range else None)
