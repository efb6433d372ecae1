"""VFH+ (Ulrich & Borenstein 1998) on the robot's 16 rangers.

The steps of the paper, in the situation's goal-relative frame (sector 0 looks at the goal):

1. *Primary polar histogram* ``H_p``: each decoded range ``rho_i`` (m, from the robot's surface) nearer
   than the active window ``window_m`` is an obstacle cell of magnitude ``1 - (rho_i / window_m)^2``
   (the paper's ``a - b d^2``, normalised to [0, 1]: 1 at contact, 0 at the window's edge), enlarged by
   ``gamma_i = asin((R + d_s) / (rho_i + R))`` for the robot radius R and the safety distance d_s (plus
   an optional sensor beam half-width), and written into every sector it covers (the maximum, not the
   sum: with one cell per ranger the sum would only count how many neighbouring sensors see a wall, and
   with the maximum each threshold is simply a distance).
2. *Binary histogram* ``H_b`` with hysteresis: blocked above ``tau_high``, free below ``tau_low``,
   otherwise as at the previous step (the previous histogram is turned by the change of goal bearing,
   so a sector keeps its memory in the world, not relative to a moving goal).
3. *Masked histogram* ``H_m``: sectors the robot cannot reach along its turning circles (right/left
   circles of radius ``turn_radius_m``) are blocked. The Nomad's synchro drive turns in place
   (``turn_radius_m = 0``): nothing is masked and ``H_m = H_b``.
4. *Valleys*: runs of free sectors. A narrow one (at most ``s_max`` sectors) gives its centre as a
   candidate; a wide one gives the two directions ``s_max / 2`` sectors inside its borders, and the
   target when the target lies between them.
5. *Cost*: ``g(c) = mu1 D(c, k_t) + mu2 D(c, theta / alpha) + mu3 D(c, k_prev)`` (target, current
   heading, previous direction; the paper's goal-oriented ``mu1 > mu2 + mu3``); the cheapest candidate
   is the direction. With no free sector at all (the paper's robot would stop), the least dense
   sector is taken, nearest the goal on a tie.

Coarseness, stated plainly: the histogram has ``360 / sector_deg`` sectors but only 16 readings feed
it, 22.5 deg apart. Far obstacles (small ``gamma``) leave free gaps between neighbouring sensors that
are artefacts, and a reading is placed on its sensor's axis although the sonar answers for the nearest
echo anywhere in its cone; ``beam_half_deg`` can spread it over the cone instead. The door posts and
the specular jambs of the office are invisible to every ranger, so no histogram contains them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from schemas import Reinforcement, Situation
from services.controllers.controller import (
    DEFAULT_SENSING,
    RANGE_ANGLES_DEG,
    direction,
    free_ranges,
    travel_deg,
)
from services.robot import NOMAD, wrap_deg
from services.sensing.core import SensingConfig


@dataclass(frozen=True)
class VfhConfig:
    """VFH+ parameters.

    ``window_m``, ``tau_low``/``tau_high``, ``s_max`` and ``beam_half_deg`` are FROZEN: tuned once by grid
    search on the world ``tuning_room`` (never on the office worlds) and not touched since. Reproduce with
    ``.venv/bin/python bench/tune_baselines.py --controller vfh`` (winner window_m=0.75 tau_low=0.4
    tau_high=0.6 s_max=16 beam_half_deg=11.25; the printout is in docs/baselines.md). The weights mu1..mu3
    are the paper's, not tuned.
    """

    #: Angular resolution alpha of the histogram (deg); 360 / alpha sectors.
    sector_deg: float = 5.0
    #: Active window: readings at or beyond it (m, from the robot's surface) are no obstacle. [tuned]
    window_m: float = 0.75
    #: Robot radius R of the enlargement (m).
    robot_radius_m: float = NOMAD.radius_m
    #: Safety distance d_s added to R in the enlargement (m).
    safety_m: float = NOMAD.safety_distance_m
    #: Extra angular spread of each reading (deg): 0 puts it on the sensor axis; ~11 spreads it over the
    #: sensor's share of the circle (22.5 / 2). [tuned]
    beam_half_deg: float = 11.25
    #: Hysteresis thresholds on the [0, 1] density: blocked above tau_high, free below tau_low. [tuned]
    tau_low: float = 0.4
    tau_high: float = 0.6
    #: A valley wider than this many sectors is "wide". [tuned]
    s_max: int = 16
    #: Cost weights: target direction, current heading, previous direction [Ulrich & Borenstein: 5, 2, 2].
    mu1: float = 5.0
    mu2: float = 2.0
    mu3: float = 2.0
    #: Turning radius of the trajectory mask (m); 0: the synchro drive turns in place, no mask.
    turn_radius_m: float = 0.0

    def __post_init__(self) -> None:
        if not (0 < self.sector_deg <= 45 and abs(360.0 / self.sector_deg - round(360.0 / self.sector_deg)) < 1e-9):
            raise ValueError("sector_deg must divide 360 and be in (0, 45]")
        if not (self.window_m > 0 and 0 <= self.tau_low <= self.tau_high <= 1 and self.s_max >= 1):
            raise ValueError("need window_m > 0, 0 <= tau_low <= tau_high <= 1, s_max >= 1")
        if not (self.mu1 > self.mu2 + self.mu3 and self.mu2 >= 0 and self.mu3 >= 0):
            raise ValueError("VFH+ is goal-oriented only with mu1 > mu2 + mu3")
        if self.turn_radius_m < 0 or self.beam_half_deg < 0:
            raise ValueError("turn_radius_m and beam_half_deg must be >= 0")

    @property
    def n_sectors(self) -> int:
        return round(360.0 / self.sector_deg)

    @property
    def enlarged_m(self) -> float:
        """r_{r+s}: the robot radius plus the safety distance."""
        return self.robot_radius_m + self.safety_m


def sector_angles(config: VfhConfig) -> np.ndarray:
    """Goal-relative angle (deg) of each sector's centre: sector k looks at k * alpha."""
    return np.arange(config.n_sectors) * config.sector_deg


