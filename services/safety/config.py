"""Every parameter of the safety service, declared and documented once (docs/safety.md)."""

from __future__ import annotations

from dataclasses import dataclass

from runtime import settings
from services.robot import NOMAD


@dataclass(frozen=True)
class SafetyConfig:
    #: Stop when any in-sector range reading is nearer than this (m, from the robot's surface, as the
    #: rangers measure). Note the sonar's blind zone (0.15 m) is above the default: near obstacles are the
    #: infrared's and the bumpers' job, which is why both are checked.
    safety_distance_m: float = NOMAD.safety_distance_m
    #: Half-angle (deg) of the front sector around the direction of travel (``scan.odom.theta_deg``).
    #: Sensor ``i`` (along ``turret + 22.5 i``) is in front when within this angle, bounds included:
    #: 45 deg covers the 5 rangers nearest the heading when the turret is aligned with it.
    front_half_angle_deg: float = 45.0
    #: How far the body backs up after an emergency stop (m).
    retract_m: float = 0.10
    #: Never retract into something: the retraction is cut to the free space measured behind (rear
    #: sector, same half-angle) minus the safety distance. False: always ``retract_m``.
    limit_retract_by_rear: bool = True
    #: Check the infrared / sonar readings (the bumpers are always checked).
    use_ir: bool = True
    use_sonar: bool = True
    #: Every forwarded MotorCommand translates this far (the paper's 10 inches).
    step_m: float = NOMAD.step_m
    #: Liveliness name of the service whose actions are gated (TESEO's learner or a baseline).
    learner_service: str = "learner"
    #: Fail-safe at start-up: forward nothing until the learner's liveliness token has been seen.
    require_learner: bool = True
    #: A motion in progress when the learner's token goes is stopped at the next sub-step (no retraction):
    #: the robot does not go on moving on a decision nobody is there to follow up.
    stop_when_learner_lost: bool = True

    def __post_init__(self) -> None:
        if self.safety_distance_m < 0 or self.retract_m < 0 or not 0 <= self.front_half_angle_deg <= 180:
            raise ValueError("need safety_distance_m >= 0, retract_m >= 0, 0 <= front_half_angle_deg <= 180")
        if not 0 < self.step_m <= 1.0:
            raise ValueError("step_m must be in (0, 1] m")

    @classmethod
    def from_extra(cls, extra: dict[str, str], prefix: str = "safety.") -> SafetyConfig:
        """Overrides from ``ServiceOptions.extra`` (e.g. ``safety.retract_m=0.05``; runtime/settings.py)."""
        return settings.from_extra(cls(), extra, "safety", prefix)
