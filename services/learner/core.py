"""The TESEO learner: the modular network, its output unit, the reflexes and the learning.

Read it next to the paper (Millán, sections IV-VI). One call of
:meth:`Learner.observe` is one control step: given the situation after the
last action and that action's reinforcement z, the learner

1. classifies the situation (IV.A); if no module does, the reflexes act and
   the network grows (V.A, VI.A: *unexperienced situation*);
2. learns from the last step with delta = z + b_i - b_j (eqs. 4-8):
   *within expectations* (VI.B) or *rather badly* (VI.C);
3. at the goal, updates the b_j along the path backwards (VI.D);
4. chooses the next action pa + s (IV.B, eqs. 1-3).

Pure: no Zenoh, no clock; randomness comes from the ``rng`` passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from schemas import Reinforcement, Situation
from schemas.messages import DecisionReason
from services.learner.boundary import BoundaryFollower
from services.learner.config import LearnerConfig
from services.learner.echoes import echo_points, in_goal_frame
from services.learner.loops import LoopEscape
from services.learner.network import Classification, Network
from services.learner.reflexes import (
    angular_distance,
    bump_blocked,
    choose_reflex,
    corridor_free,
    ir_seen_m,
    ranges_from_situation,
    unwrap_goal_turn,
)
from services.learner.shortcuts import shortcut_directions
from services.learner.trial_map import TrialMap, Weighing, descend, guard
from services.robot import NOMAD, wrap_deg
from services.sensing.core import SensingConfig, decode_ir, decode_sonar


@dataclass(frozen=True)
class Observation:
    """What the learner perceives at a step (a Situation, minus the transport)."""

    x: np.ndarray  # the 40 inputs in [0, 1]
    goal_distance_m: float
    travel_deg: float  # current direction of travel relative to the goal vector
    #: dead-reckoned pose (x, y, theta) and the goal's absolute bearing: where the reflexes remember bumps
    odom: tuple[float, float, float] = (0.0, 0.0, 0.0)
    goal_bearing_deg: float = 0.0

    @classmethod
    def from_situation(cls, situation: Situation) -> Observation:
        """The odometry heading is the direction of travel (synchro drive: the wheels steer the base)."""
        o = situation.odom
        return cls(np.asarray(situation.x, dtype=float), situation.goal_distance_m,
                   float(wrap_deg(o.theta_deg - situation.goal_bearing_deg)), (o.x, o.y, o.theta_deg),
                   situation.goal_bearing_deg)


@dataclass(frozen=True)
class Feedback:
    """The evaluator's verdict on the last step."""

    z: float
    goal_reached: bool = False
    collision: bool = False
    contact_deg: float | None = None  # where on the body the bumpers felt it, from the heading (StepReport)

    @classmethod
    def from_reinforcement(cls, r: Reinforcement) -> Feedback:
        return cls(r.z, r.goal_reached, r.collision, r.contact_deg)


@dataclass
class Decision:
    """The next action and how it was chosen (the Action message and half of the LearnerEvent)."""

    direction_deg: float
    source: str  # "reflex" or "network"
    module: int | None
    pa_deg: float | None = None
    s_deg: float | None = None
    mu: float | None = None
    sigma: float | None = None
    reason: DecisionReason = ""  # why this source chose (schemas.messages.DecisionReason)


@dataclass
class Learning:
    """What was learned from the last step (the other half of the LearnerEvent)."""

    opportunity: str = ""  # "" (reflex step, or nothing to learn), "within_expectations", "rather_badly"
    z: float | None = None
    b_j: float | None = None
    b_i: float | None = None
    delta: float | None = None
    reward: bool | None = None


@dataclass
class Outcome:
    decision: Decision | None
    learning: Learning
    grew: bool = False  # VI.A: the reflexes acted and an exemplar was allocated
    goal_update: bool = False  # VI.D: the backward update ran


@dataclass
class _Pending:
    """The step in flight: what is needed to learn from it when its reinforcement comes."""

    x: np.ndarray
    module: int
    source: str
    a: np.ndarray | None = None  # activations of the winning module's exemplars at decision time
    l_u: float = 0.0  # the output unit's activation l (normalised units)
    mu_u: float = 0.0
    sigma_u: float = 1.0
    pa: int = 0  # the prototypical action used (index)
    s_u: float = 0.0


