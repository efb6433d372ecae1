"""Sensing core: settled :class:`Scan` -> :class:`Situation`, the paper's 40 inputs (section II).

Pure: no Zenoh, no clock. ``SensingCore`` keeps only the current trial's goal and
the last coded step; :func:`encode` is the stateless coding itself.

Layout of ``x`` (every component in [0, 1], near 0 = very near obstacle / far goal):

* ``x[0:16]``  infrared, ``x[16:32]`` sonar. Component ``j`` looks along
  ``goal_bearing + 22.5 * j`` (counter-clockwise), so component 0 looks at the goal.
  The turret may lag behind the goal bearing, so the 16 readings (sensor ``i`` looks
  along ``turret + 22.5 * i``) are resampled at the goal-relative angles by circular
  linear interpolation between the two neighbouring sensors (after coding).
* ``x[32:40]`` coarse coding of ``f = exp(-dist / D)``: 8 triangular units centred
  at ``k / 7``; each unit falls to 0 at its neighbours' centres, so two units are
  active between centres and the units sum to 1 (a partition of unity).

See docs/sensing.md for the choices and the distances they give.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from runtime import settings
from schemas import (
    IR_MAX_M,
    N_INPUTS,
    N_RANGERS,
    SONAR_MAX_M,
    BeaconReading,
    Header,
    Point2D,
    Pose2D,
    Scan,
    Situation,
    TrialControl,
)
from services.robot import NOMAD, wrap_deg

SECTOR_DEG = 360.0 / N_RANGERS  # 22.5: the angle between neighbouring rangers and between components


@dataclass(frozen=True)
class SensingConfig:
    """Every constant of the input coding (docs/sensing.md explains each choice)."""

    #: Infrared is coded linearly, ``x = r / ir_max_m``: the IR only sees 0..0.6 m, where it matters.
    ir_max_m: float = IR_MAX_M
    #: Sonar blind zone: a reading at (or below) it is coded 0, "very near obstacle".
    sonar_min_m: float = NOMAD.sonar_range_m[0]
    sonar_max_m: float = SONAR_MAX_M
    #: L of the sonar coding ``x = (1 - exp(-(r - r_min) / L)) / (1 - exp(-(r_max - r_min) / L))``:
    #: most resolution within ~1.5 m; beyond ~3 m everything reads almost 1 (far walls do not matter).
    sonar_scale_m: float = 1.0
    #: D of the goal feature ``f = exp(-dist / D)``: unit centres k/7 fall at 7.8, 5.0, 3.4, 2.2,
    #: 1.3, 0.6 and 0 m, spanning the paper's 10-13 m trajectories with most units near the goal.
    goal_scale_m: float = 4.0
    #: Number of coarse-coding units (the paper's 8).
    n_goal_units: int = N_INPUTS - 2 * N_RANGERS

    def __post_init__(self) -> None:
        if not (self.ir_max_m > 0 and self.sonar_max_m > self.sonar_min_m >= 0):
            raise ValueError("need ir_max_m > 0 and sonar_max_m > sonar_min_m >= 0")
        if not (self.sonar_scale_m > 0 and self.goal_scale_m > 0 and self.n_goal_units >= 2):
            raise ValueError("need positive scales and at least 2 goal units")

    @classmethod
    def from_extra(cls, extra: dict[str, str], prefix: str = "sensing.") -> SensingConfig:
        """Overrides from ``ServiceOptions.extra`` (e.g. ``sensing.goal_scale_m=5``; runtime/settings.py)."""
        return settings.from_extra(cls(), extra, "sensing", prefix)


# -- the coding, stateless -------------------------------------------------------

def code_ir(ranges_m, config: SensingConfig = SensingConfig()) -> np.ndarray:
    """Infrared range -> [0, 1], linear."""
    return np.clip(np.asarray(ranges_m, dtype=float) / config.ir_max_m, 0.0, 1.0)


def code_sonar(ranges_m, config: SensingConfig = SensingConfig()) -> np.ndarray:
    """Sonar range -> [0, 1], saturating exponential from the blind zone (0) to the maximum range (1)."""
    r = np.clip(np.asarray(ranges_m, dtype=float), config.sonar_min_m, config.sonar_max_m) - config.sonar_min_m
    span = config.sonar_max_m - config.sonar_min_m
    return np.clip(-np.expm1(-r / config.sonar_scale_m) / -math.expm1(-span / config.sonar_scale_m), 0.0, 1.0)


def decode_ir(coded, config: SensingConfig = SensingConfig()) -> np.ndarray:
    """Inverse of :func:`code_ir` (m)."""
    return np.clip(np.asarray(coded, dtype=float), 0.0, 1.0) * config.ir_max_m


def decode_sonar(coded, config: SensingConfig = SensingConfig()) -> np.ndarray:
    """Inverse of :func:`code_sonar` (m) on its range; 0 decodes to the blind zone, 1 to the maximum."""
    full = -math.expm1(-(config.sonar_max_m - config.sonar_min_m) / config.sonar_scale_m)
    u = np.clip(np.asarray(coded, dtype=float), 0.0, 1.0) * full
    return config.sonar_min_m - config.sonar_scale_m * np.log1p(-u)


def goal_feature(distance_m: float, config: SensingConfig = SensingConfig()) -> float:
    """The paper's inverse exponential of the goal distance: ``exp(-dist / D)`` in (0, 1]."""
    return math.exp(-max(distance_m, 0.0) / config.goal_scale_m)


