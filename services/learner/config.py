"""Every constant of the TESEO learner, in one typed, documented place.

Constants the paper gives are marked [paper, section]. Constants the paper
leaves open are marked [ours] with the reason for the value; their effect is
measured by ``bench/sweep_learner.py`` and reported in ``docs/learner.md``.

Units: the output unit works in *normalised* units u = s / 45 deg, so that
u is in [-1, 1] (docs/architecture.md, "Normalised units": in degrees the
paper's learning rates would barely move the output). Distances in the input
space are Euclidean over the 40 components divided by ``metric_scale``.
"""

from __future__ import annotations

from dataclasses import asdict, field
from typing import Annotated, Literal

from pydantic import Field

from runtime import settings
from runtime.settings import Count, Fraction, HalfTurnDeg, NonNegative, NonPositive, Positive, PositiveCount
from runtime.settings import settings as validated


@validated
class ReflexConfig:
    """The basic reflexes (section III): pick one of the 16 sensor directions that is
    (i) close to the current direction of travel, (ii) safe, (iii) toward the goal. [ours]

    A direction is *safe* when the body, widened by ``margin_m`` on each side, can travel
    ``lookahead_m`` along it without reaching an echo. Among the safe directions within
    ``max_turn_deg`` of the direction of travel (inertia: what makes the reflexes follow walls
    instead of oscillating) the one nearest the goal wins, the goal's angle measured on the side
    the robot has been going round (services/learner/reflexes.py). If none is safe there, the most
    open safe direction (a dead end is left by its open side); if none is safe at all, the
    direction with the most free range.
    """

    #: lateral margin (m) beyond the body's radius: the widened body (0.81 m) goes through the 1.1 m
    #: the rangers see of a doorway and, centred, clears door posts up to 0.16 m inside the jambs.
    margin_m: NonNegative = 0.18
    #: when no safe direction within max_turn_deg brings the goal nearer, those safe for the body widened
    #: by only this much (m) compete too: a gap beside an obstacle that the fully widened body does not fit.
    #: Less squeezes through more gaps but past more door jambs, behind which the invisible posts stand: 0.10
    #: got round office_corridor_obstacle's box in 19 of 30 trials (7 at 0.14), but on 40 generated
    #: training worlds gave 407 collisions against 345 and on the training suite 74 against 63
    #: (docs/notes/2026-12-21-follower-variants.md).
    squeeze_margin_m: NonNegative = 0.14
    #: the goal is in sight when the body widened by this (m) can travel all the way to it: then the reflex
    #: heads straight for it. The bare body: the rays are 22.5 deg apart and a box's corner between two of
    #: them goes unseen, but with the squeeze margin (0.14) trapped first trials on the clutter training
    #: worlds went from 1 to 3 in 100 (docs/notes/2026-12-25-reflex-fallback.md)
    sight_margin_m: NonNegative = 0.0
    #: free travel (m) the widened body needs: two steps, so the reflexes turn before the emergency
    #: routine has to stop them.
    lookahead_m: NonNegative = 0.5
    max_turn_deg: HalfTurnDeg = 45.0
    #: if nothing is safe within max_turn_deg, the goal-nearest safe direction within this (deg) of
    #: the travel direction, before the most open one: a doorway beside the robot is taken.
    wide_turn_deg: HalfTurnDeg = 90.0
    #: ... if that direction is open for at least this (m); else the most open one (a dead end's way out).
    wide_open_m: NonNegative = 1.2
    #: openness is compared up to this range (m): beyond it every direction is equally open.
    open_cap_m: Positive = 2.0
    #: the goal's unwrapped angle from the travel direction is kept within +-this (deg), so that one
    #: turn too many (e.g. the network's) never makes the reflexes circle a full turn to unwind it.
    goal_turn_limit_deg: NonNegative = 270.0
    #: after a collision the direction that collided (+-22.5 deg) is unsafe for the next decision:
    #: the bumpers felt what the rangers could not see.
    collision_memory: bool = True
    #: [ours] bump memory: for this many decisions after a collision, while the robot is within
    #: ``bump_radius_m`` of where it collided, headings within ``bump_halfwidth_deg`` of the one that
    #: collided are unsafe (reflexes.bump_blocked): the bumpers felt what the rangers could not see.
    #: Local and finite, so a doorway is tried again from a little aside instead of being blocked.
    bump_memory_steps: Count = 6
    bump_radius_m: NonNegative = 0.3
    bump_halfwidth_deg: HalfTurnDeg = 30.0
    #: [ours] a step that collided leaves a free exemplar (VI.C; a reflex step too) with the direction that
    #: collided: in any later trial, wherever that exemplar's field contains the situation, the direction
    #: (+-22.5 deg) is unsafe for the reflexes, and a network action along it is handed to them (as it is
    #: near a bump of this trial). The bumpers felt a door post the rangers cannot see; the network remembers.
    remember_bumps: bool = True
    #: [ours] echo memory (services/learner/echoes.py): the echoes nearer than ``echo_range_m`` that the
    #: rangers saw in the last ``echo_memory_steps`` steps, where dead reckoning put them, count for every
    #: safety test here besides this step's: at a doorway they show jamb ends this step's rays miss.
    #: At the goal a shortcut must keep the widened body off the echoes of every step it replaces
    #: (services/learner/shortcuts.py). 0 turns the memory off, for the shortcuts too.
    echo_memory_steps: Count = 2
    #: the infrared's echoes only (it sees 0.6 m; the situation trusts it below 0.58 m). A sonar places its
    #: echo on the beam's axis wherever in the beam the reflector is, so a sonar echo remembered from
    #: another place lands where nothing is: with them (1.5 m) the 0.95 m beside office_corridor_obstacle's
    #: box looked closed, and the learner got round the box in 8 of 30 trials (docs/learner.md).
    echo_range_m: NonNegative = 0.55
    #: [ours] the network's guard: a network move along which the widened body, seeing this step's and
    #: the remembered echoes, cannot travel this far (m; about one step) is handed to the reflexes
    #: (reason "near_echo"). 0 turns the guard off.
    network_guard_m: NonNegative = 0.25
    #: [ours] boundary following (services/learner/boundary.py): after this many steps in which the trial's
    #: best goal distance did not improve by ``follow_progress_m`` (m), the robot heads for the goal until
    #: blocked, then follows the boundary that blocks it until DistBug's leave rule: the paper's reflexes
    #: circle in a room whose only door leads away from the goal. 0 turns it off (the paper's reflexes).
    follow_after_steps: Count = 20
    follow_progress_m: NonNegative = 0.3
    #: ... and in those steps it came back within this (m, two steps) of where it had been: a robot going
    #: round in circles, not one on a long detour (a route that leads away from the goal first).
    follow_revisit_m: NonNegative = 0.5
    #: while following, the direction turned furthest toward the boundary's side that the widened body can
    #: travel this far (m) is taken: short enough to turn through a door beside the robot, long enough not
    #: to turn into the wall it follows (about its distance from it, plus the lookahead).
    follow_open_m: Positive = 0.9
    #: [ours] what leads while the follower does: "map", the shortest way to the goal through what this
    #: trial has not found blocked (trial_map.py: planning with the free-space assumption), with the hand
    #: rule where that way has no safe step; "boundary", the hand rule and DistBug's leave rule alone
    #: (boundary.py). Chosen on training worlds: docs/notes/2026-12-21-trial-map.md.
    follower: Literal["boundary", "map"] = "map"
    #: the trial map's cells (m) and how far a sonar range counts as an echo (m; the infrared's always does)
    map_cell_m: Positive = 0.1
    map_sonar_seen_m: Positive = 2.5
    #: the map's way keeps the centre radius + map_margin_m off every infrared echo, and weighs each cell
    #: within map_soft_margin_m beyond that up to 1 + map_soft_weight (a door is passed down its middle);
    #: a cell that near a sonar echo alone costs map_sonar_weight more (a phantom must not close a door)
    map_margin_m: NonNegative = 0.12
    map_soft_margin_m: Positive = 0.3
    map_soft_weight: NonNegative = 4.0
    map_sonar_weight: NonNegative = 20.0
    #: how far beyond what it holds, the robot and the goal the map extends (m): free until seen
    map_pad_m: Positive = 1.5
    #: [ours] the follower squeezes: while it leads (the robot is trapped), its way on the map and its safe
    #: steps keep the body only this far (m) beyond its radius off the infrared echoes, not map_margin_m.
    #: The margin is comfort; a gap the body fits with less may be the only way out (boxes 0.74 m apart,
    #: which the map's 0.1 m cells can make look narrower than the 0.69 m its margin needs). Half the map's
    #: margin, set once; training sets: notes/2026-12-25-follower-squeeze.md
    map_follow_margin_m: NonNegative = 0.06
    #: [ours] the trodden way (trial_map.py): a cell the body's centre has crossed, in this trial or an
    #: earlier one, is blocked only by an infrared echo in it, not by a bump's or an echo's margin: one
    #: bump by a door post must not shut a door the robot has driven through. Training sets:
    #: notes/2026-12-25-trodden-way.md
    map_trodden_way: bool = True
    #: [ours] a bump goes on the map where the bumpers felt the contact (StepReport.contact_deg), not straight
    #: ahead: door posts are met about 50 deg off the heading, so ahead puts the bump 0.2 m into the doorway
    map_bump_at_contact: bool = True
    #: [ours] the map is kept from trial to trial (each trial's odometry starts in the same frame), each echo
    #: it holds weakened to one hit at a new trial (the first ray through takes back one that dead
    #: reckoning misplaced): what trial 1 found blocked, the next ones know (trial_map.py). False: a new map
    #: each trial.
    map_across_trials: bool = True
    #: [ours] the map guard (trial_map.guard): a step, the network's, the reflexes' or a neighbour's lent
    #: pa, whose landing's way to the goal on the map is more than map_guard_m longer than the best safe
    #: step's (0.13 m: half a step, so a move within about 60 deg of the way passes in the open) is refused:
    #: the network's goes to the reflexes, a reflex's or a lent pa becomes that best step. Off: only the
    #: follower uses the map.
    map_guard: bool = True
    map_guard_m: NonNegative = 0.13
    #: the guard's way weighs each cell within map_guard_soft_margin_m beyond the map's clearance up to
    #: 1 + map_guard_soft_weight (it keeps off the jambs, where invisible posts stand; a band half the
    #: follower's, so a known gap between boxes looks less dear than the unknown round them), and ignores
    #: sonar echoes (a phantom must not turn the robot from a door). Training sets: notes/2026-12-24-map-guard.md
    map_guard_soft_weight: NonNegative = 4.0
    map_guard_soft_margin_m: Positive = 0.15
    #: and a cell no ray has crossed costs 1 + map_guard_unseen_weight: the free-space assumption, tempered,
    #: so the guard keeps to a way known free rather than send the robot into the unknown round a known
    #: narrow gap (the robot drove round the whole of clutter_hall by the unknown)
    map_guard_unseen_weight: NonNegative = 0.5