@dataclass
class _Trial:
    boundary: BoundaryFollower  # [ours] services/learner/boundary.py
    loops: LoopEscape  # [ours] services/learner/loops.py
    path: list[tuple[int, float]] = field(default_factory=list)  # <j(t), z(t+1)> pairs (VI.D)
    pending: _Pending | None = None
    collided_direction: int | None = None
    #: steps that collided: odometry x, y and absolute heading, and decisions left (reflexes.bump_blocked)
    bumps: list[tuple[float, float, float, int]] = field(default_factory=list)
    carry_z: float = 0.0  # cost of the steps spent in the pending module's region (self_transition "skip")
    #: the decision that entered the current module's region, while the stay lasts (config.explore_per_visit)
    stay: _Pending | None = None
    goal_turn: float | None = None  # the goal's unwrapped angle from the travel direction (reflexes.py)
    #: the learning steps of this trial: module, situation, odometry x, y and the goal's bearing (shortcuts)
    steps: list[tuple[int, np.ndarray, float, float, float]] = field(default_factory=list)
    #: the echoes of the last reflex.echo_memory_steps steps, odometry frame (services/learner/echoes.py)
    echoes: list[np.ndarray] = field(default_factory=list)
    remembered: np.ndarray | None = None  # those of the steps before this one, in this step's goal frame
    follow: int | None = None  # the boundary follower's direction for this step, None when it does not lead
    map: TrialMap | None = None  # [ours] services/learner/trial_map.py (reflex.follower "map")


