"""The simulated Nomad 200 (pure core: no Zenoh, no clock; seeded noise).

:class:`Body` is the robot's body in one world. One control step is a motion,
driven sub-step by sub-step so that the adapter can put the safety handshake
between sub-steps::

    body.begin(heading_deg, distance_m)      # steer (base and bumpers turn with the wheels)
    while not body.motion_done:
        reading = body.substep()             # translate one sub-step, turn the turret, scan
        if safety_says_stop(reading):
            body.stop(retract_m)             # stop now, back up retract_m (collision-checked)
    outcome = body.finish()                  # what the StepReport says
    settled = body.scan()                    # the scan sensing codes into the next situation

:meth:`Body.step` runs the same loop with a verdict callback (tests, bench).

Frames: ``truth`` is the world pose; ``odom`` is what dead reckoning believes
(equal to the truth at reset, then drifting). The goal and the turret angle
are in the odometry frame, as the robot knows them; the rays are cast from the
true pose along the turret's true direction.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from services.robot import NOMAD, wrap_deg
from services.simulator.beacon import BeaconNoise, Sighting, beacon_range, sight
from services.simulator.config import SimConfig

# The protocol's rules live in contract.py (no pybullet, so a bridge can import them); re-exported for
# the callers that import them from the core.
from services.simulator.contract import (  # noqa: F401
    command_rejection,
    reset_rejection,
    substep_count,
    verdict_rejection,
)
from services.simulator.geometry import ContactModel
from services.simulator.scene import IR, SONAR, Scene
from services.simulator.world import World, primitives

Pose = tuple[float, float, float]  # x, y (m), theta (deg)
_INSET = 0.01  # m: rays start this far inside the robot's surface; ranges are still from the surface


@dataclass(frozen=True)
class Reading:
    """One scan: what a Scan message carries (ranges from the robot's surface)."""

    sonar_m: np.ndarray  # (16,), sensor i along turret_deg + 22.5 i
    ir_m: np.ndarray  # (16,)
    bumpers: np.ndarray  # (20,) bool, bumper k at heading + 18 k
    odom: Pose
    turret_deg: float  # odometry frame
    substep: int = 0


@dataclass(frozen=True)
class StepOutcome:
    """What one motion did (a StepReport, plus the ground truth for GroundTruth)."""

    travelled_m: float  # forward translation, as the encoders measured it (before any retraction)
    commanded_m: float
    clearance_m: float  # min of every sonar and every detecting infrared reading over the sub-step scans
    collision: bool  # the translation was stopped by a contact
    stopped: bool  # safety (or a missed verdict) stopped the motion
    retracted_m: float  # backwards translation, as the encoders measured it
    substeps: int
    odom: Pose
    truth: Pose
    path_m: float  # true distance covered, forward plus retraction
    #: the obstacles the body touched when a contact stopped the translation (World.obstacles() names,
    #: "posts[0]"); empty without a collision. Ground truth: what the bumpers hit, which no reading names.
    hit: tuple[str, ...] = ()
    #: the pressed bumpers' mean direction (deg) from the heading when the contact stopped the translation
    contact_deg: float | None = None


#: A verdict callback for :meth:`Body.step`: given a sub-step reading, None to continue or retract_m to stop.
Verdict = Callable[[Reading], float | None]


class Body:
    def __init__(self, world: World, config: SimConfig | None = None, *, noise_scale: float = 1.0,
                 seed: int = 0, gui: bool = False):
        self.config = config or SimConfig()
        if noise_scale < 0:
            raise ValueError("noise_scale must be >= 0")
        self.noise_scale = noise_scale
        self.scene = Scene(world, self.config, gui=gui)
        self._set_world(world)
        c = self.config
        ranger = np.radians(NOMAD.ranger_angles_deg)
        self._axis0 = np.column_stack([np.cos(ranger), np.sin(ranger)])  # sensor axes at turret angle 0
        offsets = np.radians(np.linspace(-c.sonar_cone_half_deg, c.sonar_cone_half_deg, c.sonar_cone_rays)
                             if c.sonar_cone_rays > 1 else np.zeros(1))
        cone = (ranger[:, None] + offsets[None, :]).ravel()
        self._cone0 = np.column_stack([np.cos(cone), np.sin(cone)])  # every sonar ray, sensor-major
        self._cone_sensor = np.repeat(np.arange(len(ranger)), len(offsets))
        self._ranges_key: tuple | None = None
        self._ranges: tuple[np.ndarray, np.ndarray]  # the true ranges at _ranges_key, once it is set
        self._bumper_deg = NOMAD.bumper_angles_deg
        self._beacon_noise = BeaconNoise(c.beacon_bearing_noise_deg, c.beacon_range_noise, c.beacon_miss_p,
                                         c.beacon_measures_range)
        self._cos_specular = math.cos(math.radians(c.specular_incidence_limit_deg))
        self._sonar_min, self._sonar_max = NOMAD.sonar_range_m
        self._ir_max = NOMAD.ir_range_m[1]
        self.seed(seed)
        self._moving = self._collision = self._stopped = False
        self._hit: tuple[str, ...] = ()
        self._k = self._n_sub = 0
        self._sub_len = self.config.substep_max_m
        self._scale = 1.0
        self.turret_deg = 0.0
        self.reset((world.goal.x, world.goal.y))

    # -- world and reset ------------------------------------------------------------------------
    def _set_world(self, world: World) -> None:
        self.world = world
        self._prims = primitives(world)
        self.contact = ContactModel(self._prims, NOMAD.radius_m)
        self._names = [name for name, _ in world.obstacles()]

    def load_world(self, world: World) -> None:
        """Replace the world (the body is then reset to its start)."""
        self.scene.load(world)
        self._set_world(world)
        self._ranges_key = None
        self.reset((world.goal.x, world.goal.y))

    def seed(self, seed: int) -> None:
        """Reseed the noise: independent streams for the rangers, for dead reckoning and for the beacon
        (a SeedSequence's children depend on their index only, so the first two are as without a beacon)."""
        sensor_seq, odom_seq, beacon_seq = np.random.SeedSequence(seed).spawn(3)
        self._sensor_rng = np.random.default_rng(sensor_seq)
        self._odom_rng = np.random.default_rng(odom_seq)
        self._beacon_rng = np.random.default_rng(beacon_seq)

    @property
    def beacon_range_m(self) -> float | None:
        """The beacon sensor's range when the goal is a beacon (SimConfig.beacon_range_m, else the world's)."""
        return beacon_range(self.world, self.config.beacon_range_m)

    def beacon(self) -> Sighting | None:
        """The beacon sensor's reading at the current pose (None: the body has none), section VIII."""
        range_m = self.beacon_range_m
        if range_m is None:
            return None
        return sight(self._prims, tuple(self.truth), tuple(self.goal), range_m, self._beacon_noise,
                     self._beacon_rng, self.noise_scale)

    def reset(self, goal: tuple[float, float], pose: Pose | None = None, seed: int | None = None) -> Reading:
        """Put the body at ``pose`` (default: the world's start); odometry := truth; turret at ``goal``.

        ``goal`` is in the odometry frame, which equals the world frame right after a reset.
        Raises ValueError if the pose overlaps an obstacle. Returns the settled scan.
        """
        if self._moving:
            raise RuntimeError("reset during a motion")
        if pose is None:
            pose = (self.world.start.x, self.world.start.y, self.world.start.theta_deg)
        gap, owner = self.contact.clearance(np.array(pose[:2], dtype=float))
        if gap < -1e-9:
            raise ValueError(f"pose ({pose[0]}, {pose[1]}) overlaps {self._names[owner]}")
        if seed is not None:
            self.seed(seed)
        self.truth = np.array([pose[0], pose[1], wrap_deg(pose[2])], dtype=float)
        self.odom = self.truth.copy()
        self.goal = np.array(goal, dtype=float)
        self.turret_deg = self._goal_bearing(self.turret_deg)
        self._set_anchor()
        self._sync_scene()
        return self.scan()

    def _goal_bearing(self, fallback: float) -> float:
        d = self.goal - self.odom[:2]
        if math.hypot(d[0], d[1]) < 1e-9:
            return fallback
        return float(wrap_deg(math.degrees(math.atan2(d[1], d[0]))))  # a float in, a float out

    def _sync_scene(self, trail: bool = False) -> None:
        x, y, theta = self.truth
        self.scene.set_robot_pose(x, y, theta, trail=trail)

    # -- sensing --------------------------------------------------------------------------------
    def _true_ranges(self) -> tuple[np.ndarray, np.ndarray]:
        """Noise-free (sonar nearest echo or inf, infrared distance or inf) at the current true pose.

        Cached per pose: the settled scan after a motion re-reads the pose of the last sub-step.
        """
        x, y, theta = self.truth
        key = (x, y, self.turret_deg + theta - self.odom[2])
        if key == self._ranges_key:
            return self._ranges
        base = math.radians(key[2])
        c, s = math.cos(base), math.sin(base)
        rot = np.array([[c, s], [-s, c]])  # rotates row vectors by +base
        axis = self._axis0 @ rot
        sensors = axis * NOMAD.radius_m + (x, y)
        # Each ray starts _INSET behind its sensor, inside the body (which no ray can hit), so that a
        # ranger touching a wall still sees it; the range is then measured from the sensor.
        dirs = self._cone0 @ rot
        sonar = self.scene.cast(sensors[self._cone_sensor] - _INSET * dirs, dirs, self._sonar_max + _INSET, SONAR,
                                self._cos_specular)
        sonar = (sonar.reshape(len(axis), -1).min(axis=1) - _INSET).clip(0.0)
        ir = (self.scene.cast(sensors - _INSET * axis, axis, self._ir_max + _INSET, IR) - _INSET).clip(0.0)
        self._ranges_key, self._ranges = key, (sonar, ir)
        return sonar, ir

    def scan(self, substep: int = 0) -> Reading:
        """Read every ranger and bumper at the current pose (48 noise draws, whatever the geometry)."""
        c, ns = self.config, self.noise_scale
        nearest, ir_dist = self._true_ranges()
        n = len(nearest)
        noise = self._sensor_rng.standard_normal(2 * n)
        lost = self._sensor_rng.random(n) < c.sonar_lost_echo_p * ns
        sonar = nearest * (1.0 + (c.sonar_noise * ns) * noise[:n])
        sonar[lost | ~np.isfinite(nearest)] = self._sonar_max
        ir = ir_dist * (1.0 + (c.ir_noise * ns) * noise[n:])
        ir[~np.isfinite(ir_dist)] = self._ir_max
        return Reading(sonar.clip(self._sonar_min, self._sonar_max), ir.clip(0.0, self._ir_max), self._bumpers(),
                       (float(self.odom[0]), float(self.odom[1]), float(self.odom[2])), float(self.turret_deg),
                       substep)

    def _set_anchor(self) -> None:
        """Remember the gap at this pose: gap(p) >= gap(anchor) - |p - anchor| lets scans skip contact tests."""
        self._anchor = self.truth[:2].copy()
        self._anchor_gap = self.contact.clearance(self._anchor)[0]

    def _bumpers(self) -> np.ndarray:
        pressed = np.zeros(len(self._bumper_deg), dtype=bool)
        p = self.truth[:2]
        if self._anchor_gap - math.hypot(p[0] - self._anchor[0], p[1] - self._anchor[1]) > self.config.contact_eps_m:
            return pressed
        angles, _ = self.contact.contacts(p, self.config.contact_eps_m)
        if len(angles):
            rel = angles[:, None] - self.truth[2] - self._bumper_deg[None, :]
            off = np.abs((rel + 180.0) % 360.0 - 180.0)
            pressed = (off <= self.config.bumper_half_width_deg).any(axis=0)
        return pressed

    def touching(self) -> list[str]:
        """Names of the obstacles the body touches now (``walls[3]``)."""
        _, owners = self.contact.contacts(self.truth[:2], self.config.contact_eps_m)
        return sorted({self._names[o] for o in owners})

    # -- motion ---------------------------------------------------------------------------------
    @property
    def moving(self) -> bool:
        return self._moving

    @property
    def motion_done(self) -> bool:
        return self._k >= self._n_sub or self._collision or self._stopped

    def begin(self, heading_deg: float, distance_m: float) -> None:
        """Steer to ``heading_deg`` (odometry frame) and prepare ``distance_m`` of translation in sub-steps."""
        if self._moving:
            raise RuntimeError("a motion is in progress")
        if not (distance_m > 0.0 and math.isfinite(distance_m)):
            raise ValueError("distance_m must be > 0")
        c, ns = self.config, self.noise_scale
        f, g, e = self._odom_rng.uniform(-1.0, 1.0, 3)
        turn = wrap_deg(heading_deg - self.odom[2])
        true_turn = turn * (1.0 + f * c.odom_steer_error * ns) + g * c.odom_heading_error_deg * ns
        self.truth[2] = wrap_deg(self.truth[2] + true_turn)
        self.odom[2] = self.truth[2] if c.localiser != "none" else wrap_deg(heading_deg)
        self._scale = 1.0 + e * c.odom_scale_error * ns
        self._n_sub = substep_count(distance_m, c.substep_max_m)
        self._sub_len = distance_m / self._n_sub
        self._commanded = distance_m
        self._k = 0
        self._true_fwd = self._odom_fwd = self._true_back = self._odom_back = 0.0
        self._collision = self._stopped = False
        self._hit = ()
        self._contact_deg: float | None = None
        self._clearance = math.inf
        t = math.radians(self.truth[2])
        self._u = np.array([math.cos(t), math.sin(t)])
        self._free = self.contact.sweep(self.truth[:2], self._u, distance_m)  # heading is fixed: one sweep
        self._set_anchor()
        self._moving = True
        self._sync_scene()

    def _translate(self, move: float, sign: float) -> None:
        """Move ``move`` metres along the true heading (sign -1: backwards); odometry integrates its own belief."""
        self.truth[:2] += (sign * move) * self._u
        if self.config.localiser == "pose":
            self.odom[:2] = self.truth[:2]
            return
        o = math.radians(self.odom[2])
        self.odom[:2] += (sign * move * self._scale) * np.array([math.cos(o), math.sin(o)])

    def _turn_turret(self) -> None:
        target = self._goal_bearing(self.turret_deg)
        delta = wrap_deg(target - self.turret_deg)
        rate = self.config.turret_max_rate_dps
        if rate is not None:
            limit = rate * self._sub_len / self.config.speed_mps
            delta = max(-limit, min(limit, delta))
        self.turret_deg = float(wrap_deg(self.turret_deg + delta))  # a float in, a float out

    def substep(self) -> Reading:
        """Translate one sub-step (stopping at a contact), turn the turret to the goal, scan."""
        if not self._moving or self.motion_done:
            raise RuntimeError("no sub-step left in this motion")
        move = max(0.0, min(self._sub_len, self._free - self._true_fwd))
        self._translate(move, 1.0)
        self._true_fwd += move
        self._odom_fwd += move * self._scale
        if move < self._sub_len - 1e-12:
            if not self._collision:
                self._hit = tuple(self.touching())
            self._collision = True
        self._k += 1
        self._turn_turret()
        self._sync_scene(trail=True)
        reading = self.scan(self._k)
        if self._collision and self._contact_deg is None and reading.bumpers.any():
            self._contact_deg = contact_direction(reading.bumpers, self._bumper_deg)
        detected = reading.ir_m[reading.ir_m < self._ir_max]
        self._clearance = min(self._clearance, float(reading.sonar_m.min()),
                              float(detected.min()) if len(detected) else math.inf)
        return reading

    def stop(self, retract_m: float = 0.0) -> None:
        """Stop the motion now and back up ``retract_m`` along the heading (stopping at a contact)."""
        if not self._moving:
            raise RuntimeError("no motion to stop")
        self._stopped = True
        if retract_m > 0.0:
            move = min(retract_m, self.contact.sweep(self.truth[:2], -self._u, retract_m))
            self._translate(move, -1.0)
            self._set_anchor()
            self._true_back += move
            self._odom_back += move * self._scale
            self._turn_turret()
            self._sync_scene(trail=True)

    def finish(self) -> StepOutcome:
        """End the motion and say what it did."""
        if not self._moving:
            raise RuntimeError("no motion to finish")
        self._moving = False
        return StepOutcome(
            travelled_m=float(self._odom_fwd), commanded_m=float(self._commanded),
            clearance_m=float(min(self._clearance, self._sonar_max)), collision=self._collision,
            stopped=self._stopped, retracted_m=float(self._odom_back), substeps=self._k,
            odom=(float(self.odom[0]), float(self.odom[1]), float(self.odom[2])),
            truth=(float(self.truth[0]), float(self.truth[1]), float(self.truth[2])),
            path_m=float(self._true_fwd + self._true_back), hit=self._hit, contact_deg=self._contact_deg)

    def step(self, heading_deg: float, distance_m: float = NOMAD.step_m,
             verdict: Verdict | None = None) -> tuple[StepOutcome, list[Reading], Reading]:
        """A whole motion: (outcome, sub-step readings, settled reading). ``verdict`` plays safety."""
        self.begin(heading_deg, distance_m)
        readings = []
        while not self.motion_done:
            reading = self.substep()
            readings.append(reading)
            retract = verdict(reading) if verdict is not None else None
            if retract is not None:
                self.stop(retract)
        outcome = self.finish()
        return outcome, readings, self.scan()

    @property
    def substep_m(self) -> float:
        """Length of one sub-step of the current (or last) motion."""
        return self._sub_len

    @property
    def true_pose(self) -> Pose:
        return (float(self.truth[0]), float(self.truth[1]), float(self.truth[2]))

    @property
    def odom_pose(self) -> Pose:
        return (float(self.odom[0]), float(self.odom[1]), float(self.odom[2]))

    def close(self) -> None:
        self.scene.close()


def contact_direction(pressed: np.ndarray, bumper_deg: np.ndarray) -> float:
    """The mean direction (deg, from the heading) of the pressed bumpers: where on the body the contact is."""
    a = np.radians(np.asarray(bumper_deg, dtype=float)[np.asarray(pressed, dtype=bool)])
    return float(wrap_deg(math.degrees(math.atan2(np.sin(a).sum(), np.cos(a).sum()))))


def trial_seed(base_seed: int, trial: int) -> int:
    """The noise seed of a trial when the reset does not give one: independent of earlier trials' lengths."""
    return int(np.random.SeedSequence([base_seed, trial]).generate_state(1)[0])
