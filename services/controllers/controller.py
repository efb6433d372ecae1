"""What every baseline controller shares: the contract, the range decoding, the registry.

A controller sees exactly what the learner sees — the :class:`Situation` (40 inputs, goal distance and
bearing from odometry, the odometry pose) and the :class:`Reinforcement` of the previous step — and
answers a direction of travel in degrees relative to the goal vector, in [-180, 180].
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from schemas import Reinforcement, Situation
from services.learner.reflexes import ranges_from_situation
from services.robot import wrap_deg
from services.sensing.core import SECTOR_DEG, SensingConfig

#: Goal-relative direction (deg) of each of the 16 decoded ranges: component i looks 22.5 i deg
#: counter-clockwise from the goal vector (the situation's layout).


#: Goal-relative direction (deg) of each of the 16 decoded ranges: component i looks 22.5 i deg
#: counter-clockwise from the goal vector (the situation's layout).
RANGE_ANGLES_DEG = np.arange(16) * SECTOR_DEG
DEFAULT_SENSING = SensingConfig()  # the default input coding (the sensing service may override it)


class Controller(Protocol):
    """A baseline: deterministic, no learning; state only within a trial."""

    #: The LearnerEvent source of its decisions: "reflex" for TESEO's reflexes, else "baseline".
    event_source: str

    def reset(self) -> None:
        """Forget the previous trial (called at every TrialControl start)."""

    def decide(self, situation: Situation, reinforcement: Reinforcement | None = None) -> float:
        """Direction of travel (deg, relative to the goal vector, in [-180, 180]) for ``situation``.

        ``reinforcement`` is the evaluator's verdict on the previous step (None at step 0).
        """


def free_ranges(situation: Situation, sensing: SensingConfig = DEFAULT_SENSING) -> np.ndarray:
    """Free range (m, from the robot's surface) along each of the 16 goal-relative directions.

    Decoded from the situation's 40 inputs exactly as the reflexes do
    (:func:`services.learner.reflexes.ranges_from_situation`: infrared where it sees something,
    sonar elsewhere), so every baseline perceives the same world as TESEO.
    """
    return ranges_from_situation(np.asarray(situation.x, dtype=float), sensing)


def travel_deg(situation: Situation) -> float:
    """Current direction of travel relative to the goal vector (synchro drive: the base heading)."""
    return float(wrap_deg(situation.odom.theta_deg - situation.goal_bearing_deg))


def direction(angle_deg: float) -> float:
    """An angle as an Action's ``direction_deg``: wrapped to [-180, 180)."""
    return float(wrap_deg(angle_deg))
