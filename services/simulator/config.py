"""Every constant of the simulated body, in one typed, documented place.

Noise levels are the ones at ``noise_scale = 1`` (``ServiceOptions.noise_scale``
multiplies all of them; 0 gives perfect sensors and odometry). Any field can
be overridden from the command line with ``--extra sim.<field>=<value>``
(see :meth:`SimConfig.from_extra`).
"""

from __future__ import annotations

from dataclasses import dataclass

from runtime import settings

LOCALISERS = ("none", "heading", "pose")


@dataclass(frozen=True)
class SimConfig:
    # -- drive ------------------------------------------------------------------------------------
    #: A commanded translation is split into ceil(distance / substep_max_m) equal sub-steps
    #: (8 for the 10-inch step); each ends with a scan that safety answers.
    substep_max_m: float = 0.0325
    #: Translation speed (m/s): paces sub-steps in realtime mode and sets the turret's time per sub-step.
    speed_mps: float = 0.5
    #: Max turret rate (deg/s) while translating; None: the turret tracks the goal with no lag.
    turret_max_rate_dps: float | None = None

    # -- rangers ----------------------------------------------------------------------------------
    #: Height of the ranger beams above the floor (every obstacle is taller).
    sensor_height_m: float = 0.3
    #: Sonar beam cone: rays spread over +-sonar_cone_half_deg; the reading is the nearest echo.
    sonar_cone_half_deg: float = 12.0
    sonar_cone_rays: int = 5
    #: Sonar range noise: Gaussian, standard deviation as a fraction of the range.
    sonar_noise: float = 0.01
    #: Probability that a sonar reading is a lost echo (reported as the maximum range).
    sonar_lost_echo_p: float = 0.02
    #: A sonar ray that meets a ``specular`` surface at an incidence angle (from the surface normal)
    #: larger than this gets no echo: the sound is reflected away.
    specular_incidence_limit_deg: float = 30.0
    #: Infrared range noise: Gaussian, standard deviation as a fraction of the range.
    ir_noise: float = 0.03

    # -- bumpers ----------------------------------------------------------------------------------
    #: A gap below this (m) between the body and an obstacle is a contact.
    contact_eps_m: float = 1e-4
    #: A bumper feels a contact within +-this of its direction (18 deg apart: sectors overlap by 1 deg).
    bumper_half_width_deg: float = 10.0

    # -- dead reckoning (uniform errors, drawn once per motion; bounds, not standard deviations) ---
    #: Translation measured by the encoders = true translation * (1 + e), |e| <= odom_scale_error.
    odom_scale_error: float = 0.01
    #: Steering error per motion: true turn = commanded turn * (1 + f) + g, |f| <= odom_steer_error,
    #: |g| <= odom_heading_error_deg. The odometry believes the commanded heading.
    odom_steer_error: float = 0.01
    odom_heading_error_deg: float = 0.5
    #: What corrects the dead reckoning after each motion (the body still moves with the errors above):
    #: "none" (the paper's robot), "heading" (a perfect compass: the odometry's heading is the true one)
    #: or "pose" (a perfect localiser: the odometry is the true pose). It measures what the belief costs.
    localiser: str = "none"

    # -- obstacle heights for the 3-D scene (only need to exceed sensor_height_m) ----------------
    wall_height_m: float = 1.0
    post_height_m: float = 1.0
    box_height_m: float = 0.6

    # -- adapter ----------------------------------------------------------------------------------
    #: Lockstep: how long the body waits for a sub-step's verdict before it stops (fail-safe).
    #: Realtime: the longest a sub-step may stay unanswered.
    verdict_timeout_s: float = 2.0

    def __post_init__(self) -> None:
        if self.localiser not in LOCALISERS:
            raise ValueError(f"SimConfig.localiser must be one of {LOCALISERS}, not {self.localiser!r}")

    def with_overrides(self, overrides: dict, prefix: str = "") -> SimConfig:
        """This configuration with ``{"<field>": value}`` applied (:func:`runtime.settings.with_settings`: an
        unknown field or a value of the wrong kind is an error naming the known ones)."""
        return settings.with_settings(self, overrides, "simulator", prefix)

    @classmethod
    def from_extra(cls, extra: dict[str, str], prefix: str = "sim.") -> SimConfig:
        """The defaults with the ``sim.<field>=<value>`` entries of ``ServiceOptions.extra`` (runtime/settings.py)."""
        return settings.from_extra(cls(), extra, "simulator", prefix)
