"""TESEO's basic reflexes alone: the paper's non-learning reactive robot (sections III and VII).

Nothing is reimplemented: the controller *is* the learner's core, :class:`services.learner.core.Learner`,
in greedy mode with an empty network, so that no situation is ever classified and the basic reflexes
choose every action — :func:`services.learner.reflexes.choose_reflex` on
:func:`~services.learner.reflexes.ranges_from_situation`, with the learner's own
:class:`~services.learner.config.ReflexConfig` (not tuned here: these are exactly the reflexes TESEO
starts from) and the learner's own memory of the trial (the direction that just collided, the bump
memory, the side the robot is going round). Greedy mode never grows the network and never learns, so
the decisions are deterministic and the network counts stay 0.
"""

from __future__ import annotations

import numpy as np

from schemas import Reinforcement, Situation
from services.controllers.controller import DEFAULT_SENSING, direction
from services.learner.config import LearnerConfig
from services.learner.core import Feedback, Learner, Observation
from services.sensing.core import SensingConfig


class ReflexController:
    """The learner's reflexes with the learner's per-trial memory, and nothing else."""

    event_source = "reflex"

    def __init__(self, config: LearnerConfig | None = None, sensing: SensingConfig = DEFAULT_SENSING):
        # per-trial memory only: the trial map is not kept from one trial to the next (that is learning)
        config = (config if config is not None else LearnerConfig()).with_overrides({"reflex.map_across_trials": False})
        self.core = Learner(config, np.random.default_rng(0), sensing=sensing)
        self.reset()

    @property
    def config(self):
        """The reflexes' configuration (the learner's ``ReflexConfig``)."""
        return self.core.config.reflex

    def reset(self) -> None:
        self.core.end_trial()
        self.core.start_trial("greedy")

    def decide(self, situation: Situation, reinforcement: Reinforcement | None = None) -> float:
        feedback = Feedback.from_reinforcement(reinforcement) if reinforcement is not None else None
        decision = self.core.observe(Observation.from_situation(situation), feedback, act=True).decision
        if decision is None:  # only at the goal (the node does not ask then): stay on the goal vector
            return 0.0
        if decision.source != "reflex":
            raise RuntimeError(f"the reflex baseline's network acted ({decision.source}): it must stay empty")
        return direction(decision.direction_deg)
