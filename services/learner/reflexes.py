"""The basic reflexes (section III) and what they read from the situation.

"Each reflex selects one of the 16 directions corresponding to the current
orientations of the infrared and sonar sensors"; they make the robot travel in
the direction that "(i) is the closest to the current one, (ii) is the safest,
and (iii) brings TESEO toward the goal" (section VII). Direction index i means
22.5 * i degrees counter-clockwise from the goal vector, the same indexing as
the situation's components and the prototypical actions.

The rule [ours] (docs/learner.md, "The reflexes"):

* a direction is *safe* when the body, widened by ``margin_m`` on each side, can
  travel ``lookahead_m`` along it without reaching any echo the rangers report
  (:func:`corridor_free`);
* (i)+(iii): among the safe directions within ``max_turn_deg`` of the direction
  of travel, the one nearest the goal; when none of them brings the robot nearer the
  goal's direction, first those that are safe for the body widened by only
  ``squeeze_margin_m`` (a gap beside an obstacle), then directions within
  ``wide_turn_deg`` that are open for at least ``wide_open_m`` (a doorway beside the
  robot) compete too;
* (ii): if none, the most open safe direction (a dead end is left by its open
  side); if nothing is safe (the widened body already overlaps an echo), the direction
  the bare body can travel furthest.

"Nearest the goal" is measured with the goal's *unwrapped* angle from the
direction of travel (``goal_turn``, the learner keeps it over the trial): once
the robot has turned its back to the goal to go round an obstacle, it keeps
going round on that side instead of swinging back through the obstacle's other
side (a wrapped angle flips sides at 180 deg and makes figure-eights).
"""

from __future__ import annotations

import math

import numpy as np

from services.learner.config import ReflexConfig
from services.robot import NOMAD
from services.sensing.core import SensingConfig

_SENSING = SensingConfig()
N = 16
STEP_DEG = 360.0 / N
_IDX = np.arange(N)
#: [i, k]: angle (deg, 0..180) between direction i and ranger direction k
_PHI = np.abs(((_IDX[None, :] - _IDX[:, None]) * STEP_DEG + 180.0) % 360.0 - 180.0)
#: [i]: the unit vector of direction i in the goal-relative frame
_UNIT = np.stack([np.cos(np.radians(_IDX * STEP_DEG)), np.sin(np.radians(_IDX * STEP_DEG))], axis=1)


def ir_seen_m(sensing: SensingConfig = _SENSING) -> float:
    """An infrared range below this is an echo; at the maximum (less its noise) it sees nothing."""
    return sensing.ir_max_m * 0.97


def ranges_from_situation(x: np.ndarray, sensing: SensingConfig = _SENSING) -> np.ndarray:
    """Free range (m) along each of the 16 goal-relative directions, decoded from the situation.

    Inverts sensing's coding: infrared is trusted where it sees something (it is the
    precise near sensor), sonar everywhere else.
    """
    ir = np.asarray(x[0:N]) * sensing.ir_max_m
    span = sensing.sonar_max_m - sensing.sonar_min_m
    full = -math.expm1(-span / sensing.sonar_scale_m)
    coded = np.clip(np.asarray(x[N:2 * N]), 0.0, 1.0)
    sonar = sensing.sonar_min_m - sensing.sonar_scale_m * np.log1p(-coded * full)
    sees = ir < ir_seen_m(sensing)
    return np.where(sees, np.minimum(ir, sonar), sonar)


def angular_distance(i: np.ndarray | int, ref_deg: float) -> np.ndarray:
    """|angle between direction index i and ref| in degrees, in [0, 180]."""
    return np.abs((np.asarray(i) * STEP_DEG - ref_deg + 180.0) % 360.0 - 180.0)


def corridor_free(ranges: np.ndarray, margin_m: float, radius_m: float = NOMAD.radius_m,
                  remembered: np.ndarray | None = None) -> np.ndarray:
    """How far (m) the centre can travel along each direction before the body, widened by
    ``margin_m`` on each side, reaches an echo.

    Ranges are measured from the body's surface, so ranger k's echo is at ``ranges[k] + radius``
    from the centre, along direction k. ``remembered``: more echoes, (m, 2) positions in the
    goal-relative frame (services/learner/echoes.py).
    """
    r = np.asarray(ranges, dtype=float) + radius_m
    phi = np.radians(_PHI)
    along = r[None, :] * np.cos(phi)  # [i, k]: echo k along direction i
    lateral = r[None, :] * np.sin(phi)
    if remembered is not None and len(remembered):
        along = np.concatenate([along, _UNIT @ remembered.T], axis=1)
        lateral = np.concatenate([lateral, np.abs(np.outer(_UNIT[:, 1], remembered[:, 0])
                                                  - np.outer(_UNIT[:, 0], remembered[:, 1]))], axis=1)
    half = radius_m + margin_m
    hit = (along > 0.0) & (lateral < half)
    reach = along - np.sqrt(np.maximum(half * half - lateral * lateral, 0.0))
    return np.where(hit, np.maximum(reach, 0.0), np.inf).min(axis=1)


def goal_angles(travel_deg: float, goal_turn_deg: float | None = None) -> np.ndarray:
    """|angle from each direction to the goal|, measured on the side ``goal_turn_deg`` says.

    ``goal_turn_deg`` is the goal's unwrapped angle from the direction of travel (positive:
    counter-clockwise). Without it, the plain angle (0..180).
    """
    if goal_turn_deg is None:
        return angular_distance(_IDX, 0.0)
    turn = (_IDX * STEP_DEG - travel_deg + 180.0) % 360.0 - 180.0  # direction i relative to travel
    return np.abs(goal_turn_deg - turn)


