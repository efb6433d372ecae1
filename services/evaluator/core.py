"""Evaluator core: StepReport(t, n) + Situation(t, n+1) -> Reinforcement(t, n). Pure, no Zenoh, no clock.

The paper (section II) says only that z in [-3, 0] is the cost of an action and
depends on the step's clearance (the shortest distance any sensor measured
while moving) and length. This is the formula (docs/evaluator.md has the
rationale and a plot); every term is a cost >= 0 and ``z = -sum``:

    step      = step_cost                                   every step: fewer steps, less total cost
    length    = length_cost * min((travelled + retracted) / step_m, length_ratio_max)
    clearance = near_cost * max(0, 1 - c / knee_m) ** near_power + far_cost * exp(-c / far_scale_m)
    stop      = stop_cost if the emergency routine stopped or retracted the step
    z         = max(-3, -(step + length + clearance + stop));  a collision gives z = -3

With the defaults a free step with 1 m clearance costs 0.19, one at 0.3 m 0.50,
one grazing an obstacle (c = 0) 1.75; a stopped one 0.5 more; a collision 3.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from runtime import settings
from schemas import Header, Reinforcement, Situation, StepReport, TrialControl
from services.robot import NOMAD

Z_MIN = -3.0  # the paper's bound, given to every collision


@dataclass(frozen=True)
class EvaluatorConfig:
    """The cost formula's constants (module docstring). Their scale sets the learner's expectations b."""

    #: Charged to every step, whatever it did: the total over a trajectory grows with its number of steps.
    step_cost: float = 0.10
    #: Charged per commanded step length actually driven, forwards or backwards (the step's length).
    length_cost: float = 0.05
    #: Cap on the driven length, in step lengths, so a malformed report cannot dominate.
    length_ratio_max: float = 2.0
    #: Near-obstacle cost at zero clearance; falls as ``(1 - c / knee_m) ** near_power`` to 0 at the knee.
    near_cost: float = 1.5
    #: Clearance (m) below which the near cost rises steeply (the task's "wide clearance").
    knee_m: float = 0.5
    near_power: float = 2.0
    #: A gentle cost that keeps falling beyond the knee (wider is always a bit better), e-folding scale.
    far_cost: float = 0.10
    far_scale_m: float = 1.0
    #: Extra cost of a step the emergency routine stopped (or retracted).
    stop_cost: float = 0.5
    #: The commanded step length (m) that ``length`` is measured in.
    step_m: float = NOMAD.step_m
    #: [ours] The robot declares the goal reached when its *believed* distance is within this share of the
    #: trial's tolerance (the paper: 1.0), never less than half a step (:func:`arrival_radius_m`). Dead
    #: reckoning drifts, so aiming at the centre of the goal region lands the body inside it more often; half a
    #: step is the smallest radius that a straight approach in whole steps always lands in (narrower ones make
    #: it step to and fro). Trials are judged on the truth either way (services/evaluator/outcome.py).
    arrival_fraction: float = 0.5

    def __post_init__(self) -> None:
        costs = (self.step_cost, self.length_cost, self.near_cost, self.far_cost, self.stop_cost)
        if min(costs) < 0 or self.step_cost <= 0:
            raise ValueError("costs must be >= 0 and step_cost > 0 (every step must cost something)")
        if not 0.0 < self.arrival_fraction <= 1.0:
            raise ValueError(f"arrival_fraction must be in (0, 1], not {self.arrival_fraction}")
        if min(self.knee_m, self.far_scale_m, self.step_m, self.near_power, self.length_ratio_max) <= 0:
            raise ValueError("knee_m, far_scale_m, step_m, near_power and length_ratio_max must be > 0")
        worst = (self.step_cost + self.length_cost * self.length_ratio_max + self.near_cost + self.far_cost
                 + self.stop_cost)
        if worst >= -Z_MIN:
            raise ValueError(f"the worst step without collision costs {worst:.2f}: it must stay below 3 so "
                             "that a collision is always the worst outcome")

    @classmethod
    def from_extra(cls, extra: dict[str, str], prefix: str = "evaluator.") -> EvaluatorConfig:
        """Overrides from ``ServiceOptions.extra`` (e.g. ``evaluator.stop_cost=0.8``; runtime/settings.py)."""
        return settings.from_extra(cls(), extra, "evaluator", prefix)


def arrival_radius_m(tolerance_m: float, config: EvaluatorConfig = EvaluatorConfig()) -> float:
    """The believed goal distance (m) under which the robot declares arrival (``arrival_fraction``)."""
    return min(tolerance_m, max(config.arrival_fraction * tolerance_m, config.step_m / 2))


def cost_terms(report: StepReport, config: EvaluatorConfig = EvaluatorConfig()) -> dict[str, float]:
    """The step's costs (each >= 0), by name, without the collision rule."""
    c = report.clearance_m
    driven = (report.travelled_m + report.retracted_m) / config.step_m
    return {
        "step": config.step_cost,
        "length": config.length_cost * min(driven, config.length_ratio_max),
        "clearance": config.near_cost * max(0.0, 1.0 - c / config.knee_m) ** config.near_power
        + config.far_cost * math.exp(-c / config.far_scale_m),
        "stop": config.stop_cost if (report.stopped or report.retracted_m > 0) else 0.0,
    }


