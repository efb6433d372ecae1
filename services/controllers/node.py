"""Zenoh adapter of a baseline controller, standing in for the learner (service name "learner").

Contract (the learner's, docs/baselines.md): consumes ``trial``, ``situation``, ``reinforcement``;
produces ``action`` (source "baseline") and ``learner/event`` (source "reflex" for TESEO's reflexes,
"baseline" for APF and VFH+, "none" when it does not act; network counts 0); answers
``learner/snapshot`` with an empty network. Step n is decided when Situation(t, n) and, for n > 0,
Reinforcement(t, n - 1) have both arrived, in either order (the learner's own
:class:`~services.step_node.StepNode`'s protocol); no action when the goal was reached or n >= max_steps.
Stale, duplicate and out-of-sequence messages are rejected and counted. As the learner does
(docs/faults.md): the start of the trial in progress, repeated, resends the last action and event; a
start whose ``header.step`` > 0 joins a trial in progress at that step (the controller starts afresh).
"""

from __future__ import annotations

from runtime.bus import Bus
from schemas import Action, Empty, LearnerEvent, LearnerSnapshot, Reinforcement, Situation, TrialControl
from schemas import topics as T
from services.controllers import make_controller
from services.controllers.controller import Controller
from services.options import ServiceOptions
from services.sensing.core import SensingConfig
from services.step_node import StepNode


class ControllerNode(StepNode):
    def __init__(self, bus: Bus, controller: Controller, controller_name: str = ""):
        super().__init__(bus)
        self.controller = controller
        self.controller_name = controller_name
        self.trials_done = 0
        self.steps_done = 0

    def begin_trial(self, msg: TrialControl) -> None:
        self.controller.reset()

    def finish_trial(self) -> None:
        self.trials_done += 1

    def step(self, situation: Situation, reinforcement: Reinforcement | None) -> None:
        t, n = situation.header.trial, situation.header.step
        act = self.acts(n, reinforcement)
        self.join.advance()
        if reinforcement is not None:
            self.steps_done += 1
        source = "none"
        if act:
            direction = self.controller.decide(situation, reinforcement)
            self.publish(T.ACTION, Action(header=self.header(t, n), direction_deg=direction, source="baseline"))
            source = self.controller.event_source
        self.publish(T.LEARNER_EVENT, LearnerEvent(header=self.header(t, n), source=source,
                                                   z=reinforcement.z if reinforcement is not None else None))

    def snapshot(self, request: Empty) -> LearnerSnapshot:
        """A baseline has no network: no modules, no exemplars."""
        return LearnerSnapshot(header=self.header(self.trial, 0), modules=[], free_exemplars=[],
                               trials_done=self.trials_done, steps_done=self.steps_done)


def build(bus: Bus, options: ServiceOptions) -> ControllerNode:
    """The baseline ``options.controller`` ("reflexes", "apf" or "vfh"), decoding with sensing's coding."""
    name = options.controller
    if name == "teseo":
        raise ValueError("controller 'teseo' is the learner (services.learner.node), not a baseline")
    return ControllerNode(bus, make_controller(name, SensingConfig.from_extra(options.extra)), name)
