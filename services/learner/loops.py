"""[ours] The loop escape: a robot back where it was hands the next steps to the reflexes.

A memoryless network can loop between modules whose rules point at each other (module j's move leads
into module m's region, m's back into j's). The paper's robot "never gets lost or trapped" (section
VII); the reflexes have the memory a module lacks (the travel direction, the goal's side, the bumps).
So when the robot comes back within ``loop_radius_m`` of a place it was at least ``loop_min_steps``
steps before in this trial (odometry), the reflexes take the next ``escape_steps`` steps
(LearnerConfig, "loops"). Pure: positions in, a count out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class LoopEscape:
    """One trial's loop watch. :meth:`watch` every step the learner acts; :attr:`leads` while the reflexes
    have the escape's steps; :meth:`spend` once per step a reflex chose."""

    radius_m: float
    min_steps: int
    escape_steps: int
    left: int = 0  # reflex steps still to come after a loop was detected
    visits: list[tuple[float, float]] = field(default_factory=list)  # odometry positions since the last escape

    @property
    def leads(self) -> bool:
        return self.left > 0

    def watch(self, xy: tuple[float, float]) -> None:
        """Note the robot's position; a loop starts an escape (and the watch starts afresh: the escape itself
        must not count as a loop)."""
        earlier = self.visits[: max(0, len(self.visits) - self.min_steps + 1)]
        if self.left == 0 and earlier:
            past = np.asarray(earlier)
            if np.min(np.hypot(past[:, 0] - xy[0], past[:, 1] - xy[1])) <= self.radius_m:
                self.left = self.escape_steps
                self.visits = []
        self.visits.append(xy)

    def spend(self) -> None:
        """A reflex step was taken while the escape leads."""
        if self.left > 0:
            self.left -= 1