@validated
class LearnerConfig:
    """Bounds in the annotations (runtime/settings.py): an unknown key or a value out of range is refused
    wherever the configuration is made, so a nonsense override never starts a run."""

    # --- exemplars and receptive fields (section IV.A) ---------------------------------
    d_init: Positive = 0.5  # [paper V.A] width d_f of a new module's receptive fields
    d_delta: NonNegative = 0.1  # [paper VI.B, VI.C] d_j += 0.1 on reward, -= 0.1 on penalty / rather badly
    k_d: NonNegative = 0.5  # [ours] d_j is decreased only while above k_d: keeps a field able to match noise
    #: [ours] a cap the paper does not state: a module rewarded again and again (d_j += 0.1 each time)
    #: would otherwise swallow its neighbours' situations, and wide fields alias places whose best
    #: actions differ (docs/learner.md: metric_scale and d_max). 0.7: over 15 trials, fields grown to 1
    #: carried moves from the office into the doorway and trials got lost again.
    d_max: Positive = 0.7
    #: [ours] the weighted Euclidean distance over the 40 inputs is divided by this. With ir_weight 4,
    #: 0.8 makes a field on the open floor span a few steps of travel and one beside a wall or in the
    #: doorway about one (docs/learner.md: wider fields alias the doorway and collide; narrower ones
    #: learn the route but not the office around it).
    metric_scale: Positive = 0.8
    #: [ours] per-component differences are capped at this before the Euclidean sum, so that one
    #: lost sonar echo (a component jumping to 1) cannot throw a situation out of every field.
    metric_cap: Positive = 0.3
    #: [ours] weight of the 8 goal-distance components in the metric (the sonar components weigh 1).
    goal_weight: NonNegative = 3.0
    #: [ours] weight of the 16 infrared components in the metric (the sonar's weigh 1). The infrared sees
    #: only what is near (<= 0.6 m): weighed up, situations beside a wall or in a doorway stay apart
    #: while the open floor, where every infrared reads 1, generalises over wide fields (metric_scale).
    ir_weight: NonNegative = 4.0
    #: [ours] when the next situation is classified by the same module, learn from the step ("learn",
    #: the paper's rule) or wait until the module is left ("skip").
    self_transition: Literal["skip", "learn"] = "skip"
    #: [ours] with "skip": while the robot stays in a module's region, the module keeps the pa and the
    #: draw of eq. 2's noise it chose on entering, so the stay is one exploratory action (a module that
    #: spans several steps explores by bending the whole stretch, not by jittering each step).
    explore_per_visit: bool = False
    #: [ours] activation a = (1 - (r/d)^2)^2 for r < d, else 0: 1 at the centre, 0 at the edge and
    #: outside (compact support), smooth so that tuning and AS see graded activations.
    field_shape: Literal["biweight", "linear"] = "biweight"  # or "linear": a = 1 - r/d

    # --- output unit (section IV.B) --------------------------------------------------
    #: [paper IV.A] as many prototypical actions as reflexes, 22.5 deg apart; the reflexes' 16 sensor directions
    #: index the same arrays, so no other number works.
    n_directions: Literal[16] = 16
    s_max_deg: Annotated[float, Field(gt=0.0, le=180.0)] = 45.0  # [paper eq. 3] s in [-45, 45]
    pa_period: PositiveCount = 3  # [paper IV.B] pa_j unless c_j is divisible by 3, then best-b neighbour's pa
    #: [ours] the neighbours whose pa IV.B's rule may borrow: modules with an exemplar within this many
    #: field widths of the situation. 1 is the paper's "modules that classify the situation"; 2 is
    #: V.A's overlap test (a field centred at the situation would overlap theirs), so the critic's
    #: knowledge of nearby places guides the action while classification stays narrow (docs/learner.md).
    neighbour_scale: NonNegative = 2.0
    #: [ours] the neighbour's pa is borrowed only if its b_m beats the winner's b_j by more than this (the
    #: cost of 13-20 steps); else pa_j. With the bare argmax over the neighbours' b, which each trial's
    #: backward update reshuffles, a learned route changed from its first step (docs/learner.md). 4 rather
    #: than 3 since neighbours lend beyond the fields too (neighbours_beyond_fields), where they are more.
    borrow_margin: NonNegative = 4.0
    #: [ours] IV.B's neighbours in V.A: when a free exemplar (left where a module did rather badly, VI.C) is
    #: the nearest to an unexperienced situation (or, with neighbours_beyond_fields, no exemplar is active),
    #: a neighbouring module whose b_m beats the reflex move's estimate b_f by more than borrow_margin lends
    #: its pa_m (if safe) to the module that grows there; else the reflex's move, as the paper.
    grow_from_neighbours: bool = True
    #: [ours] IV.B's neighbours are found even where no exemplar's field contains the situation, so that growth
    #: (grow_from_neighbours) may take a clearly better neighbour's pa there too. The body's true path spreads
    #: by a few cm from trial to trial (dead-reckoning errors), enough below the doorway to leave every field
    #: of the earlier trials; the neighbours a field width or so away then know the way better than the
    #: reflexes (docs/learner.md: with borrow_margin 4, 444 of 720 seeds good against 389).
    neighbours_beyond_fields: bool = True
    sigma_per_count: NonNegative = 0.3  # [ours] sigma = sigma_floor + sigma_per_count * c_j (normalised)
    sigma_floor: NonNegative = 0.0  # [ours] sigma ~ c_j would be 0 at c_j = 0; eq. 8 needs sigma > 0
    sigma_max: Positive = 1.0  # [ours] +-22.5 deg: s still reaches the neighbouring prototypical actions

    # --- learning rates (section V) ----------------------------------------------------
    epsilon: Fraction = 0.1  # [paper V.B eq. 4] exemplar tuning rate
    eta_better: Fraction = 0.75  # [paper V.C eq. 6] TD(0) rate when z + b_i - b_j >= 0
    eta_worse: Fraction = 0.075  # [paper V.C eq. 6] otherwise
    #: [ours] rate of the goal-reached backward update (VI.D), which the paper does not give: None
    #: replays eq. 6 with its two rates; a number is used whether the path did better or worse.
    #: 1.0: every b_j on the path becomes the cost it actually took to the goal (a Monte-Carlo return),
    #: so a dead end's optimistic estimates fall after one trial instead of at eta = 0.075 per visit.
    backward_eta: Fraction | None = 1.0
    alpha_reward: NonNegative = 0.2  # [paper V.D eq. 7] AS rate on reward
    alpha_penalty: NonNegative = 0.02  # [paper V.D eq. 7] AS rate on penalty
    #: [ours] one AS update (eq. 7) moves mu, at the situation it learns from, by at most this
    #: (normalised; 0.5 = 22.5 deg, half a prototypical action). With eq. 8's 1/sigma^2 a TD error of a
    #: few units (a new module's estimate, a trapped trial) would otherwise move it by many turns.
    as_step_max: NonNegative = 1.0
    #: [ours] (iv)'s reward and penalty need |delta| above this: a TD error within the step costs' noise
    #: (clearance measured by noisy rangers) is neither, so c_j counts real disappointments only and
    #: a module that keeps doing what the backward update measured stops exploring.
    delta_tolerance: NonNegative = 0.3
    #: [ours] what increments c_j (IV.B: "how many times this module has been used without improving
    #: the robot's performance"): "penalty" -- only delta < -delta_tolerance; "not_improved" -- every
    #: learning step that is not a reward, so a route that repeats what the backward update measured
    #: widens its search (sigma ~ c_j) until something better turns up. Measured worse (docs/learner.md):
    #: the noise lengthens every trial's path more than the search shortens the route.
    c_counts: Literal["penalty", "not_improved"] = "penalty"
    #: [ours] the threshold of "performing rather badly" (VI.C): delta < k_z. Negative, as the paper
    #: says; about one or two ordinary steps' cost, so that a misclassified situation (an aliased place
    #: whose best move differs) is split off into a new module at its first bad step. Below
    #: -delta_tolerance, so that -0.5 <= delta < -0.3 is a penalty (c_j += 1: the exploration of IV.B).
    k_z: NonPositive = -0.5
    #: [ours] a step that collided is always "rather badly" (VI.C), whatever delta says: with an aliased
    #: module (a field grown over distant places) b_i - b_j can exceed the collision's -3, and a
    #: collision must never count as a reward that widens the field and moves pa toward the bump.
    collision_is_bad: bool = True
    #: [ours] growth joins a module only if its b_m is not below the new exemplar's estimate b_f by more
    #: than k_b
    #: (section III: a module's rules have similar long-term consequences).
    k_b: NonNegative = 1.0

    # --- loops (the paper's robot "never gets lost or trapped", section VII) -------------
    #: [ours] when the robot comes back within loop_radius_m of a place it was at least loop_min_steps
    #: steps ago in this trial (odometry), the reflexes take over for escape_steps steps: a memoryless
    #: network can loop between modules whose rules point at each other; the reflexes have the memory
    #: (travel direction, goal side, bumps) to leave. 0 steps: never.
    loop_radius_m: NonNegative = 0.25
    loop_min_steps: Count = 6
    escape_steps: Count = 6

    # --- hindsight shortcuts at the goal (the paper's first skill, section VII) ---------
    #: [ours] at the goal, after VI.D, every step's module turns its move there (pa_j + mu) this fraction
    #: of the way toward the straight line to the later point of the path that saves the most steps, where
    #: the rangers saw that line free (services/learner/shortcuts.py). The paper's robot learns "to smooth
    #: out certain sections of the trajectory generated by the basic reflexes"; here TD(0) and AS do not:
    #: a module spans several steps, so a bent move reaches the same next module, with the same b_i, and
    #: delta says nothing; and sigma ~ c_j is 0 on a route that does as expected (docs/learner.md,
    #: "Shortcuts"). Half the way: a whole turn at once changes where the doorway is approached faster
    #: than the modules there learn it. 0: off.
    shortcut_rate: Fraction = 0.5
    #: how far along the path (steps) a shortcut may reach: 16 steps is 4 m, about the office's width.
    shortcut_horizon_steps: Count = 16
    #: a shortcut must save at least this many steps of the path it replaces.
    shortcut_min_saving: NonNegative = 1.0

    # --- initial estimate b_f of a new module (section V.A) ----------------------------
    #: [ours] b_f = -(step_cost * n_goal + obstacle_cost * n_blocked), n_goal the next location's distance
    #: to the goal in steps, n_blocked the steps of the goal line within obstacle_range_m that the
    #: body cannot travel (a perceived obstacle between the robot and the goal: a detour to come).
    #: [ours] if True, a new module whose field overlaps a known module's starts from that module's b
    #: (the nearest) instead of b_f. Off: the paper's b_f, whose optimism about unexperienced
    #: situations is what makes a trial off the known route worth trying (docs/learner.md).
    inherit_b: bool = False
    step_cost: NonNegative = 0.3
    obstacle_cost: NonNegative = 0.6
    obstacle_range_m: NonNegative = 3.0

    # --- bookkeeping -----------------------------------------------------------------
    checkpoint_every_steps: PositiveCount = 50  # checkpoint during a trial every N steps (and at each trial end)

    reflex: ReflexConfig = field(default_factory=ReflexConfig)

    @property
    def direction_step_deg(self) -> float:
        return 360.0 / self.n_directions

    def to_dict(self) -> dict:
        return asdict(self)

    def with_overrides(self, overrides: dict, prefix: str = "") -> LearnerConfig:
        """This configuration with ``{"<field>": value, "reflex.<field>": value}`` applied
        (:func:`runtime.settings.with_settings`: an unknown field or a value of the wrong kind is an error
        naming the known ones and the key as written, ``prefix`` + key)."""
        return settings.with_settings(self, overrides, "learner", prefix)

    @classmethod
    def from_extra(cls, extra: dict[str, str], prefix: str = "learner.") -> LearnerConfig:
        """Overrides from ``ServiceOptions.extra``: ``learner.<field>=<value>`` and ``learner.reflex.<field>=...``
        (e.g. ``teseo run --extra learner.borrow_margin=0``)."""
        return settings.from_extra(cls(), extra, "learner", prefix)

    @classmethod
    def paper(cls) -> LearnerConfig:
        """The paper's learner: its constants, and every mechanism of ours off (or at the value that is the
        paper's rule), so that what each addition buys can be measured against it (``teseo suite
        --controller paper``). Constants the paper leaves open and no rule of its replaces (the output unit's
        sigma, the reflexes' margins, b_f's costs) keep their defaults."""
        return cls().with_overrides({
            # the paper's rules where ours replace them
            "self_transition": "learn", "neighbour_scale": 1.0, "borrow_margin": 0.0, "backward_eta": None,
            "delta_tolerance": 0.0, "collision_is_bad": False, "inherit_b": False, "explore_per_visit": False,
            # plain Euclidean distance over the 40 inputs, no cap on a field's width or an AS step
            "metric_scale": 1.0, "metric_cap": 1.0, "goal_weight": 1.0, "ir_weight": 1.0, "d_max": 1e6,
            "as_step_max": 1e6,
            # our mechanisms, off
            "grow_from_neighbours": False, "neighbours_beyond_fields": False, "escape_steps": 0,
            "shortcut_rate": 0.0,
            "reflex.follow_after_steps": 0, "reflex.echo_memory_steps": 0, "reflex.network_guard_m": 0.0,
            "reflex.remember_bumps": False, "reflex.bump_memory_steps": 0, "reflex.map_guard": False,
            "reflex.map_across_trials": False,
            "reflex.squeeze_margin_m": ReflexConfig().margin_m,  # no squeezing: one margin
        })

    @classmethod
    def from_dict(cls, data: dict) -> LearnerConfig:
        data = dict(data)
        reflex = ReflexConfig(**data.pop("reflex", {}))
        return cls(reflex=reflex, **data)
