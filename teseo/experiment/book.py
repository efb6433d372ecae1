"""One trial of the experiment, book-kept: the pure core that :class:`teseo.experiment.runner.TrialRunner` drives.

:class:`TrialBook` (pure: messages in, rows and records out, no Zenoh, no clock)
collects what the services publish during trial t — GroundTruth, StepReport,
Reinforcement, Action, LearnerEvent, SafetyState — whatever order they arrive
in, drops what belongs to another trial or was seen already, and says when the
trial is over:

* ``"goal"``: Reinforcement(t, n) has ``goal_reached`` (the robot believes it arrived; the row's
  ``reached`` is then judged on the truth, :mod:`services.evaluator.outcome`);
* ``"step_limit"``: Reinforcement(t, n) came for the last allowed step (n + 1 >= max_steps);

in both cases only once GroundTruth(t, n + 1), StepReport(t, n), the learner's
LearnerEvent(t, n + 1) (it has learned from step n: the goal's backward update
included) and Situation(t, n + 1) with StepReport(t, n)'s odometry (where the robot
ends up believing the goal, which the judgement reads) have arrived, so that ending
the trial never cuts the learner short and the row does not depend on arrival order.
"""

from __future__ import annotations

import logging
import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pydantic import BaseModel

from schemas import (
    Action,
    GroundTruth,
    Header,
    LearnerEvent,
    Point2D,
    Pose2D,
    Reinforcement,
    ResetRequest,
    SafetyState,
    Situation,
    StepReport,
    TrialControl,
)
from services.evaluator.outcome import BeliefTrack
from services.sensing.core import situation_goal

log = logging.getLogger("teseo.trial")

#: The services that take part in the per-trial barrier (they all consume TrialControl).
BARRIER_SERVICES: tuple[str, ...] = ("sensing", "safety", "evaluator", "learner")

Clearance = Callable[[float, float], float]  # true gap (m) between the body at (x, y) and the nearest obstacle


@dataclass(frozen=True)
class TrialSpec:
    """Everything that defines one trial (what TrialControl and ResetRequest carry, plus labels)."""

    trial: int  # >= 1: every service starts at trial 0, so trial 0 could not be told apart in the barrier
    goal: tuple[float, float]  # odometry frame = world frame at reset
    goal_tolerance_m: float
    max_steps: int
    mode: str = "learn"  # "learn" or "greedy"
    seed: int | None = None  # the body's noise seed for this trial
    world: str | None = None  # world the body is reset into (None: the one it has)
    pose: tuple[float, float, float] | None = None  # start pose (None: the world's start)
    phase: str = ""  # scenario phase label ("learn", "obstacle", "goal B", ...)
    world_name: str = ""
    oracle_length_m: float | None = None
    controller: str = "teseo"
    beacon: bool = False  # the goal is a beacon the body senses (TrialControl.beacon)

    def control(self, robot: str, event: str, reason: str = "", step: int = 0) -> TrialControl:
        return TrialControl(header=Header(robot=robot, trial=self.trial, step=step, stamp_ns=time.monotonic_ns()),
                            event=event, goal=Point2D(x=self.goal[0], y=self.goal[1]),
                            goal_tolerance_m=self.goal_tolerance_m, max_steps=self.max_steps, mode=self.mode,
                            reason=reason, beacon=self.beacon)

    def reset_request(self, robot: str) -> ResetRequest:
        pose = Pose2D(x=self.pose[0], y=self.pose[1], theta_deg=self.pose[2]) if self.pose is not None else None
        return ResetRequest(header=Header(robot=robot, trial=self.trial, step=0, stamp_ns=time.monotonic_ns()),
                            goal=Point2D(x=self.goal[0], y=self.goal[1]), pose=pose, seed=self.seed,
                            world=self.world)


def _xyt(pose: Pose2D) -> tuple[float, float, float]:
    return pose.x, pose.y, pose.theta_deg


def _opt(value: float | None) -> float | None:
    return None if value is None else float(value)


