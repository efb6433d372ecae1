"""The command gate: the learner's Action(t, n) becomes the body's MotorCommand(t, n), or is refused.

Only safety publishes motor commands. An action is forwarded only when

* ``t`` is the current (started, not ended) trial          otherwise ``stale_trial`` / ``trial_ended``
* step ``n`` was not forwarded already in this trial      otherwise ``duplicate``
* ``n`` is the step of the latest Situation of the trial   otherwise ``wrong_step``
* no motion is in progress                                 otherwise ``busy``
* the learner is alive (fail-safe)                         otherwise ``learner_lost``

A motion is in progress from forwarding its command until the StepReport of
that step arrives (or a new trial starts). Malformed actions never get here:
the bus drops and counts them as ``action:invalid``.

An action that is only *early* — its trial's start, its step's Situation or the previous
step's StepReport has not reached safety yet (they come from other publishers, so Zenoh does not
order them with the learner's action) — is held, one at a time, and checked again when that
message arrives (:meth:`CommandGate.retry`): refusing it would leave the lockstep robot waiting
for an action that never comes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from schemas import Action, Header, MotorCommand, Situation, StepReport, TrialControl
from services.robot import wrap_deg
from services.safety.config import SafetyConfig


@dataclass(frozen=True)
class Drop:
    """A message refused by the core; the node counts it with ``bus.reject(topic, kind, detail)``."""

    kind: str
    detail: str = ""
    topic: str | None = None  # the refused message's topic, when it is not the one being handled


class CommandGate:
    def __init__(self, config: SafetyConfig, header: Callable[[int, int], Header]):
        self.config = config
        self.header = header
        self.trial: int | None = None
        self.active = False
        self.situation: Situation | None = None  # the latest of the current trial
        self.forwarded: set[int] = set()
        self.motion: int | None = None  # step of the command in flight
        self.early: Action | None = None  # an action that arrived before what makes it valid (module doc)

    def on_trial(self, msg: TrialControl) -> Drop | None:
        t = msg.header.trial
        if msg.event == "start":
            if self.trial is not None and t <= self.trial:
                return Drop("stale_trial" if t < self.trial else "duplicate", f"start of trial {t} again")
            self.trial, self.active, self.situation, self.motion = t, True, None, None
            self.forwarded = set()
            return None
        if t != self.trial:
            return Drop("stale_trial", f"end of trial {t}, current {self.trial}")
        self.active = False
        return None

    def on_situation(self, sit: Situation) -> Drop | None:
        t, n = sit.header.trial, sit.header.step
        if t != self.trial:
            return Drop("stale_trial", f"situation of trial {t}, current {self.trial}")
        if self.situation is not None and n <= self.situation.header.step:
            last = self.situation.header.step
            return Drop("duplicate" if n == last else "stale_step", f"situation step {n}, latest {last}")
        self.situation = sit
        return None

    def on_step_report(self, report: StepReport) -> Drop | None:
        t, n = report.header.trial, report.header.step
        if t != self.trial:
            return Drop("stale_trial", f"step report of trial {t}, current {self.trial}")
        if n != self.motion:
            return Drop("no_motion", f"step report {n}, motion in progress {self.motion}")
        self.motion = None
        return None

    def _is_early(self, t: int, n: int) -> bool:
        """Whether Action(t, n) would be valid once the messages it depends on arrive."""
        if self.trial is None or t > self.trial:
            return True  # its trial's start is on its way
        if t != self.trial or not self.active or n in self.forwarded:
            return False
        if self.situation is None:
            return n == 0  # the trial's first Situation is on its way
        latest = self.situation.header.step
        if n == latest + 1:
            return True  # its Situation is on its way
        return n == latest and self.motion == n - 1  # the previous step's StepReport is on its way

    def retry(self, learner_alive: bool) -> MotorCommand | Drop | None:
        """Check the held action again (after a trial start, a Situation or a StepReport)."""
        action, self.early = self.early, None
        if action is None:
            return None
        out = self.on_action(action, learner_alive)
        return Drop(out.kind, out.detail, "action") if isinstance(out, Drop) else out

    def on_action(self, action: Action, learner_alive: bool) -> MotorCommand | Drop | None:
        """The command, a refusal, or None: the action is early and held (module doc)."""
        t, n = action.header.trial, action.header.step
        if self._is_early(t, n):
            self.early = action
            return None
        if self.trial is None or t != self.trial:
            return Drop("stale_trial", f"action of trial {t}, current {self.trial}")
        if not self.active:
            return Drop("trial_ended", f"action of trial {t} after its end")
        if n in self.forwarded:
            return Drop("duplicate", f"action {n} already forwarded")
        latest = None if self.situation is None else self.situation.header.step
        if n != latest:
            return Drop("wrong_step", f"action {n}, latest situation {latest}")
        assert self.situation is not None  # n == latest: the action answers the latest situation
        if self.motion is not None:
            return Drop("busy", f"action {n} while motion {self.motion} is in progress")
        if not learner_alive:
            return Drop("learner_lost", f"action {n} while the learner's token is lost")
        self.forwarded.add(n)
        self.motion = n
        return MotorCommand(header=self.header(t, n),
                            heading_deg=float(wrap_deg(self.situation.goal_bearing_deg + action.direction_deg)),
                            distance_m=self.config.step_m)

    def in_motion(self, trial: int, step: int) -> bool:
        """Whether (trial, step) is the motion in progress."""
        return self.motion is not None and trial == self.trial and step == self.motion