def choose_reflex(ranges: np.ndarray, travel_deg: float, config: ReflexConfig,
                  blocked: int | None = None, goal_turn_deg: float | None = None,
                  unsafe: np.ndarray | None = None, goal_distance_m: float | None = None,
                  remembered: np.ndarray | None = None) -> int:
    """The reflex's direction index for free ranges ``ranges`` and the current direction of travel.

    ``travel_deg`` is the current direction of travel relative to the goal vector;
    ``blocked`` is a direction index that just collided (bumpers), unsafe now;
    ``goal_turn_deg`` the goal's unwrapped angle from the travel direction (module docstring);
    ``unsafe`` a boolean mask of directions known unsafe otherwise (:func:`bump_blocked`);
    ``goal_distance_m`` the goal's (dead-reckoned) distance: when the bare body can travel all the
    way to it, the reflex heads straight for it (iii) whatever the direction of travel;
    ``remembered`` the echoes of the last steps (goal-relative positions, services/learner/echoes.py),
    which every test of (ii) sees besides ``ranges``.
    """
    free = corridor_free(ranges, config.margin_m, remembered=remembered)
    collided = np.zeros(N, dtype=bool)
    if blocked is not None:
        collided[[(blocked - 1) % N, blocked, (blocked + 1) % N]] = True
    allowed = ~collided if unsafe is None else ~collided & ~np.asarray(unsafe, dtype=bool)
    if (goal_distance_m is not None and allowed[0]
            and corridor_free(ranges, config.sight_margin_m, remembered=remembered)[0] >= goal_distance_m):
        return 0  # the goal in sight: inertia would only make the robot pass it by
    safe = allowed & (free >= config.lookahead_m)
    turn = angular_distance(_IDX, travel_deg)
    goal = goal_angles(travel_deg, goal_turn_deg)
    within = turn <= config.max_turn_deg + 1e-9
    here = abs(goal_turn_deg) if goal_turn_deg is not None else float(angular_distance(0, travel_deg))
    nearer = goal <= here + 1e-9  # brings the goal's direction nearer than the direction of travel
    near = safe & within
    if not (near & nearer).any() and config.squeeze_margin_m < config.margin_m:
        # a gap the widened body does not fit but a less widened one does (beside an obstacle): squeeze
        tight = allowed & (corridor_free(ranges, config.squeeze_margin_m, remembered=remembered)
                           >= config.lookahead_m)
        near = near | (tight & within & nearer)
    if not (near & nearer).any():  # inertia alone leads away from the goal: a doorway beside?
        near = near | (safe & (turn <= config.wide_turn_deg + 1e-9) & (free >= config.wide_open_m))
    if near.any():  # (i) close to the current direction, (ii) safe: then (iii) toward the goal
        cand = np.flatnonzero(near)
        return int(cand[np.lexsort((turn[cand], goal[cand]))[0]])
    if safe.any():  # (ii) the safest: the most open direction, the least turn on a tie
        cand = np.flatnonzero(safe)
        openness = np.minimum(free[cand], config.open_cap_m)
        return int(cand[np.lexsort((goal[cand], turn[cand], -openness))[0]])
    # nothing is safe (the widened body already overlaps an echo): the direction the bare body can travel
    # furthest, other than the one that collided; not the longest ray, which passes beside what the body meets
    return int(np.argmax(np.where(collided, -1.0, corridor_free(ranges, 0.0, remembered=remembered))))


def bump_blocked(bumps, x: float, y: float, goal_bearing_deg: float, config: ReflexConfig) -> np.ndarray:
    """Directions (goal-relative indices) the bump memory forbids at odometry position (x, y).

    ``bumps`` holds ``(bx, by, heading_deg)``: where (odometry) and in which absolute heading a step
    collided. While the robot is within ``bump_radius_m`` of that place, headings within
    ``bump_halfwidth_deg`` of the one that collided are unsafe: the bumpers felt what the rangers
    cannot see, somewhere on the front of the body. Farther away the robot may try that heading
    again (a doorway is not blocked for good).
    """
    out = np.zeros(N, dtype=bool)
    absolute = goal_bearing_deg + _IDX * STEP_DEG
    for bx, by, heading in bumps:
        if math.hypot(x - bx, y - by) <= config.bump_radius_m:
            out |= np.abs((absolute - heading + 180.0) % 360.0 - 180.0) <= config.bump_halfwidth_deg
    return out


def unwrap_goal_turn(previous_deg: float | None, travel_deg: float, limit_deg: float,
                     jump_deg: float = 90.0) -> float:
    """The goal's unwrapped angle from the travel direction after a step.

    The previous value moves by the smallest change consistent with the new (wrapped) angle and is
    clamped to +-``limit_deg``. A change of direction larger than ``jump_deg`` is not a turn through
    one side (the synchro drive just steers to the new heading): the value restarts from the wrapped
    angle, which is then unambiguous.
    """
    wrapped = (-travel_deg + 180.0) % 360.0 - 180.0
    if previous_deg is None:
        return wrapped
    change = (wrapped - previous_deg + 180.0) % 360.0 - 180.0
    if abs(change) > jump_deg:
        return wrapped
    return float(np.clip(previous_deg + change, -limit_deg, limit_deg))
