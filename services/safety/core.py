"""Safety core: the command gate, the emergency routine and the fail-safe, composed (pure, no Zenoh).

Every ``on_*`` method takes one message and returns what to send or count:
MotorCommand (-> ``body/cmd``), SafetyState (-> ``safety/state``) and Drop (a
refused input, counted by the node). :meth:`SafetyCore.verdict` is separate and
stateless: the node answers each sub-step scan with it first, then tells the core
with :meth:`SafetyCore.on_verdict`.

Sub-step scans that do not belong to the motion in progress (another trial or
step, or no motion forwarded) still get a verdict — stop if unsafe — because
the body may be waiting for it and safety never leaves the body waiting; they
are also counted as ``outside_motion``. Only a stop during the motion in
progress makes the state ``stopped``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal, cast

from schemas import (
    Action,
    Header,
    MotorCommand,
    SafetyState,
    SafetyVerdict,
    Scan,
    Situation,
    StepReport,
    TrialControl,
)
from services.safety.config import SafetyConfig
from services.safety.emergency import EmergencyRoutine
from services.safety.failsafe import FailSafe, State
from services.safety.gate import CommandGate, Drop

Out = MotorCommand | SafetyState | Drop

__all__ = ["Drop", "Out", "SafetyConfig", "SafetyCore"]


class SafetyCore:
    def __init__(self, config: SafetyConfig | None = None, header: Callable[[int, int], Header] | None = None):
        self.config = config or SafetyConfig()
        self.header = header or (lambda trial, step: Header(robot="r1", trial=trial, step=step))
        self.gate = CommandGate(self.config, self.header)
        self.routine = EmergencyRoutine(self.config)
        self.failsafe = FailSafe(self.config)

    # -- state messages --------------------------------------------------------------
    def _message(self, state: State) -> SafetyState:
        trial, step = self.failsafe.current
        # FailSafe.state's first item is always one of SafetyState's three names
        name = cast(Literal["ok", "stopped", "learner_lost"], state[0])
        return SafetyState(header=self.header(trial or 0, step or 0), state=name, detail=state[1])

    def _state(self, state: State | None) -> list[Out]:
        if state is None:
            return []
        return [self._message(state)]

    def initial_state(self) -> SafetyState:
        return self._message(self.failsafe.initial())

    # -- the command chain -----------------------------------------------------------
    def _retry(self) -> list[Out]:
        """An early action the message just handled may have made valid (gate.py)."""
        out = self.gate.retry(self.failsafe.learner_alive)
        return [] if out is None else [out]

    def on_trial(self, msg: TrialControl) -> list[Out]:
        drop = self.gate.on_trial(msg)
        if drop is not None:
            return [drop]
        if msg.event != "start":
            return []
        return self._state(self.failsafe.on_trial(msg.header.trial)) + self._retry()

    def on_situation(self, sit: Situation) -> list[Out]:
        drop = self.gate.on_situation(sit)
        if drop:
            return [drop]
        return self._state(self.failsafe.on_step(sit.header.trial, sit.header.step)) + self._retry()

    def on_action(self, action: Action) -> list[Out]:
        out = self.gate.on_action(action, self.failsafe.learner_alive)
        return [] if out is None else [out]

    def on_step_report(self, report: StepReport) -> list[Out]:
        drop = self.gate.on_step_report(report)
        return [drop] if drop else self._retry()

    def on_alive(self, service: str, alive: bool) -> list[Out]:
        return self._state(self.failsafe.on_alive(service, alive))

    # -- the emergency routine -------------------------------------------------------
    def verdict(self, scan: Scan) -> SafetyVerdict | None:
        """The verdict for a sub-step scan (None for settled scans). Reads only the learner-alive flag: safe from
        any thread."""
        if scan.phase != "substep":
            return None
        verdict = self.routine.verdict(scan, self.header(scan.header.trial, scan.header.step))
        if verdict.verdict == "continue" and self.config.stop_when_learner_lost and not self.failsafe.learner_alive:
            return verdict.model_copy(update={"verdict": "stop_retract", "retract_m": 0.0, "reason": "learner_lost"})
        return verdict

    def on_verdict(self, scan: Scan, verdict: SafetyVerdict) -> list[Out]:
        """Book-keeping after a verdict was sent: outside-motion count, ``stopped`` state."""
        t, n = scan.header.trial, scan.header.step
        if not self.gate.in_motion(t, n):
            return [Drop("outside_motion", f"substep scan ({t}, {n}, {scan.substep}) answered "
                                           f"{verdict.verdict}; motion in progress {self.gate.motion}")]
        if verdict.verdict == "stop_retract":
            return self._state(self.failsafe.on_stop(t, n, scan.substep, verdict.reason))
        return []