class Learner:
    def __init__(self, config: LearnerConfig | None = None, rng: np.random.Generator | None = None,
                 n_inputs: int = 40, sensing: SensingConfig | None = None):
        config = config if config is not None else LearnerConfig()
        sensing = sensing if sensing is not None else SensingConfig()
        self.config = config
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.sensing = sensing
        self.net = Network(n_inputs, config)
        self.mode = "learn"
        self.trials_done = 0
        self.steps_done = 0
        # [ours] the map kept from trial to trial (ReflexConfig.map_across_trials); None: a new one each trial
        self._map = self._trial_map() if self.config.reflex.map_across_trials else None
        self._guard_weighing = Weighing.for_guard(self.config.reflex)
        self._trial = self._new_trial()

    # ---------------------------------------------------------------- trial lifecycle
    def start_trial(self, mode: str = "learn") -> None:
        if mode not in ("learn", "greedy"):
            raise ValueError(f"mode must be 'learn' or 'greedy', not {mode!r}")
        self.mode = mode
        self._trial = self._new_trial()

    def _new_trial(self) -> _Trial:
        cfg = self.config
        if self._map is not None:
            self._map.weaken()
        return _Trial(boundary=BoundaryFollower(cfg.reflex),
                      map=self._map if self._map is not None else self._trial_map(),
                      loops=LoopEscape(cfg.loop_radius_m, cfg.loop_min_steps, cfg.escape_steps))

    def _trial_map(self) -> TrialMap | None:
        """[ours] The trial map, when the boundary follower leads by it (ReflexConfig.follower "map")."""
        cfg = self.config.reflex
        if cfg.follower != "map" or cfg.follow_after_steps <= 0:
            return None
        return TrialMap.from_config(cfg, ir_seen_m=ir_seen_m(self.sensing))

    def end_trial(self) -> None:
        """The trial is over (goal, step limit or abort): forget the step in flight."""
        if self._trial.pending is not None or self._trial.path:
            self.trials_done += 1
        self._trial = self._new_trial()

    @property
    def trial_map(self) -> TrialMap | None:
        """[ours] The map this trial leads by (None without the map follower): for plots and diagnosis."""
        return self._trial.map

    @property
    def follower_leads(self) -> bool:
        """[ours] Whether the boundary follower chose this trial's next reflex direction (boundary.py): for
        diagnosis (bench/step_trace.py)."""
        return self._trial.follow is not None

    @property
    def learning(self) -> bool:
        return self.mode == "learn"

    # ---------------------------------------------------------------- one control step
    def observe(self, obs: Observation, feedback: Feedback | None = None, act: bool = True) -> Outcome:
        """Learn from the last step (if ``feedback``) and, if ``act``, choose the next action."""
        x = np.asarray(obs.x, dtype=float)
        trial = self._trial
        pending = trial.pending
        self._remember(x, obs, feedback if pending is not None else None, act)
        learning = Learning()
        decision: Decision | None = None
        grew = goal_update = False

        if feedback is not None and pending is not None:
            trial.pending = None  # consumed: a reflex chosen below sets the next one
            at_goal = feedback.goal_reached
            # b_i: the value of where the action led. At the goal it is 0 (section V.C).
            i: int | None = None
            if at_goal:
                b_i = 0.0
            else:
                cls = self.net.classify(x)
                if cls.winner is None and act and self.learning:
                    decision = self._reflex(x, obs, cls, reason="unexperienced")  # VI.A first: it defines i
                    grew = True
                    i = decision.module
                elif cls.winner is None:
                    b_i = self._estimate_b(x, obs, self._reflex_direction(x, obs))
                else:
                    i = cls.winner
                if i is not None:
                    b_i = float(self.net.b[i])
            if self.learning and pending.module >= 0:
                trial.path.append((pending.module, feedback.z))
                if i == pending.module and self.config.self_transition == "skip" and not feedback.collision:
                    # [ours] still in module j's region: j learns once, from the step that leaves it,
                    # with the cost of the whole stay (a semi-Markov TD step). A collision is never
                    # skipped: the module must learn at once that its action hit something.
                    trial.carry_z += feedback.z
                    trial.stay = pending if pending.source == "network" else None
                else:
                    trial.stay = None
                    learning = self._learn(pending, trial.carry_z + feedback.z, b_i, feedback.collision)
                    trial.carry_z = 0.0
                if at_goal:
                    self._backward_update(trial.path)  # VI.D
                    if self.config.shortcut_rate > 0.0:
                        self._learn_shortcuts(trial.steps, obs.odom)
                    goal_update = True
            self.steps_done += 1
            if at_goal:
                act = False

        if act and decision is None and (takeover := self._takeover()) is not None:
            # [ours] the reflexes lead, whatever the modules say here (the network grows, as for
            # unexperienced situations)
            decision, grew = self._reflex_step(x, obs, Classification.none(), reason=takeover)
        if decision is not None and decision.source == "reflex":
            trial.loops.spend()  # a reflex step, of the escape or for an unexperienced situation (VI.A above)
        if act and decision is None:
            cls = self.net.classify(x)
            if cls.winner is None:
                decision, grew = self._reflex_step(x, obs, cls, reason="unexperienced")
            else:
                decision, grew = self._vetted(x, obs, cls, self._network_action(x, cls))
        if decision is not None:
            decision.direction_deg = float(wrap_deg(decision.direction_deg))
            if self.learning and decision.module is not None and self.config.shortcut_rate > 0.0:
                trial.steps.append((decision.module, x, obs.odom[0], obs.odom[1], obs.goal_bearing_deg))
        else:
            trial.pending = None
        return Outcome(decision, learning, grew, goal_update)

    def _remember(self, x: np.ndarray, obs: Observation, feedback: Feedback | None, act: bool) -> None:
        """[ours] What this trial remembers of the step, before anyone decides: the goal's unwrapped turn
        (reflexes.py), the loop watch (loops.py), the echo memory (echoes.py), the trial map
        (trial_map.py), the bump memory and the boundary follower's watch (boundary.py). ``feedback``: the
        last step's, if it had a decision."""
        trial = self._trial
        trial.goal_turn = unwrap_goal_turn(trial.goal_turn, obs.travel_deg, self.config.reflex.goal_turn_limit_deg)
        if abs(trial.goal_turn) > 180.0 and self._safe(x, 0):
            # more than half a turn round an obstacle, and the way to the goal is free: nothing left to
            # go round (without this, a robot that circled the goal would "unwind" by driving away)
            trial.goal_turn = float(wrap_deg(-obs.travel_deg))
        if act and self.learning and self.config.escape_steps > 0:
            trial.loops.watch((obs.odom[0], obs.odom[1]))
        if self.config.reflex.echo_memory_steps > 0:
            self._remember_echoes(x, obs)
        if trial.map is not None:
            n = self.config.n_directions
            bearings = obs.goal_bearing_deg + np.arange(n) * self.config.direction_step_deg
            trial.map.see(obs.odom[:2], bearings, decode_ir(x[:n], self.sensing), decode_sonar(x[n:2 * n], self.sensing))
        if feedback is None:
            trial.follow = self._follow(x, obs) if act else None
            return
        assert trial.pending is not None  # feedback is passed only for a step that had a decision
        trial.collided_direction = self._direction_index(trial.pending) if feedback.collision else None
        trial.bumps = [(bx, by, h, left - 1) for bx, by, h, left in trial.bumps if left > 1]
        if feedback.collision and self.config.reflex.bump_memory_steps > 0:
            trial.bumps.append((*obs.odom, self.config.reflex.bump_memory_steps))
        if feedback.collision and trial.map is not None:
            # [ours] the bump goes where the bumpers felt it (ReflexConfig.map_bump_at_contact), else ahead
            felt = feedback.contact_deg if self.config.reflex.map_bump_at_contact else None
            trial.map.bump(obs.odom[:2], obs.odom[2] + (felt if felt is not None else 0.0))
        trial.follow = self._follow(x, obs) if act and not feedback.goal_reached else None

    def _takeover(self) -> DecisionReason | None:
        """[ours] Whether one of our mechanisms hands this step to the reflexes whatever the modules say: the
        loop escape (the robot came back where it was: loops.py), else the boundary follower (no progress
        toward the goal: boundary.py)."""
        trial = self._trial
        if self.learning and trial.loops.leads:
            return "loop_escape"
        if trial.follow is not None:
            return "boundary"
        return None

    def _vetted(self, x: np.ndarray, obs: Observation, cls: Classification,
                decision: Decision) -> tuple[Decision, bool]:
        """[ours] The network's move (IV.B), unless the reflexes know it to be unsafe; then they take the step
        and the network grows there (in greedy mode they act alone). Whether it grew.

        * ``remembered_bump``: the move collided before here (this trial nearby, or any trial from a
          situation a bump's exemplar contains; ReflexConfig.remember_bumps);
        * ``near_echo``: the move runs into an echo seen now or in the last steps, a jamb's end by a door
          post (ReflexConfig.network_guard_m), also when a neighbour lent the reflexes' replacement.
        """
        grew = False
        if self.config.reflex.remember_bumps:
            unsafe = self._unsafe(x, obs, remembered=True)
            if unsafe[round(decision.direction_deg / self.config.direction_step_deg) % len(unsafe)]:
                decision, grew = self._reflex_step(x, obs, Classification.none(cls.activations), unsafe,
                                                   reason="remembered_bump")
        if decision.source == "network" and not self._guard_passes(x, decision.direction_deg):
            decision, grew = self._reflex_step(x, obs, Classification.none(cls.activations), reason="near_echo")
        if decision.source == "network" and self._map_way(x, obs, decision.direction_deg) is not None:
            decision, grew = self._reflex_step(x, obs, Classification.none(cls.activations), reason="map_guard")
        return decision, grew

    def _map_way(self, x: np.ndarray, obs: Observation, direction_deg: float) -> int | None:
        """[ours] The map guard (ReflexConfig.map_guard, trial_map.guard): None if a step toward
        ``direction_deg`` keeps to the map's way to the goal, else the best safe step along that way."""
        trial = self._trial
        if trial.map is None or not self.config.reflex.map_guard:
            return None
        return guard(trial.map, obs.odom[:2], obs.goal_bearing_deg, obs.goal_distance_m, direction_deg,
                     self._map_safe(x, obs, trial.map.margin_m), self.config.reflex.map_guard_m, self._guard_weighing)

    def _allowed(self, x: np.ndarray, obs: Observation) -> np.ndarray:
        """Directions neither a bump memory (:meth:`_unsafe`) nor the last step's collision rules out."""
        trial = self._trial
        allowed = ~self._unsafe(x, obs, remembered=True)
        if self.config.reflex.collision_memory and trial.collided_direction is not None:
            allowed[[(trial.collided_direction + k) % len(allowed) for k in (-1, 0, 1)]] = False
        return allowed

    def _map_safe(self, x: np.ndarray, obs: Observation, margin_m: float,
                  allowed: np.ndarray | None = None) -> np.ndarray:
        """The allowed directions along which the body, kept ``margin_m`` off what is seen now, can take a step
        (the map keeps it as far off what it holds: its margin, or the follower's squeeze)."""
        trial = self._trial
        assert trial.map is not None
        allowed = self._allowed(x, obs) if allowed is None else allowed
        return allowed & (self._free(x, trial.remembered, margin_m=margin_m) >= NOMAD.step_m)

    def _remember_echoes(self, x: np.ndarray, obs: Observation) -> None:
        """[ours] The echo memory (ReflexConfig.echo_memory_steps): the earlier steps' echoes seen from
        here, then this step's kept for the next ones."""
        cfg = self.config.reflex
        trial = self._trial
        here = (obs.odom[0], obs.odom[1])
        trial.remembered = (in_goal_frame(np.concatenate(trial.echoes), here, obs.goal_bearing_deg)
                            if trial.echoes else None)
        ranges = ranges_from_situation(x, self.sensing)
        trial.echoes = [*trial.echoes, echo_points(ranges, here, obs.goal_bearing_deg, cfg.echo_range_m)]
        trial.echoes = trial.echoes[-cfg.echo_memory_steps:]

    def _guard_passes(self, x: np.ndarray, direction_deg: float) -> bool:
        """[ours] The network's guard (ReflexConfig.network_guard_m): the widened body can travel that far
        along the 16 directions nearest ``direction_deg``, seeing this step's and the remembered echoes."""
        cfg = self.config
        if cfg.reflex.network_guard_m <= 0.0:
            return True
        free = self._free(x, self._trial.remembered)
        return bool(free[round(direction_deg / cfg.direction_step_deg) % cfg.n_directions]
                    >= cfg.reflex.network_guard_m)

    # ---------------------------------------------------------------- reflexes and growth (III, V.A, VI.A)
    def _unsafe(self, x: np.ndarray, obs: Observation, remembered: bool) -> np.ndarray:
        """Directions the bumpers ruled out: this trial's bump memory near here and, with ``remembered``,
        the bumps kept by free exemplars whose fields contain the situation (ReflexConfig.remember_bumps)."""
        cfg = self.config
        unsafe = np.zeros(cfg.n_directions, dtype=bool)
        if self._trial.bumps:
            unsafe |= bump_blocked([b[:3] for b in self._trial.bumps], obs.odom[0], obs.odom[1],
                                   obs.goal_bearing_deg, cfg.reflex)
        if remembered and cfg.reflex.remember_bumps:
            hit = self.net.bumps_near(x)  # each with its neighbours, +-22.5 deg
            unsafe[np.concatenate([hit - 1, hit, hit + 1]) % cfg.n_directions] = True
        return unsafe

    def _follow(self, x: np.ndarray, obs: Observation) -> int | None:
        """[ours] The boundary follower's direction for this step, or None (services/learner/boundary.py)."""
        trial = self._trial
        boundary = trial.boundary
        if not boundary.watch(obs.goal_distance_m, obs.odom[:2]):
            return None  # the others lead: what the follower would sense is not needed
        allowed = self._allowed(x, obs)
        if trial.map is not None:
            way = descend(trial.map, obs.odom[:2], obs.goal_bearing_deg, obs.goal_distance_m,
                          self._map_safe(x, obs, trial.map.follow_margin_m, allowed))
            if way is not None:
                return way
        return boundary.direction(self._free(x, trial.remembered), allowed, obs.travel_deg, obs.goal_distance_m,
                                  obs.odom[:2], trial.goal_turn)

    def _reflex_direction(self, x: np.ndarray, obs: Observation, unsafe: np.ndarray | None = None) -> int:
        """The reflex's choice (the boundary follower's while it leads); ``unsafe`` defaults to this trial's
        bump memory alone (:meth:`_unsafe`)."""
        if self._trial.follow is not None:
            return self._trial.follow
        blocked = self._trial.collided_direction if self.config.reflex.collision_memory else None
        if unsafe is None:
            unsafe = self._unsafe(x, obs, remembered=False)
        r = choose_reflex(ranges_from_situation(x, self.sensing), obs.travel_deg, self.config.reflex, blocked,
                          self._trial.goal_turn, unsafe, obs.goal_distance_m, self._trial.remembered)
        way = self._map_way(x, obs, r * self.config.direction_step_deg)
        return r if way is None else way

    def _reflex_step(self, x: np.ndarray, obs: Observation, cls: Classification, unsafe: np.ndarray | None = None,
                     *, reason: DecisionReason) -> tuple[Decision, bool]:
        """The reflexes act, and if learning the network grows (V.A); in greedy mode the reflex alone (its
        bump memories still work): no module, nothing learned."""
        if self.learning:
            return self._reflex(x, obs, cls, unsafe, reason=reason), True
        direction = self._reflex_direction(x, obs, unsafe if unsafe is not None else self._unsafe(x, obs, True))
        self._trial.pending = _Pending(x=x, module=-1, source="reflex", pa=direction)
        return Decision(direction * self.config.direction_step_deg, "reflex", None, reason=reason), False

    def _reflex(self, x: np.ndarray, obs: Observation, cls, unsafe: np.ndarray | None = None, *,
                reason: DecisionReason) -> Decision:
        """The reflexes get control and the situation becomes an exemplar (V.A); ``unsafe``, if known."""
        net = self.net
        free = cls.best_exemplar if cls.best_exemplar is not None and cls.winner is None else None
        unsafe = unsafe if unsafe is not None else self._unsafe(x, obs, remembered=True)
        r = self._reflex_direction(x, obs, unsafe)
        b_est = self._estimate_b(x, obs, r)
        source = "reflex"
        if self.config.grow_from_neighbours and not self._trial.loops.leads:
            # [ours] IV.B's neighbours in V.A (config.grow_from_neighbours): next to a free exemplar, a
            # neighbouring module clearly better than where the reflex's move is estimated to lead lends its
            # pa_m, if safe here (not while the reflexes lead the robot out of a loop)
            m = self._best_neighbour(cls, b_est)
            if m is not None and not unsafe[net.pa[m]] and self._safe(x, int(net.pa[m])) and (
                    self._map_way(x, obs, net.pa[m] * self.config.direction_step_deg) is None):
                r, source, reason = int(net.pa[m]), "network", "grown_from_neighbour"
                b_est = self._estimate_b(x, obs, r)
        centre = net.V[free] if free is not None else x  # VI.C: the free exemplar e_n is the one added
        module = net.overlapping_module(centre, r, b_est, self.config.k_b)
        if module is None:
            b_f = b_est
            if self.config.inherit_b:  # [ours] next to known modules, their experience is the better estimate
                near = net.nearest_overlapping(centre)
                if near is not None:
                    b_f = float(net.b[near])
            module = net.new_module(r, b_f, b_est)
        if free is not None:
            net.assign(free, module)
        else:
            net.add_exemplar(x, module)
        self._trial.pending = _Pending(x=x, module=module, source="reflex", pa=r)  # j learns b_j only (TD)
        return Decision(r * self.config.direction_step_deg, source, module,
                        pa_deg=r * self.config.direction_step_deg, s_deg=0.0, reason=reason)

    def _best_neighbour(self, cls: Classification, b: float) -> int | None:
        """The neighbouring module with the best b_m (IV.B), if b_m beats ``b`` by more than borrow_margin."""
        if not len(cls.neighbours):
            return None
        m = int(cls.neighbours[np.argmax(self.net.b[cls.neighbours])])
        return m if self.net.b[m] > b + self.config.borrow_margin else None

    def _free(self, x: np.ndarray, remembered: np.ndarray | None = None, margin_m: float | None = None) -> np.ndarray:
        """How far (m) the body widened by ``margin_m`` (default: the reflexes' margin) can travel along each of
        the 16 directions, seeing the echoes of ``x`` and ``remembered`` ones (goal-relative positions, echoes.py)."""
        margin = self.config.reflex.margin_m if margin_m is None else margin_m
        return corridor_free(ranges_from_situation(x, self.sensing), margin, remembered=remembered)

    def _safe(self, x: np.ndarray, direction: int) -> bool:
        """The reflexes' test (ii): the widened body can travel lookahead_m along ``direction``."""
        return bool(self._free(x)[direction] >= self.config.reflex.lookahead_m)

    def _estimate_b(self, x: np.ndarray, obs: Observation, r: int) -> float:
        """b_f from the distance of the next location to the goal and to the obstacles in between (V.A).

        [ours] ``-(step_cost * n_goal + obstacle_cost * n_blocked)``: ``n_goal`` is the next location's
        distance to the goal in steps; ``n_blocked`` the part of the goal line within
        ``obstacle_range_m`` (and short of the goal) that the body cannot travel because of a perceived
        obstacle, in steps: an obstacle near and between the robot and the goal means a detour.
        """
        cfg = self.config
        step = NOMAD.step_m
        theta = math.radians(r * cfg.direction_step_deg)
        d = obs.goal_distance_m
        d_next = math.sqrt(max(d * d + step * step - 2.0 * d * step * math.cos(theta), 0.0))
        free = float(self._free(x)[0])
        blocked = max(0.0, min(d_next, cfg.obstacle_range_m) - free)
        return -(cfg.step_cost * d_next + cfg.obstacle_cost * blocked) / step

    # ---------------------------------------------------------------- the output unit (IV.B, eqs. 1-3)
    def _sigma(self, c: int) -> float:
        cfg = self.config
        return min(cfg.sigma_floor + cfg.sigma_per_count * c, cfg.sigma_max)  # sigma grows with c_j

    def _network_action(self, x: np.ndarray, cls) -> Decision:
        cfg = self.config
        net = self.net
        j = cls.winner
        a = cls.activations
        if not self.learning:  # greedy: pa_j and s = mu
            pa = int(net.pa[j])
            mu = net.mu(j, a)
            s_u = float(np.clip(mu, -1.0, 1.0))
            self._trial.pending = _Pending(x=x, module=-1, source="network", pa=pa, s_u=s_u)  # nothing to learn
            return Decision(pa * cfg.direction_step_deg + s_u * cfg.s_max_deg, "network", j,
                            pa_deg=pa * cfg.direction_step_deg, s_deg=s_u * cfg.s_max_deg, mu=mu, sigma=0.0,
                            reason="own")
        stay = self._trial.stay
        if cfg.explore_per_visit and stay is not None and stay.module == j:
            # [ours] still in the region entered with ``stay``: the same pa and the same draw of eq. 2's
            # noise (l - mu), so that the stay is one exploratory action, learned from once when it ends
            mu = net.mu(j, a)
            s_u = float(np.clip(mu + stay.l_u - stay.mu_u, -1.0, 1.0))
            self._trial.pending = replace(stay, s_u=s_u)
            return Decision(stay.pa * cfg.direction_step_deg + s_u * cfg.s_max_deg, "network", j,
                            pa_deg=stay.pa * cfg.direction_step_deg, s_deg=s_u * cfg.s_max_deg, mu=mu,
                            sigma=stay.sigma_u, reason="stay")
        if net.c[j] % cfg.pa_period != 0:
            pa = int(net.pa[j])
        else:  # the best neighbour's knowledge: pa_m of the neighbouring module with the best b_m ...
            m = self._best_neighbour(cls, float(net.b[j]))
            pa = int(net.pa[m if m is not None else j])  # ... if it is clearly better than j (borrow_margin)
        mu = net.mu(j, a)  # eq. 1
        sigma = self._sigma(int(net.c[j]))
        l_u = float(self.rng.normal(mu, sigma)) if sigma > 0.0 else mu  # eq. 2 (sigma = 0: l = mu)
        s_u = float(np.clip(l_u, -1.0, 1.0))  # eq. 3
        self._trial.pending = _Pending(x=x, module=j, source="network", a=a.copy(), l_u=l_u, mu_u=mu,
                                       sigma_u=sigma, pa=pa, s_u=s_u)
        return Decision(pa * cfg.direction_step_deg + s_u * cfg.s_max_deg, "network", j,
                        pa_deg=pa * cfg.direction_step_deg, s_deg=s_u * cfg.s_max_deg, mu=mu, sigma=sigma,
                        reason="own" if pa == net.pa[j] else "borrowed")

    def _direction_index(self, pending: _Pending) -> int:
        """Nearest of the 16 directions to the action that was taken (for the collision memory)."""
        angle = pending.pa * self.config.direction_step_deg + pending.s_u * self.config.s_max_deg
        return round(angle / self.config.direction_step_deg) % self.config.n_directions

    # ---------------------------------------------------------------- learning (V.B-D, VI.B-C)
    def _td(self, j: int, delta: float) -> None:
        """Eq. 6: b_j += eta * delta, eta = 0.75 when better than expected, 0.075 otherwise."""
        cfg = self.config
        self.net.b[j] += (cfg.eta_better if delta >= 0.0 else cfg.eta_worse) * delta

    def _learn(self, p: _Pending, z: float, b_i: float, collided: bool = False) -> Learning:
        """Learn from module j's last step (or stay): delta = z + b_i - b_j (eqs. 4-8, VI.B-C)."""
        cfg = self.config
        net = self.net
        j = p.module
        b_j = float(net.b[j])
        delta = z + b_i - b_j
        result = Learning(z=z, b_j=b_j, b_i=b_i, delta=delta, reward=delta > 0.0)
        bump = self._direction_index(p) if collided and cfg.reflex.remember_bumps else None  # [ours] kept below
        if p.source == "reflex":
            # The reflex chose, not module j: only j's estimate learns from what happened (TD, eq. 6).
            self._td(j, delta)
            if bump is not None:  # the bump is remembered as for a network step
                net.add_free_exemplar(p.x, float(net.d[j]), bump)
            return result
        if delta >= cfg.k_z and not (collided and cfg.collision_is_bad):  # VI.B performing within expectations
            result.opportunity = "within_expectations"
            # exemplars allocated since the decision (VI.A of the next step) had no activation then
            assert p.a is not None  # a network step of a module keeps its activations (_network_action)
            a = p.a = np.pad(p.a, (0, net.n_exemplars - len(p.a)))
            net.tune(j, p.x, a)  # (i) eq. 4
            alpha = cfg.alpha_reward if delta > 0.0 else cfg.alpha_penalty
            # eq. 8: d ln N / d w_k; with sigma = 0 the action was the mean: nothing to credit
            phi = a * (p.l_u - p.mu_u) / (p.sigma_u ** 2) if p.sigma_u > 0.0 else np.zeros_like(a)
            step = alpha * delta * phi  # (ii) eq. 7
            moved = abs(float(step @ a))  # how far this moves mu at the situation learned from
            if moved > cfg.as_step_max:  # [ours] a TD error of several steps' cost must not fling the output
                step *= cfg.as_step_max / moved
            net.update_weights(j, step)
            self._td(j, delta)  # (iii) eq. 6
            if delta > cfg.delta_tolerance:  # (iv) reward
                net.d[j] = min(net.d[j] + cfg.d_delta, cfg.d_max)
                net.c[j] = 0
                self._move_pa(j, p)
            else:  # (iv) penalty: c_j counts the uses that did not improve (config.c_counts)
                penalty = delta < -cfg.delta_tolerance
                if penalty or cfg.c_counts == "not_improved":
                    net.c[j] += 1
                if penalty and net.d[j] > cfg.k_d:
                    net.d[j] = max(net.d[j] - cfg.d_delta, cfg.k_d)
        else:  # VI.C performing rather badly: the situation needs another module
            result.opportunity = "rather_badly"
            net.add_free_exemplar(p.x, float(net.d[j]), bump)
            if net.d[j] > cfg.k_d:
                net.d[j] = max(net.d[j] - cfg.d_delta, cfg.k_d)
        return result

    def _move_pa(self, j: int, p: _Pending) -> None:
        """VI.B reward: pa_j becomes the prototypical action nearest pa + s.

        [ours] The module's weights are shifted so that, at this situation, pa_j + mu still
        gives the rewarded action; otherwise every move of pa_j would add 22.5 deg on top of s.
        The shift is the least-norm one, scaled down where the exemplars are barely active.
        """
        cfg = self.config
        net = self.net
        action_deg = p.pa * cfg.direction_step_deg + p.s_u * cfg.s_max_deg
        new_pa = round(action_deg / cfg.direction_step_deg) % cfg.n_directions
        old_pa = int(net.pa[j])
        if new_pa == old_pa and p.pa == old_pa:
            return
        net.pa[j] = new_pa
        assert p.a is not None  # _learn padded it before rewarding the step
        self._shift_mu(j, p.a, wrap_deg((p.pa - new_pa) * cfg.direction_step_deg) / cfg.s_max_deg)

    def _shift_mu(self, j: int, a: np.ndarray, shift_u: float) -> None:
        """The least change of module j's weights that moves mu by ``shift_u`` at the situation whose
        activations are ``a``; at the edge of the fields (sum of a_k^2 < 1) only part of it, so that a
        barely active exemplar never gets a huge weight."""
        members = self.net.members(j)
        a = a[members]
        norm = float(a @ a)
        if norm <= 0.0:
            return
        step = np.zeros(self.net.n_exemplars)
        step[members] = shift_u * a / max(norm, 1.0)
        self.net.update_weights(j, step)

    def _backward_update(self, path: list[tuple[int, float]]) -> None:
        """VI.D: at the goal, update every b_j along the path in reverse chronological order.

        With ``self_transition = "skip"`` consecutive steps in one module are one pair whose z is
        the cost of the whole stay, as in the online update.
        """
        pairs: list[list] = []
        for j, z in path:
            if pairs and pairs[-1][0] == j and self.config.self_transition == "skip":
                pairs[-1][1] += z
            else:
                pairs.append([j, z])
        b_next = 0.0
        eta = self.config.backward_eta
        for j, z in reversed(pairs):
            delta = z + b_next - float(self.net.b[j])
            if eta is None:
                self._td(j, delta)  # eq. 6, with its two rates
            else:
                self.net.b[j] += eta * delta
            b_next = float(self.net.b[j])

    def _learn_shortcuts(self, steps: list[tuple[int, np.ndarray, float, float, float]],
                         goal_odom: tuple[float, float, float]) -> None:
        """[ours] At the goal, after VI.D: each step's module turns its move there ``shortcut_rate`` of the
        way toward the straight line the rangers saw free to a later point of the path that saves steps
        (services/learner/shortcuts.py; config.shortcut_rate)."""
        if not steps:
            return
        cfg = self.config
        points = np.array([(s[2], s[3]) for s in steps] + [goal_odom[:2]])
        free = np.array([self._free(s[1]) for s in steps])
        echoes = None  # [ours] the echo memory of the whole path (ReflexConfig.echo_memory_steps): see shortcuts.py
        if cfg.reflex.echo_memory_steps > 0:
            echoes = [echo_points(ranges_from_situation(x, self.sensing), (ox, oy), bearing, cfg.reflex.echo_range_m)
                      for _, x, ox, oy, bearing in steps]
        targets = shortcut_directions(points, np.array([s[4] for s in steps]), free, NOMAD.step_m,
                                      cfg.shortcut_horizon_steps, cfg.shortcut_min_saving, echoes,
                                      NOMAD.radius_m + cfg.reflex.margin_m)
        for (j, x, *_), target in zip(steps, targets, strict=True):
            if target is not None:
                self._turn_toward(j, x, target)

    def _turn_toward(self, j: int, x: np.ndarray, target_deg: float) -> None:
        """[ours] Module j's move at situation x, pa_j + mu, turns ``shortcut_rate`` of the way to
        ``target_deg``: pa_j becomes the prototypical action nearest the new move, and the weights change
        least so that mu gives the rest (as VI.B's move of pa_j does)."""
        cfg = self.config
        net = self.net
        a = net.activations(x)
        if not np.any(a[net.members(j)] > 0.0):
            return  # the module no longer answers x (its exemplars were tuned away): nothing to turn there
        current = net.pa[j] * cfg.direction_step_deg + float(np.clip(net.mu(j, a), -1.0, 1.0)) * cfg.s_max_deg
        desired = current + cfg.shortcut_rate * float(wrap_deg(target_deg - current))
        net.pa[j] = round(desired / cfg.direction_step_deg) % cfg.n_directions
        residual_u = float(wrap_deg(desired - net.pa[j] * cfg.direction_step_deg)) / cfg.s_max_deg
        self._shift_mu(j, a, residual_u - net.mu(j, a))

    # ---------------------------------------------------------------- state
    def counts(self) -> dict[str, int]:
        return {"modules": self.net.n_modules, "exemplars": self.net.n_exemplars - self.net.n_free,
                "free_exemplars": self.net.n_free}

    def travel_relative(self, heading_deg: float, goal_bearing_deg: float) -> float:
        return float(wrap_deg(heading_deg - goal_bearing_deg))

    def state(self) -> dict:
        state = {"network": self.net.state(), "rng": self.rng.bit_generator.state,
                 "trials_done": self.trials_done, "steps_done": self.steps_done, "config": self.config.to_dict()}
        if self._map is not None:
            state["map"] = self._map.state()
        return state

    def load_state(self, state: dict) -> None:
        self.net.load_state(state["network"])
        if self._map is not None and "map" in state:
            self._map.load_state(state["map"])
        self.rng.bit_generator.state = state["rng"]
        self.trials_done = int(state["trials_done"])
        self.steps_done = int(state["steps_done"])


__all__ = ["Decision", "Feedback", "Learner", "Learning", "Observation", "Outcome", "angular_distance"]
