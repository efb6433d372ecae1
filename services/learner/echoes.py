"""Echo memory: where the rangers saw obstacles over the last few steps, by dead reckoning ([ours]).

The rangers look along 16 directions 22.5 deg apart, so a jamb can lie between two rays: 0.6 m away
the rays are 0.23 m apart. office_corridor's door posts, which no ranger sees, stand 0.16 m inside
the jambs' ends. As the robot moves, its rays fall on other points of the same jambs. Kept where
dead reckoning put them (it drifts little over a few steps), and seen again from where the robot is
now, the last steps' echoes show the reflexes' safety test and the network's guard the jamb ends
that this step's rays miss (docs/learner.md, "Echo memory").
"""

from __future__ import annotations

import math

import numpy as np

from services.learner.reflexes import STEP_DEG
from services.robot import NOMAD


def echo_points(ranges: np.ndarray, odom_xy: tuple[float, float], goal_bearing_deg: float,
                range_cap_m: float, radius_m: float = NOMAD.radius_m) -> np.ndarray:
    """The (m, 2) odometry-frame positions of the echoes in ``ranges`` (m from the body's surface along
    the 16 goal-relative directions) that are nearer than ``range_cap_m``: farther ones say little
    about where the body can go next, and the sonar's maximum means no echo at all."""
    ranges = np.asarray(ranges, dtype=float)
    near = ranges < range_cap_m
    angles = np.radians(goal_bearing_deg + np.flatnonzero(near) * STEP_DEG)
    r = ranges[near] + radius_m  # from the centre
    return np.stack([odom_xy[0] + r * np.cos(angles), odom_xy[1] + r * np.sin(angles)], axis=1)


def in_goal_frame(points: np.ndarray, odom_xy: tuple[float, float], goal_bearing_deg: float) -> np.ndarray:
    """Odometry-frame ``points`` relative to the robot at ``odom_xy``, with x along the goal's bearing
    (direction 0 of the situation) and y 90 deg counter-clockwise from it."""
    b = math.radians(goal_bearing_deg)
    c, s = math.cos(b), math.sin(b)
    dx = points[:, 0] - odom_xy[0]
    dy = points[:, 1] - odom_xy[1]
    return np.stack([dx * c + dy * s, -dx * s + dy * c], axis=1)


def segment_clear(a: np.ndarray, b: np.ndarray, points: np.ndarray, half_width_m: float) -> bool:
    """Whether a body of half-width ``half_width_m`` going straight from ``a`` to ``b`` keeps clear of
    every one of ``points``."""
    if not len(points):
        return True
    d = b - a
    u = np.clip(((points - a) @ d) / max(float(d @ d), 1e-12), 0.0, 1.0)
    nearest = a + u[:, None] * d
    return bool(np.all(np.hypot(*(points - nearest).T) >= half_width_m))
