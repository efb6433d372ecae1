"""The message catalogue: one pydantic model per message of the data flow.

See ``docs/architecture.md`` for who publishes what on which key expression.
Units: metres, degrees, nanoseconds. Angles are in [-180, 180]. Absolute
headings are in the odometry frame (what the robot believes), except in
:class:`GroundTruth`, which is the simulator's world frame and never reaches
sensing or the learner.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from schemas.base import Count, Degrees, Finite, Header, NonNegative, Point2D, Pose2D, StrictModel, Unit

N_RANGERS = 16  # sonar and infrared share the same 16 headings, 22.5 degrees apart
N_BUMPERS = 20  # 18 degrees apart
N_INPUTS = 40  # 16 infrared + 16 sonar + 8 coarse-coded goal distance
SONAR_MAX_M = 6.5
IR_MAX_M = 0.6
MAX_STEP_M = 1.0  # generous bound on one commanded translation (the Nomad's is 0.254 m)

SonarRanges = Annotated[list[Annotated[float, Field(ge=0.0, le=SONAR_MAX_M, allow_inf_nan=False)]],
                        Field(min_length=N_RANGERS, max_length=N_RANGERS)]
IrRanges = Annotated[list[Annotated[float, Field(ge=0.0, le=IR_MAX_M, allow_inf_nan=False)]],
                     Field(min_length=N_RANGERS, max_length=N_RANGERS)]
Bumpers = Annotated[list[bool], Field(min_length=N_BUMPERS, max_length=N_BUMPERS)]
InputVector = Annotated[list[Unit], Field(min_length=N_INPUTS, max_length=N_INPUTS)]
Z = Annotated[float, Field(ge=-3.0, le=0.0, allow_inf_nan=False)]
Counters = dict[Annotated[str, Field(max_length=64)], Count]
#: why the learner's chosen source chose (LearnerEvent.reason): "unexperienced" (no module classifies, V.A),
#: "grown_from_neighbour" (V.A with a neighbouring module's pa), "loop_escape", "remembered_bump" (the network's
#: move went along one), "near_echo" (the network's move ran into an echo seen now or in the last steps),
#: "own" (pa_j), "borrowed" (a neighbour's pa, IV.B), "stay" (the pa chosen on entering), "boundary" (the
#: boundary follower leads: no progress toward the goal, services/learner/boundary.py), "map_guard" (the
#: network's move strayed from the trial map's way to the goal: services/learner/trial_map.py)
DecisionReason = Literal["", "unexperienced", "grown_from_neighbour", "loop_escape", "remembered_bump", "near_echo",
                         "own", "borrowed", "stay", "boundary", "map_guard"]


class Scan(StrictModel):
    """Raw readings of the body (``body/scan``).

    ``phase="substep"`` scans are published during a motion, one per sub-step,
    and each waits for a :class:`SafetyVerdict` in lockstep mode;
    ``phase="settled"`` is the scan after the motion (or after a reset) that
    sensing codes into the next situation. Ranges are indexed by sensor: sensor
    ``i`` looks along ``turret_deg + 22.5 * i`` (counter-clockwise), bumper
    ``k`` sits at ``heading + 18 * k`` on the base.
    """

    header: Header
    phase: Literal["substep", "settled"]
    substep: Count = 0
    sonar_m: SonarRanges
    ir_m: IrRanges
    bumpers: Bumpers
    odom: Pose2D
    turret_deg: Degrees


class BeaconReading(StrictModel):
    """The goal beacon as the body's beacon sensor sees it at a settled point (``body/beacon``), section VIII.

    "The goal is designated by a modulated light beacon and the robot is equipped with sensors
    especially designed to detect that light." Published, by a body that has such a sensor, with
    every settled :class:`Scan` (same trial and step). ``bearing_deg`` is the goal's direction
    relative to the robot's heading (counter-clockwise); ``range_m`` its distance, if the sensor
    measures one. Not ``detected``: out of range, occluded, or missed.
    """

    header: Header
    detected: bool
    bearing_deg: Degrees = 0.0
    range_m: NonNegative | None = None


class MotorCommand(StrictModel):
    """Steer to ``heading_deg`` (absolute, odometry frame), then translate ``distance_m`` (``body/cmd``).

    Only the safety service publishes it.
    """

    header: Header
    heading_deg: Degrees
    distance_m: Annotated[float, Field(gt=0.0, le=MAX_STEP_M, allow_inf_nan=False)]


class SafetyVerdict(StrictModel):
    """Safety's answer to one sub-step scan (``body/verdict``)."""

    header: Header
    substep: Count
    verdict: Literal["continue", "stop_retract"]
    retract_m: NonNegative = 0.0
    reason: Annotated[str, Field(max_length=128)] = ""