def _offset(a_deg, b_deg) -> np.ndarray:
    """Signed angle from b to a (deg) in [-180, 180)."""
    return (np.asarray(a_deg, dtype=float) - b_deg + 180.0) % 360.0 - 180.0


def enlargement_deg(ranges_m: np.ndarray, config: VfhConfig) -> np.ndarray:
    """gamma_i = asin((R + d_s) / (rho_i + R)) for each reading (90 deg when the robot touches it)."""
    centre = np.asarray(ranges_m, dtype=float) + config.robot_radius_m
    return np.degrees(np.arcsin(np.clip(config.enlarged_m / np.maximum(centre, 1e-9), 0.0, 1.0)))


def primary_histogram(ranges_m: np.ndarray, config: VfhConfig,
                      angles_deg: np.ndarray = RANGE_ANGLES_DEG) -> np.ndarray:
    """H_p: for each sector the largest magnitude of the enlarged readings covering it, in [0, 1]."""
    rho = np.asarray(ranges_m, dtype=float)
    magnitude = np.clip(1.0 - (rho / config.window_m) ** 2, 0.0, 1.0)
    spread = enlargement_deg(rho, config) + config.beam_half_deg
    cover = np.abs(_offset(sector_angles(config)[:, None], np.asarray(angles_deg)[None, :])) <= spread[None, :] + 1e-9
    return np.max(np.where(cover, magnitude[None, :], 0.0), axis=1)


def binary_histogram(primary: np.ndarray, previous: np.ndarray | None, config: VfhConfig) -> np.ndarray:
    """H_b (True = blocked) with hysteresis; ``previous`` None means no memory (free between thresholds)."""
    blocked = primary > config.tau_high
    between = (primary >= config.tau_low) & ~blocked
    if previous is not None:
        blocked = blocked | (between & previous)
    return blocked


def masked_histogram(binary: np.ndarray, ranges_m: np.ndarray, heading_deg: float, config: VfhConfig,
                     angles_deg: np.ndarray = RANGE_ANGLES_DEG) -> np.ndarray:
    """H_m: also block the sectors the turning circles cannot reach past an obstacle (VFH+ section 3).

    ``heading_deg`` is the current direction of travel (goal-relative). With ``turn_radius_m == 0`` the
    robot turns in place and H_m = H_b.
    """
    r = config.turn_radius_m
    if r <= 0:
        return binary.copy()
    theta = math.radians(heading_deg)
    right = np.array([r * math.sin(theta), -r * math.cos(theta)])
    left = -right
    rho = np.asarray(ranges_m, dtype=float)
    a = np.radians(np.asarray(angles_deg, dtype=float))
    centre = rho + config.robot_radius_m
    cells = np.column_stack([centre * np.cos(a), centre * np.sin(a)])
    in_window = rho < config.window_m
    off = _offset(np.asarray(angles_deg), heading_deg)
    reach = r + config.enlarged_m
    limit_right, limit_left = -180.0, 180.0
    for k in np.flatnonzero(in_window):
        if off[k] <= 0 and np.hypot(*(cells[k] - right)) < reach:
            limit_right = max(limit_right, off[k])
        if off[k] >= 0 and np.hypot(*(cells[k] - left)) < reach:
            limit_left = min(limit_left, off[k])
    sector_off = _offset(sector_angles(config), heading_deg)
    reachable = (sector_off >= limit_right) & (sector_off <= limit_left)
    return binary | ~reachable