def goal_unit_centres(config: SensingConfig = SensingConfig()) -> np.ndarray:
    return np.linspace(0.0, 1.0, config.n_goal_units)


def goal_units(distance_m: float, config: SensingConfig = SensingConfig()) -> np.ndarray:
    """Coarse coding of :func:`goal_feature`: triangular units reaching 0 at the neighbours' centres."""
    centres = goal_unit_centres(config)
    width = centres[1] - centres[0]
    return np.clip(1.0 - np.abs(goal_feature(distance_m, config) - centres) / width, 0.0, 1.0)


def resample(values, turret_deg: float, look_deg: float) -> np.ndarray:
    """Values of 16 sensors (sensor i along ``turret + 22.5 i``) at ``look + 22.5 j``, j = 0..15.

    Circular linear interpolation between the two sensors either side of each wanted angle.
    """
    v = np.asarray(values, dtype=float)
    n = len(v)
    u = (wrap_deg(look_deg - turret_deg) / SECTOR_DEG + np.arange(n)) % n
    i0 = np.floor(u).astype(int) % n
    frac = u - np.floor(u)
    return (1.0 - frac) * v[i0] + frac * v[(i0 + 1) % n]


def goal_geometry(odom: Pose2D, goal: Point2D) -> tuple[float, float]:
    """Dead-reckoned distance (m) and absolute bearing (deg, odometry frame) from the robot to the goal.

    At the goal itself the bearing is undefined; the robot's heading is used.
    """
    dx, dy = goal.x - odom.x, goal.y - odom.y
    distance = math.hypot(dx, dy)
    if distance < 1e-9:
        return 0.0, float(odom.theta_deg)
    return distance, float(wrap_deg(math.degrees(math.atan2(dy, dx))))


def situation_goal(situation: Situation) -> tuple[float, float]:
    """Where a situation puts the goal, in the odometry frame: the inverse of :func:`goal_geometry`
    (the trial's goal, or where the beacon last moved it)."""
    b = math.radians(situation.goal_bearing_deg)
    d, odom = situation.goal_distance_m, situation.odom
    return odom.x + d * math.cos(b), odom.y + d * math.sin(b)


def encode(scan: Scan, goal: Point2D, config: SensingConfig = SensingConfig()) -> tuple[np.ndarray, float, float]:
    """The 40 inputs of ``scan`` for ``goal``: ``(x, goal_distance_m, goal_bearing_deg)``."""
    distance, bearing = goal_geometry(scan.odom, goal)
    x = np.concatenate([resample(code_ir(scan.ir_m, config), scan.turret_deg, bearing),
                        resample(code_sonar(scan.sonar_m, config), scan.turret_deg, bearing),
                        goal_units(distance, config)])
    return np.clip(x, 0.0, 1.0), distance, bearing


# -- the stateful part: which trial, which goal, which step ------------------------

@dataclass(frozen=True)
class Drop:
    """A message the core refused: counted by the node as ``bus.reject(topic, kind, detail)``."""

    kind: str
    detail: str = ""


def _stamp0(robot: str) -> Callable[[int, int], Header]:
    return lambda trial, step: Header(robot=robot, trial=trial, step=step)