class StepReport(StrictModel):
    """What one motion did (``body/step``); published before the settled scan.

    ``clearance_m`` is the paper's step clearance: the shortest distance
    measured by any sensor while performing the action.
    """

    header: Header
    travelled_m: NonNegative
    commanded_m: NonNegative
    clearance_m: Annotated[float, Field(ge=0.0, le=SONAR_MAX_M, allow_inf_nan=False)]
    collision: bool
    stopped: bool
    retracted_m: NonNegative
    substeps: Count
    odom: Pose2D
    #: where on the body the bumpers felt the contact that stopped the motion: the pressed bumpers' mean
    #: direction (deg) from the heading, counter-clockwise; None without a collision, or from a body that
    #: does not say
    contact_deg: Degrees | None = None


class GroundTruth(StrictModel):
    """Simulator only (``sim/truth``): the true pose after a step, for metrics and plots."""

    header: Header
    pose: Pose2D
    path_m: NonNegative  # true distance covered by this step, retractions included
    collision: bool
    #: the obstacles the body touched when a contact stopped it (World.obstacles() names, "posts[0]")
    hit: list[str] = Field(default_factory=list)


class Situation(StrictModel):
    """The coded input of the paper, section II (``situation``).

    ``x[0:16]`` infrared, ``x[16:32]`` sonar (component 0 of each looks at the
    goal, then counter-clockwise), ``x[32:40]`` the coarse-coded goal distance.
    ``goal_bearing_deg`` is the absolute direction of the goal in the odometry frame.
    """

    header: Header
    x: InputVector
    goal_distance_m: NonNegative
    goal_bearing_deg: Degrees
    odom: Pose2D


class Action(StrictModel):
    """The learner's (or a baseline controller's) decision (``action``).

    ``direction_deg`` is relative to the vector from the robot to the goal;
    ``source`` says whether a basic reflex or the network chose it and
    ``module`` which module won (None for a reflex or a baseline).
    """

    header: Header
    direction_deg: Degrees
    source: Literal["reflex", "network", "baseline"]
    module: Count | None = None


class Reinforcement(StrictModel):
    """The evaluator's cost of step ``header.step`` (``reinforcement``): z in [-3, 0]."""

    header: Header
    z: Z
    components: dict[Annotated[str, Field(max_length=32)], Z]
    goal_reached: bool
    collision: bool
    goal_distance_m: NonNegative
    contact_deg: Degrees | None = None  # the StepReport's: where on the body the bumpers felt the collision


class TrialControl(StrictModel):
    """Start or end of a trial (``trial``), published by the experiment runner.

    The goal is given in the odometry frame, which starts at the world's start
    pose (the paper: the goal is known relative to the starting location).
    """

    header: Header
    event: Literal["start", "end"]
    goal: Point2D
    goal_tolerance_m: Annotated[float, Field(gt=0.0, le=5.0, allow_inf_nan=False)]
    max_steps: Annotated[int, Field(ge=1, le=100_000)]
    mode: Literal["learn", "greedy"] = "learn"
    reason: Literal["", "goal", "step_limit", "aborted"] = ""
    #: The goal is a beacon the body senses: with every settled Scan(t, n) comes a BeaconReading(t, n),
    #: which sensing waits for (section VIII).
    beacon: bool = False


