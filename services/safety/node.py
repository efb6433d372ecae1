"""Safety adapter: the last node of the command chain, always onboard.

Contract: consumes TrialControl (``trial``), Situation (``situation``), Action
(``action``), Scan (``body/scan``, sub-steps only), StepReport (``body/step``) and
the learner's liveliness (``alive/learner``); publishes MotorCommand (``body/cmd``,
nobody else does), one SafetyVerdict per sub-step scan (``body/verdict``) and
SafetyState on every change (``safety/state``). Refusals are counted under
``rejected`` (e.g. ``action:busy``, ``body/scan:outside_motion``).
"""

from __future__ import annotations

from runtime.bus import Bus
from schemas import (
    MotorCommand,
    SafetyState,
    Scan,
)
from schemas import topics as T
from services.node import Node
from services.options import ServiceOptions
from services.safety.config import SafetyConfig
from services.safety.core import Drop, Out, SafetyCore


class SafetyNode(Node):
    name = "safety"

    def __init__(self, bus: Bus, config: SafetyConfig | None = None):
        super().__init__(bus)
        self.core = SafetyCore(config, header=self.header)

    def setup(self) -> None:
        self.bus.subscribe(T.TRIAL, lambda m: self._emit(T.TRIAL, self.core.on_trial(m)))
        self.bus.subscribe(T.SITUATION, lambda m: self._emit(T.SITUATION, self.core.on_situation(m)))
        self.bus.subscribe(T.ACTION, lambda m: self._emit(T.ACTION, self.core.on_action(m)))
        self.bus.subscribe(T.STEP, lambda m: self._emit(T.STEP, self.core.on_step_report(m)))
        self.bus.subscribe(T.SCAN, self._on_scan)
        self.bus.watch_alive(lambda service, alive: self._emit(None, self.core.on_alive(service, alive)))
        self._emit(None, [self.core.initial_state()])

    def _on_scan(self, scan: Scan) -> None:
        verdict = self.core.verdict(scan)
        if verdict is not None:  # answer first, book-keep after
            self.bus.put(T.VERDICT, verdict)
            self._emit(T.SCAN, self.core.on_verdict(scan, verdict))

    def _emit(self, source: T.Topic | None, outs: list[Out]) -> None:
        for out in outs:
            if isinstance(out, Drop):
                self.bus.reject(out.topic or (source.name if source else "safety"), out.kind, out.detail)
            elif isinstance(out, MotorCommand):
                self.bus.put(T.CMD, out)
            elif isinstance(out, SafetyState):
                self.state = out.state
                self.bus.put(T.SAFETY_STATE, out)
        if self.core.gate.trial is not None:
            self.trial = self.core.gate.trial


def build(bus: Bus, options: ServiceOptions) -> SafetyNode:
    return SafetyNode(bus, SafetyConfig.from_extra(options.extra))