class SensingCore:
    """Codes the settled scans of the current trial; everything else is ignored or dropped.

    * substep scans: ignored (``None``), they are safety's;
    * a settled scan of a trial whose start was not seen: ``Drop("no_trial")``;
      of an older trial: ``stale_trial``; after the trial's end: ``trial_ended``;
    * a step already coded: ``duplicate``; an older step: ``stale_step``.
    """

    def __init__(self, config: SensingConfig = SensingConfig(),
                 header: Callable[[int, int], Header] | None = None):
        self.config = config
        self.header = header or _stamp0("r1")
        self.trial: int | None = None
        self.goal: Point2D | None = None  # the goal in the odometry frame, as the beacon last corrected it
        self.beacon = False  # the trial's goal is a beacon: each settled scan waits for its BeaconReading
        self.active = False
        self.last_step: int | None = None
        self._held: Scan | None = None  # a settled scan waiting for its BeaconReading
        self._readings: dict[int, BeaconReading] = {}  # BeaconReadings waiting for their scan, by step

    def on_trial(self, msg: TrialControl) -> Drop | None:
        t = msg.header.trial
        if msg.event == "start":
            if self.trial is not None and t <= self.trial:
                return Drop("stale_trial" if t < self.trial else "duplicate", f"start of trial {t} again")
            self.trial, self.goal, self.active, self.last_step = t, msg.goal, True, None
            self.beacon, self._held, self._readings = msg.beacon, None, {}
            return None
        if t != self.trial:
            return Drop("stale_trial", f"end of trial {t}, current {self.trial}")
        self.active = False
        return None

    def _check(self, what: str, t: int, n: int) -> Drop | None:
        if self.trial is None or t > self.trial:
            return Drop("no_trial", f"{what} of trial {t} before its start")
        if t < self.trial:
            return Drop("stale_trial", f"{what} of trial {t}, current {self.trial}")
        if not self.active:
            return Drop("trial_ended", f"{what} of trial {t} after its end")
        if self.last_step is not None and n <= self.last_step:
            return Drop("duplicate" if n == self.last_step else "stale_step",
                        f"{what} of step {n}, last coded {self.last_step}")
        return None

    def on_scan(self, scan: Scan) -> Situation | Drop | None:
        """The situation of a settled scan; None for a sub-step scan, or while its BeaconReading is due."""
        if scan.phase != "settled":
            return None
        t, n = scan.header.trial, scan.header.step
        if drop := self._check("settled scan", t, n):
            return drop
        if self.beacon and n not in self._readings:
            self._held = scan  # Zenoh does not order messages across keys: the reading may come second
            return None
        return self._code(scan, self._readings.pop(n, None))

    def on_beacon(self, reading: BeaconReading) -> Situation | Drop | None:
        """A BeaconReading(t, n): the situation of its settled scan if that came first, else None."""
        t, n = reading.header.trial, reading.header.step
        if drop := self._check("beacon reading", t, n):
            return drop
        if n in self._readings:
            return Drop("duplicate", f"beacon reading of step {n} again")
        self._readings = {k: v for k, v in self._readings.items() if k > n} | {n: reading}
        held = self._held
        if held is not None and held.header.trial == t and held.header.step == n:
            self._held = None
            return self._code(held, self._readings.pop(n))
        return None

    def _code(self, scan: Scan, reading: BeaconReading | None) -> Situation:
        assert self.goal is not None  # _check passed: the trial's start set its goal
        if reading is not None and reading.detected:
            self.goal = beacon_goal(scan.odom, reading, self.goal)
        t, n = scan.header.trial, scan.header.step
        x, distance, bearing = encode(scan, self.goal, self.config)
        self.last_step = n
        return Situation(header=self.header(t, n), x=[float(v) for v in x], goal_distance_m=distance,
                         goal_bearing_deg=bearing, odom=scan.odom)


def beacon_goal(odom: Pose2D, reading: BeaconReading, goal: Point2D) -> Point2D:
    """The goal in the odometry frame where a detection puts it (section VIII: "whenever TESEO detects the
    goal it uses the beaconing system; otherwise, it relies on dead-reckoning").

    The bearing is relative to the robot's heading, which the odometry knows; a bearing-only reading keeps
    the dead-reckoned distance. Moving the goal, not the robot, keeps the odometry (what the echo memory
    and the shortcuts are laid out in) continuous, and after the beacon is lost from view dead reckoning
    goes on from the corrected goal.
    """
    distance = reading.range_m if reading.range_m is not None else goal_geometry(odom, goal)[0]
    heading = math.radians(odom.theta_deg + reading.bearing_deg)
    return Point2D(x=odom.x + distance * math.cos(heading), y=odom.y + distance * math.sin(heading))
