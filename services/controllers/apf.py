"""Artificial potential field (Khatib 1986) on the 16 decoded ranges.

The goal attracts with a constant-magnitude force ``k_att`` along the goal vector (direction 0 in the
situation's goal-relative frame); each of the 16 free ranges ``rho_i`` (m, from the robot's surface,
decoded by :func:`services.controllers.controller.free_ranges`) nearer than the influence distance
``rho_0`` repels along the opposite of its direction with Khatib's magnitude::

    F_rep,i = eta (1 / rho_i - 1 / rho_0) / rho_i ** 2        (rho_i < rho_0, else 0)

The command is the direction of the total force; the body then steps its fixed 0.254 m that way.
Only the ratio ``eta / k_att`` shapes the field, so ``k_att`` stays 1 and ``eta`` is tuned.

Known failure modes, kept on purpose (this is the baseline, not a fixed version of it): local minima
where the repulsion cancels the attraction (a dead end facing the goal: the robot stalls or oscillates
in front of it), and oscillation in narrow passages where the two walls' forces alternate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from schemas import Reinforcement, Situation
from services.controllers.controller import DEFAULT_SENSING, RANGE_ANGLES_DEG, direction, free_ranges
from services.sensing.core import SensingConfig


@dataclass(frozen=True)
class ApfConfig:
    """APF parameters.

    ``eta`` and ``rho_0_m`` are FROZEN: tuned once by grid search on the world ``tuning_room`` (never on the
    office worlds) and not touched since. Reproduce with
    ``.venv/bin/python bench/tune_baselines.py --controller apf`` (winner eta=0.003 rho_0_m=0.5; the
    printout is in docs/baselines.md).
    """

    #: Gain of the attractive force (a unit vector toward the goal times this).
    k_att: float = 1.0
    #: Gain of each repulsive force (m^3 per unit of k_att). [tuned on tuning_room]
    eta: float = 0.003
    #: Influence distance: readings at or beyond it do not repel (m, from the robot's surface). [tuned]
    rho_0_m: float = 0.5
    #: Floor on a reading before it enters 1/rho: keeps the force finite at contact (m).
    rho_min_m: float = 0.02
    #: Below this total force the field is a local minimum: fall back to the goal direction.
    min_force: float = 1e-9

    def __post_init__(self) -> None:
        if not (self.k_att > 0 and self.eta >= 0 and self.rho_0_m > self.rho_min_m > 0):
            raise ValueError("need k_att > 0, eta >= 0 and rho_0_m > rho_min_m > 0")


def repulsion(ranges_m: np.ndarray, config: ApfConfig) -> np.ndarray:
    """Magnitude of each reading's repulsive force (0 at or beyond ``rho_0``)."""
    rho = np.maximum(np.asarray(ranges_m, dtype=float), config.rho_min_m)
    magnitude = config.eta * (1.0 / rho - 1.0 / config.rho_0_m) / rho ** 2
    return np.where(rho < config.rho_0_m, magnitude, 0.0)


def total_force(ranges_m: np.ndarray, config: ApfConfig) -> np.ndarray:
    """Attraction along +x (the goal vector) plus every reading's repulsion, in the goal-relative frame."""
    angles = np.radians(RANGE_ANGLES_DEG)
    rep = repulsion(ranges_m, config)
    return np.array([config.k_att - np.sum(rep * np.cos(angles)), -np.sum(rep * np.sin(angles))])


class ApfController:
    """Steps along the total force of the field; stateless (``reset`` does nothing)."""

    event_source = "baseline"

    def __init__(self, config: ApfConfig = ApfConfig(), sensing: SensingConfig = DEFAULT_SENSING):
        self.config = config
        self.sensing = sensing

    def reset(self) -> None:
        pass

    def decide(self, situation: Situation, reinforcement: Reinforcement | None = None) -> float:
        fx, fy = total_force(free_ranges(situation, self.sensing), self.config)
        if math.hypot(fx, fy) < self.config.min_force:
            return 0.0
        return direction(math.degrees(math.atan2(fy, fx)))