class SafetyState(StrictModel):
    """Safety's externally visible state (``safety/state``)."""

    header: Header
    state: Literal["ok", "stopped", "learner_lost"]
    detail: Annotated[str, Field(max_length=128)] = ""


class LearnerEvent(StrictModel):
    """Why the learner did what it did at one step (``learner/event``; docs/architecture.md,
    "Every step explains itself").

    Published after learning from step ``header.step - 1`` and choosing action
    ``header.step``. Fields that do not apply are None.
    """

    header: Header
    source: Literal["reflex", "network", "baseline", "none"]
    module: Count | None = None
    pa_deg: Finite | None = None
    s_deg: Finite | None = None
    mu: Finite | None = None
    sigma: Finite | None = None
    z: Finite | None = None
    b_j: Finite | None = None
    b_i: Finite | None = None
    delta: Finite | None = None
    #: learning from the last step: section VI.B or VI.C ("" for a reflex step or none)
    opportunity: Literal["", "within_expectations", "rather_badly"] = ""
    reward: bool | None = None
    unexperienced: bool = False  # VI.A: the reflexes acted and the network grew
    reason: DecisionReason = ""  # why that source chose (DecisionReason)
    goal_update: bool = False  # VI.D: the backward update of the b_j along the path ran
    modules: Count = 0
    exemplars: Count = 0
    free_exemplars: Count = 0


class ServiceStatus(StrictModel):
    """Answer of every service's status query (``status/<service>``)."""

    header: Header
    service: Annotated[str, Field(max_length=32)]
    state: Annotated[str, Field(max_length=32)] = "ok"
    received: Counters = Field(default_factory=dict)
    rejected: Counters = Field(default_factory=dict)


class ResetRequest(StrictModel):
    """Query ``body/reset``: put the body at the world's start (or ``pose``) for trial ``header.trial``.

    ``goal`` (odometry frame) is where the turret should point.
    """

    header: Header
    goal: Point2D
    pose: Pose2D | None = None
    seed: Count | None = None
    world: Annotated[str, Field(max_length=256)] | None = None


class ResetReply(StrictModel):
    header: Header
    ok: bool
    detail: Annotated[str, Field(max_length=256)] = ""


class WorldInfo(StrictModel):
    """Query ``body/info``: what the body is and how its sensors look."""

    header: Header
    simulated: bool
    world: Annotated[str, Field(max_length=64)]
    robot_radius_m: NonNegative
    step_m: NonNegative
    sensor_angles_deg: Annotated[list[Finite], Field(min_length=N_RANGERS, max_length=N_RANGERS)]
    bumper_angles_deg: Annotated[list[Finite], Field(min_length=N_BUMPERS, max_length=N_BUMPERS)]
    sonar_range_m: Annotated[list[NonNegative], Field(min_length=2, max_length=2)]
    ir_range_m: Annotated[list[NonNegative], Field(min_length=2, max_length=2)]
    start: Pose2D
    goal: Point2D
    goal_tolerance_m: NonNegative
    stepping: Literal["lockstep", "realtime"]
    #: The beacon sensor's range (m) when the body has one and the goal is a beacon (``body/beacon``), else None.
    beacon_range_m: NonNegative | None = None


class Empty(StrictModel):
    """Payload of a query that needs no argument but the header."""

    header: Header


class ModuleSnapshot(StrictModel):
    j: Count
    d: Finite
    b: Finite
    c: Count
    pa_deg: Finite
    exemplars: list[InputVector]
    weights: list[Finite]


class LearnerSnapshot(StrictModel):
    """Query ``learner/snapshot``: the learned network, for inspection and plots."""

    header: Header
    modules: list[ModuleSnapshot]
    free_exemplars: list[InputVector]
    trials_done: Count
    steps_done: Count
