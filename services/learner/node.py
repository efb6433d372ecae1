"""Zenoh adapter of the learner: situations and reinforcements in, actions and learner events out.

Contract (docs/architecture.md): consumes ``trial``, ``situation``, ``reinforcement``;
produces ``action`` and ``learner/event``; answers ``learner/snapshot``. The step and trial
protocol (pairing, rejections, rejoin after ``--resume``) is :class:`services.step_node.StepNode`'s.
Checkpoints go to ``options.checkpoint_dir`` at every trial end and every
``checkpoint_every_steps`` steps.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from runtime.bus import Bus
from schemas import (
    Action,
    Empty,
    LearnerEvent,
    LearnerSnapshot,
    ModuleSnapshot,
    Reinforcement,
    Situation,
    TrialControl,
)
from schemas import topics as T
from services.learner import checkpoint
from services.learner.config import LearnerConfig
from services.learner.core import Feedback, Learner, Observation
from services.options import ServiceOptions
from services.step_node import StepNode

log = logging.getLogger("teseo.learner")


class LearnerNode(StepNode):

    def __init__(self, bus: Bus, options: ServiceOptions, config: LearnerConfig | None = None):
        super().__init__(bus)
        config = config if config is not None else LearnerConfig.from_extra(options.extra)
        self.core = Learner(config, np.random.default_rng(options.seed))
        self.mode = "learn"
        self.checkpoint_dir = Path(options.checkpoint_dir) if options.checkpoint_dir else None
        if options.resume:
            self._resume()

    def begin_trial(self, msg: TrialControl) -> None:
        self.core.start_trial(msg.mode)
        self.mode = msg.mode

    def finish_trial(self) -> None:
        self.core.end_trial()
        self._checkpoint()

    def step(self, situation: Situation, reinforcement: Reinforcement | None) -> None:
        t, n = situation.header.trial, situation.header.step
        feedback = Feedback.from_reinforcement(reinforcement) if reinforcement is not None else None
        outcome = self.core.observe(Observation.from_situation(situation), feedback, self.acts(n, reinforcement))
        self.join.advance()
        decision, learning = outcome.decision, outcome.learning
        if decision is not None:
            self.publish(T.ACTION, Action(header=self.header(t, n), direction_deg=decision.direction_deg,
                                          source=decision.source, module=decision.module))
        self.publish(T.LEARNER_EVENT, LearnerEvent(
            header=self.header(t, n), source=decision.source if decision else "none",
            module=decision.module if decision else None,
            pa_deg=decision.pa_deg if decision else None, s_deg=decision.s_deg if decision else None,
            mu=decision.mu if decision else None, sigma=decision.sigma if decision else None,
            z=learning.z, b_j=learning.b_j, b_i=learning.b_i, delta=learning.delta,
            opportunity=learning.opportunity, reward=learning.reward, unexperienced=outcome.grew,
            reason=decision.reason if decision else "",
            goal_update=outcome.goal_update, **self.core.counts()))
        every = self.core.config.checkpoint_every_steps
        if every and n > 0 and n % every == 0:
            self._checkpoint()

    # -- state ------------------------------------------------------------------------------
    def _checkpoint(self) -> None:
        if self.checkpoint_dir is not None and self.mode == "learn":
            checkpoint.save(self.checkpoint_dir, self.core.state())

    def _resume(self) -> None:
        if self.checkpoint_dir is None:
            raise ValueError("--resume needs --checkpoint-dir")
        path = self.checkpoint_dir / checkpoint.LATEST
        for torn in self.checkpoint_dir.glob(f".{checkpoint.LATEST}.*.tmp"):  # a write killed half-way
            torn.unlink(missing_ok=True)
            log.warning("learner: removed %s, left by a checkpoint write that did not finish", torn.name)
        if not path.exists():
            log.warning("learner: no checkpoint in %s; starting from scratch", self.checkpoint_dir)
            return
        self.core.load_state(checkpoint.load(path))
        log.info("learner: resumed from %s (%s)", path, self.core.counts())

    def snapshot(self, request: Empty) -> LearnerSnapshot:
        return learner_snapshot(self.core, self.header(self.trial, 0))


def learner_snapshot(core: Learner, header) -> LearnerSnapshot:
    net = core.net
    step = core.config.direction_step_deg
    modules = []
    for j in range(net.n_modules):
        k = net.members(j)
        modules.append(ModuleSnapshot(j=j, d=float(net.d[j]), b=float(net.b[j]), c=int(net.c[j]),
                                      pa_deg=float(net.pa[j] * step),
                                      exemplars=[[float(v) for v in np.clip(row, 0, 1)] for row in net.V[k]],
                                      weights=[float(w) for w in net.w[k]]))
    free = [[float(v) for v in np.clip(row, 0, 1)] for row in net.V[net.owner < 0]]
    return LearnerSnapshot(header=header, modules=modules, free_exemplars=free,
                           trials_done=core.trials_done, steps_done=core.steps_done)


def build(bus: Bus, options: ServiceOptions) -> LearnerNode:
    return LearnerNode(bus, options)