def reinforcement(report: StepReport, config: EvaluatorConfig = EvaluatorConfig()) -> tuple[float, dict[str, float]]:
    """``(z, components)``: z in [-3, 0]; components are the negated terms (a collision: ``{"collision": -3}``)."""
    if report.collision:
        return Z_MIN, {"collision": Z_MIN}
    components = {name: -min(cost, -Z_MIN) for name, cost in cost_terms(report, config).items()}
    return max(Z_MIN, min(0.0, sum(components.values()))), components


@dataclass(frozen=True)
class Drop:
    """A message refused by the core; the node counts it with ``bus.reject(topic, kind, detail)``."""

    kind: str
    detail: str = ""


class EvaluatorCore:
    """Joins StepReport(t, n) with Situation(t, n+1), in either order, and emits Reinforcement(t, n) once.

    Drops (kinds): ``no_trial`` (trial not started), ``stale_trial``, ``trial_ended``,
    ``duplicate`` (step already pending or evaluated), ``stale_step`` (older than the last evaluated).
    Situation(t, 0) pairs with nothing and is ignored.
    """

    def __init__(self, config: EvaluatorConfig | None = None, header: Callable[[int, int], Header] | None = None):
        self.config = config or EvaluatorConfig()
        self.header = header or (lambda trial, step: Header(robot="r1", trial=trial, step=step))
        self.trial: int | None = None
        self.arrival_m = 0.0  # the trial's arrival radius (arrival_radius_m)
        self.active = False
        self.reports: dict[int, StepReport] = {}  # pending, by step n
        self.situations: dict[int, Situation] = {}  # pending, by the step n they close (their step - 1)
        self.last_done: int | None = None

    def on_trial(self, msg: TrialControl) -> Drop | None:
        t = msg.header.trial
        if msg.event == "start":
            if self.trial is not None and t <= self.trial:
                return Drop("stale_trial" if t < self.trial else "duplicate", f"start of trial {t} again")
            self.trial, self.active = t, True
            self.arrival_m = arrival_radius_m(msg.goal_tolerance_m, self.config)
            self.reports, self.situations, self.last_done = {}, {}, None
            return None
        if t != self.trial:
            return Drop("stale_trial", f"end of trial {t}, current {self.trial}")
        self.active = False
        return None

    def _check(self, what: str, t: int, n: int, pending: dict) -> Drop | None:
        if self.trial is None or t > self.trial:
            return Drop("no_trial", f"{what} of trial {t} before its start")
        if t < self.trial:
            return Drop("stale_trial", f"{what} of trial {t}, current {self.trial}")
        if not self.active:
            return Drop("trial_ended", f"{what} of trial {t} after its end")
        if n in pending or (self.last_done is not None and n == self.last_done):
            return Drop("duplicate", f"{what} for step {n} already received")
        if self.last_done is not None and n < self.last_done:
            return Drop("stale_step", f"{what} for step {n}, last evaluated {self.last_done}")
        return None

    def on_step_report(self, report: StepReport) -> list[Reinforcement | Drop]:
        t, n = report.header.trial, report.header.step
        drop = self._check("step report", t, n, self.reports)
        if drop:
            return [drop]
        self.reports[n] = report
        return self._join(t, n)

    def on_situation(self, sit: Situation) -> list[Reinforcement | Drop]:
        t, m = sit.header.trial, sit.header.step
        if m == 0 and t == self.trial:
            return []  # the first situation of a trial closes no step
        drop = self._check("situation", t, m - 1, self.situations)
        if drop:
            return [drop]
        self.situations[m - 1] = sit
        return self._join(t, m - 1)

    def _join(self, t: int, n: int) -> list[Reinforcement | Drop]:
        if n not in self.reports or n not in self.situations:
            return []
        report, sit = self.reports.pop(n), self.situations.pop(n)
        self.last_done = n
        for pending in (self.reports, self.situations):  # anything older can never be used now
            for old in [k for k in pending if k < n]:
                del pending[old]
        z, components = reinforcement(report, self.config)
        return [Reinforcement(header=self.header(t, n), z=z, components=components,
                              goal_reached=sit.goal_distance_m <= self.arrival_m, collision=report.collision,
                              goal_distance_m=sit.goal_distance_m, contact_deg=report.contact_deg)]