def valleys(blocked: np.ndarray) -> list[tuple[int, int]]:
    """Runs of free sectors as ``(first, length)``, counter-clockwise, wrapping round; [] if all blocked.

    An all-free histogram is one valley ``(0, n)``.
    """
    n = len(blocked)
    free = ~np.asarray(blocked, dtype=bool)
    if not free.any():
        return []
    if free.all():
        return [(0, n)]
    start = int(np.flatnonzero(~free)[0])  # rotate so that the scan starts on a blocked sector
    runs: list[tuple[int, int]] = []
    first, length = 0, 0  # the current run's first sector, read only once the run has a length
    for step in range(1, n + 1):
        k = (start + step) % n
        if free[k]:
            first = k if length == 0 else first
            length += 1
        elif length:
            runs.append((first, length))
            length = 0
    if length:
        runs.append((first, length))
    return runs


def candidates(runs: list[tuple[int, int]], target: float, n: int, s_max: int) -> list[float]:
    """Candidate directions (in sectors, possibly fractional) of the valleys, VFH+ section 4."""
    out: list[float] = []
    for first, length in runs:
        if length >= n:
            return [target % n]
        last = first + length - 1
        if length <= s_max:
            out.append(((first + last) / 2.0) % n)
            continue
        c_right, c_left = first + s_max / 2.0, last - s_max / 2.0
        out += [c_right % n, c_left % n]
        t = first + (target - first) % n  # the target unwrapped into the valley's span
        if c_right <= t <= c_left:
            out.append(t % n)
    return out


def sector_distance(a: float, b: float, n: int) -> float:
    """Circular distance between two (fractional) sectors, in sectors."""
    d = abs(a - b) % n
    return min(d, n - d)


def cost(c: float, target: float, heading: float, previous: float, n: int, config: VfhConfig) -> float:
    """g(c) = mu1 D(c, target) + mu2 D(c, heading) + mu3 D(c, previous), all in sectors."""
    return (config.mu1 * sector_distance(c, target, n) + config.mu2 * sector_distance(c, heading, n)
            + config.mu3 * sector_distance(c, previous, n))


class VfhController:
    """VFH+ with hysteresis memory and the previous direction kept within a trial."""

    event_source = "baseline"

    def __init__(self, config: VfhConfig = VfhConfig(), sensing: SensingConfig = DEFAULT_SENSING):
        self.config = config
        self.sensing = sensing
        self.reset()

    def reset(self) -> None:
        self.previous_blocked: np.ndarray | None = None  # H_b of the last step...
        self.previous_bearing = 0.0  # ...whose sector 0 looked along this absolute bearing
        self.previous_abs: float | None = None  # the last commanded direction, absolute (odometry frame)

    def _memory(self, bearing_deg: float) -> np.ndarray | None:
        """Last step's H_b turned into this step's goal-relative sectors."""
        if self.previous_blocked is None:
            return None
        shift = round(float(wrap_deg(bearing_deg - self.previous_bearing)) / self.config.sector_deg)
        return np.roll(self.previous_blocked, -shift)

    def decide(self, situation: Situation, reinforcement: Reinforcement | None = None) -> float:
        cfg = self.config
        n, alpha = cfg.n_sectors, cfg.sector_deg
        ranges = free_ranges(situation, self.sensing)
        heading = travel_deg(situation)
        primary = primary_histogram(ranges, cfg)
        binary = binary_histogram(primary, self._memory(situation.goal_bearing_deg), cfg)
        masked = masked_histogram(binary, ranges, heading, cfg)
        self.previous_blocked, self.previous_bearing = binary, situation.goal_bearing_deg
        prev_deg = heading if self.previous_abs is None else float(wrap_deg(self.previous_abs
                                                                            - situation.goal_bearing_deg))
        h, p = (heading % 360.0) / alpha, (prev_deg % 360.0) / alpha
        options = candidates(valleys(masked), 0.0, n, cfg.s_max)
        if options:
            best = min(options, key=lambda c: (cost(c, 0.0, h, p, n, cfg), sector_distance(c, 0.0, n)))
        else:  # everything blocked: the least dense sector, nearest the goal on a tie
            best = float(min(range(n), key=lambda k: (primary[k], sector_distance(k, 0.0, n))))
        out = direction(best * alpha)
        self.previous_abs = float(wrap_deg(situation.goal_bearing_deg + out))
        return out