class TrialBook:
    """The runner's record of one trial (pure). Feed it with :meth:`offer`; collect rows with the ``pop_*``."""

    def __init__(self, spec: TrialSpec, clearance: Clearance | None = None):
        self.spec = spec
        self.clearance = clearance
        self.truth: dict[int, GroundTruth] = {}
        self.reports: dict[int, StepReport] = {}
        self.reinforcements: dict[int, Reinforcement] = {}
        self.actions: dict[int, Action] = {}
        self.events: dict[int, LearnerEvent] = {}
        self.situations: dict[int, list[Situation]] = {}  # where the robot believed the goal (the beacon moves it)
        self.safety_states: list[SafetyState] = []
        self.dropped: Counter[str] = Counter()
        self._next_row = 0  # next trajectory row (ground-truth step) to hand out
        self._next_record = 0  # next steps.jsonl record
        self.terminal: tuple[int, str] | None = None  # (step n, "goal" | "step_limit") once known
        self.services_lost: Counter[str] = Counter()  # liveliness tokens lost during the trial

    def resume_step(self) -> int:
        """The first step with no action executed or decided: where a learner that came back joins."""
        executed = max(self.reports) + 1 if self.reports else 0
        decided = max(self.actions) + 1 if self.actions else 0
        return max(executed, decided)

    # -- input --------------------------------------------------------------------------
    def offer(self, msg: BaseModel) -> bool:
        """Store a message of this trial; False (and counted in ``dropped``) if it is not new information."""
        header = msg.header
        if header.trial != self.spec.trial:
            self.dropped[f"{type(msg).__name__}:other_trial"] += 1
            return False
        if isinstance(msg, Situation):
            # every copy kept: the one coded from the step's own settled scan is told by its odometry (judge)
            copies = self.situations.setdefault(header.step, [])
            if msg in copies:
                self.dropped["Situation:duplicate"] += 1
                return False
            copies.append(msg)
            return True
        if isinstance(msg, SafetyState):
            # Safety stamps its state changes with its monotonic clock: a copy, or an older state
            # arriving late, is not a new change.
            if self.safety_states and header.stamp_ns <= self.safety_states[-1].header.stamp_ns:
                self.dropped["SafetyState:stale"] += 1
                return False
            self.safety_states.append(msg)
            return True
        store = self._store(msg)
        if store is None:
            self.dropped[f"{type(msg).__name__}:unknown"] += 1
            return False
        n = header.step
        if n in store:
            self.dropped[f"{type(msg).__name__}:duplicate"] += 1
            return False
        store[n] = msg
        if isinstance(msg, Reinforcement) and self.terminal is None:
            if msg.goal_reached:
                self.terminal = (n, "goal")
            elif n + 1 >= self.spec.max_steps:
                self.terminal = (n, "step_limit")
        return True

    def _store(self, msg: BaseModel) -> dict | None:
        return {GroundTruth: self.truth, StepReport: self.reports, Reinforcement: self.reinforcements,
                Action: self.actions, LearnerEvent: self.events}.get(type(msg))

    # -- the end --------------------------------------------------------------------------
    def end_reason(self) -> str | None:
        """"goal" / "step_limit" once the last step and what follows it have all arrived, else None."""
        if self.terminal is None:
            return None
        n, reason = self.terminal
        if self._last_step_done() and n + 1 in self.events and self._situation_after(n) is not None:
            return reason
        return None

    @property
    def waiting_after_last_step(self) -> bool:
        """The last step is complete but the learner has not said it learned from it, or the situation coded
        from the last settled scan (where the robot ends up believing the goal: :meth:`judge`) has not come."""
        if self.terminal is None or not self._last_step_done():
            return False
        n, _ = self.terminal
        return n + 1 not in self.events or self._situation_after(n) is None

    def _last_step_done(self) -> bool:
        assert self.terminal is not None
        n, _ = self.terminal
        return n + 1 in self.truth and n in self.reports

    def _situation_after(self, n: int) -> Situation | None:
        """The situation coded from step n's settled scan: Situation(n + 1) with StepReport(n)'s odometry
        (a stale copy has another step's odometry)."""
        report = self.reports.get(n)
        if report is None:
            return None
        return next((c for c in self.situations.get(n + 1, ()) if c.odom == report.odom), None)

    def waiting_for(self) -> str:
        """What the trial is waiting for, in words (for the log when it stalls)."""
        if self.waiting_after_last_step:
            n = self.terminal[0]
            return " and ".join(what for what, missing in (
                (f"LearnerEvent(step {n + 1})", n + 1 not in self.events),
                (f"Situation(step {n + 1}) from step {n}'s scan", self._situation_after(n) is None)) if missing)
        n = len(self.reports)  # the step being executed: 0..n-1 have their reports
        if 0 not in self.truth:
            return "GroundTruth(step 0): the body did not publish after the reset"
        if n > 0:
            missing = [name for name, ok in (("GroundTruth", n in self.truth),
                                             ("Reinforcement", n - 1 in self.reinforcements)) if not ok]
            if missing:
                return f"{', '.join(missing)} after step {n - 1}"
        if n not in self.actions:
            return f"Action(step {n}) from the learner (did it get Situation({n})" + \
                (f" and Reinforcement({n - 1})?)" if n else "?)")
        return f"StepReport(step {n}): the action was not executed (safety gate or body refused it?)"

    # -- output as it happens ---------------------------------------------------------------
    def pop_trajectory_rows(self) -> list[dict]:
        """Trajectory rows not handed out yet, in step order: the true pose after each step (step, x, y,
        theta_deg, path_m, collision) beside the believed one (odom_x, odom_y, odom_theta_deg: StepReport(n - 1)'s
        odometry; at the reset odometry := truth)."""
        rows = []
        while self._next_row in self.truth and (self._next_row == 0 or self._next_row - 1 in self.reports):
            n = self._next_row
            g = self.truth[n]
            odom = self.reports[n - 1].odom if n else g.pose
            rows.append({"step": n, "x": g.pose.x, "y": g.pose.y, "theta_deg": g.pose.theta_deg,
                         "path_m": g.path_m, "collision": g.collision,
                         "odom_x": odom.x, "odom_y": odom.y, "odom_theta_deg": odom.theta_deg})
            self._next_row += 1
        return rows

    def _record_complete(self, n: int) -> bool:
        return (n in self.actions and n in self.events and n in self.reports and n in self.reinforcements
                and n + 1 in self.truth and n + 1 in self.events)

    def pop_step_records(self, *, force: bool = False) -> list[dict]:
        """steps.jsonl records of the steps whose every message arrived (``force``: the rest, incomplete)."""
        out = []
        while self._record_complete(self._next_record) or (force and self._next_record in self.actions):
            out.append(self.step_record(self._next_record))
            self._next_record += 1
        return out

    def step_record(self, n: int) -> dict:
        """Step n explained (docs/architecture.md, "Every step explains itself"): the decision, its outcome,
        and what was learned from it.

        The decision comes from LearnerEvent(n) (and Action(n)); the outcome from StepReport(n),
        Reinforcement(n) and GroundTruth(n + 1); the learning from LearnerEvent(n + 1), which the
        learner publishes after learning from step n.
        """
        action, decided, learned = self.actions.get(n), self.events.get(n), self.events.get(n + 1)
        report, reinf, truth = self.reports.get(n), self.reinforcements.get(n), self.truth.get(n + 1)
        rec: dict[str, Any] = {"trial": self.spec.trial, "step": n}
        rec["source"] = decided.source if decided else (action.source if action else None)
        rec["module"] = decided.module if decided else (action.module if action else None)
        rec["direction_deg"] = action.direction_deg if action else None
        for key in ("pa_deg", "s_deg", "mu", "sigma"):
            rec[key] = _opt(getattr(decided, key)) if decided else None
        rec["unexperienced"] = decided.unexperienced if decided else None
        rec["reason"] = decided.reason if decided else None
        rec["modules"] = decided.modules if decided else None
        rec["exemplars"] = decided.exemplars if decided else None
        rec["free_exemplars"] = decided.free_exemplars if decided else None
        # outcome
        rec["z"] = reinf.z if reinf else None
        rec["z_terms"] = dict(reinf.components) if reinf else None
        rec["goal_reached"] = reinf.goal_reached if reinf else None
        rec["goal_distance_m"] = reinf.goal_distance_m if reinf else None
        rec["collision"] = report.collision if report else None
        rec["emergency_stop"] = report.stopped if report else None
        rec["travelled_m"] = report.travelled_m if report else None
        rec["retracted_m"] = report.retracted_m if report else None
        rec["sensed_clearance_m"] = report.clearance_m if report else None
        rec["path_m"] = truth.path_m if truth else None
        rec["x"], rec["y"], rec["theta_deg"] = (truth.pose.x, truth.pose.y, truth.pose.theta_deg) if truth \
            else (None, None, None)
        # learning from this step (LearnerEvent n + 1)
        rec["td_z"] = _opt(learned.z) if learned else None  # the z the TD step used (may sum a stay)
        for key in ("b_j", "b_i", "delta"):
            rec[key] = _opt(getattr(learned, key)) if learned else None
        rec["opportunity"] = learned.opportunity if learned else None
        rec["reward"] = learned.reward if learned else None
        rec["goal_update"] = learned.goal_update if learned else None
        return rec

    # -- progress and summary ---------------------------------------------------------------
    @property
    def steps(self) -> int:
        return len(self.reports)

    @property
    def path_m(self) -> float:
        return float(sum(g.path_m for g in self.truth.values()))

    def judge(self, reason: str) -> dict:
        """The trial judged on where the body truly ended (:func:`services.evaluator.outcome.judge_trial`).

        The believed position after step n is StepReport(n)'s odometry, the true one GroundTruth(n + 1);
        a body that publishes no GroundTruth is judged on belief.
        """
        spec = self.spec
        track = BeliefTrack(spec.goal, spec.goal_tolerance_m)
        if 0 in self.truth:
            start = _xyt(self.truth[0].pose)
            track.add(start, start)  # odometry := truth at the reset
        for n, report in sorted(self.reports.items()):
            truth = self.truth.get(n + 1)
            situation = self._situation_after(n)
            track.add(_xyt(truth.pose) if truth else None, _xyt(report.odom),
                      situation_goal(situation) if situation else None)
        return track.judge(believed_reached=reason == "goal", ended=reason)  # "goal": the robot believed it

    def summary(self, reason: str, wall_s: float) -> dict:
        """The trial's line of trials.jsonl."""
        spec = self.spec
        steps = len(self.reports)
        sources = Counter(a.source for a in self.actions.values() if a.header.step in self.reports)
        path = math.fsum(g.path_m for _, g in sorted(self.truth.items()))
        oracle = spec.oracle_length_m
        last_event = self.events[max(self.events)] if self.events else None
        poses = [g.pose for _, g in sorted(self.truth.items())]
        clearance = min((self.clearance(p.x, p.y) for p in poses), default=None) if self.clearance else None
        return {
            "trial": spec.trial, "phase": spec.phase, "world": spec.world_name, "controller": spec.controller,
            "mode": spec.mode, "seed": spec.seed,
            **self.judge(reason), "reason": reason, "steps": steps,
            "path_length_m": path, "oracle_length_m": oracle,
            "path_ratio": path / oracle if oracle else None,
            "collisions": sum(1 for r in self.reports.values() if r.collision),
            "emergency_stops": sum(1 for r in self.reports.values() if r.stopped),
            "reflex_steps": sources.get("reflex", 0), "network_steps": sources.get("network", 0),
            "baseline_steps": sources.get("baseline", 0),
            "modules": last_event.modules if last_event else 0,
            "exemplars": last_event.exemplars if last_event else 0,
            "free_exemplars": last_event.free_exemplars if last_event else 0,
            "min_clearance_m": clearance,
            "min_sensed_clearance_m": min((r.clearance_m for r in self.reports.values()), default=None),
            "start": {"x": poses[0].x, "y": poses[0].y, "theta_deg": poses[0].theta_deg} if poses else None,
            "goal": {"x": spec.goal[0], "y": spec.goal[1]},
            "safety_states": dict(Counter(s.state for s in self.safety_states)),
            "services_lost": dict(self.services_lost),
            "wall_s": wall_s,
        }


