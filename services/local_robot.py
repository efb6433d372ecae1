"""The robot's onboard cores composed in one process, without Zenoh.

:class:`LocalRobot` runs the same pure cores as the services — the simulator's
body, sensing's coding, safety's gate and emergency routine, the evaluator —
on the same messages, in the order the control-step protocol fixes. It is what
parameter sweeps, the Gymnasium environment and the tests use when they want
TESEO's task without processes; ``tests/test_experiment.py`` checks that a
Zenoh run gives the same trials. :func:`run_learning_trial` drives the learner
core through one trial on it, as ``teseo run`` does; :func:`run_controller` drives a baseline
controller (:mod:`services.controllers`) through K trials the same way, as ``teseo suite
--controller`` does.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from schemas import (
    Action,
    GroundTruth,
    Header,
    MotorCommand,
    Point2D,
    Reinforcement,
    Situation,
    StepReport,
    TrialControl,
)
from services.controllers import Controller, make_controller
from services.evaluator.core import Drop as EvaluatorDrop
from services.evaluator.core import EvaluatorConfig, EvaluatorCore
from services.evaluator.outcome import BeliefTrack
from services.learner.core import Feedback, Learner, Observation
from services.safety.config import SafetyConfig
from services.safety.core import Drop as SafetyDrop
from services.safety.core import SafetyCore
from services.sensing.core import Drop as SensingDrop
from services.sensing.core import SensingConfig, SensingCore, situation_goal
from services.simulator.config import SimConfig
from services.simulator.core import Body, Reading, trial_seed
from services.simulator.oracle import MIN_STEP_LIMIT, oracle_length_m
from services.simulator.readings import beacon_message, report_message, scan_message, truth_message
from services.simulator.world import World, load_world

# the values TrialControl.mode, Action.source and TrialControl.reason take (schemas/messages.py)
Mode = Literal["learn", "greedy"]
Source = Literal["reflex", "network", "baseline"]
EndReason = Literal["", "goal", "step_limit", "aborted"]


@dataclass
class StepResult:
    report: StepReport
    truth: GroundTruth
    situation: Situation
    reinforcement: Reinforcement
    emergency_stop: bool


class LocalTrack(BeliefTrack):
    """A :class:`~services.evaluator.outcome.BeliefTrack` fed with :class:`StepResult`s."""

    def add_step(self, step: StepResult) -> None:
        truth, odom, sit = step.truth.pose, step.report.odom, step.situation
        self.add((truth.x, truth.y, truth.theta_deg), (odom.x, odom.y, odom.theta_deg), situation_goal(sit))


class LocalRobot:
    """Body + sensing + safety + evaluator for one robot, driven step by step by a controller."""

    def __init__(self, world: World | str = "office_corridor", *, seed: int = 0, noise_scale: float = 1.0,
                 robot: str = "r1", sim: SimConfig | None = None, sensing: SensingConfig | None = None,
                 safety: SafetyConfig | None = None, evaluator: EvaluatorConfig | None = None):
        self.world = load_world(world) if isinstance(world, str) else world
        self.robot = robot
        self.body = Body(self.world, sim, noise_scale=noise_scale, seed=seed)
        self.sensing = SensingCore(sensing or SensingConfig(), self._header)
        self.evaluator = EvaluatorCore(evaluator, self._header)
        self.safety = SafetyCore(safety or SafetyConfig(), self._header)
        self.safety.on_alive(self.safety.config.learner_service, True)  # the controller is this caller
        self.trial = -1
        self.step_index = 0
        self.situation: Situation | None = None

    def _header(self, trial: int, step: int) -> Header:
        return Header(robot=self.robot, trial=trial, step=step)

    def start_trial(self, trial: int, *, max_steps: int, seed: int | None = None,
                    pose: tuple[float, float, float] | None = None, goal: tuple[float, float] | None = None,
                    mode: Mode = "learn") -> tuple[TrialControl, GroundTruth, Situation]:
        goal = goal or (self.world.goal.x, self.world.goal.y)
        control = TrialControl(header=self._header(trial, 0), event="start", goal=Point2D(x=goal[0], y=goal[1]),
                               goal_tolerance_m=self.world.goal_tolerance, max_steps=max_steps, mode=mode,
                               beacon=self.body.beacon_range_m is not None)
        outs = [self.sensing.on_trial(control), self.evaluator.on_trial(control), *self.safety.on_trial(control)]
        refused = [o for o in outs if isinstance(o, SensingDrop | EvaluatorDrop | SafetyDrop)]
        if refused:
            raise ValueError(f"trial {trial} refused: {refused[0].kind} {refused[0].detail}")
        reading = self.body.reset(goal, pose=pose, seed=seed)
        self.trial, self.step_index = trial, 0
        truth = truth_message(self.body.true_pose, self._header(trial, 0))
        self.situation = self._settle(reading)
        return control, truth, self.situation

    def _settle(self, reading: Reading) -> Situation:
        header = self._header(self.trial, self.step_index)
        seen = self.body.beacon()
        if seen is not None:  # the body's BeaconReading comes with the settled scan
            self.sensing.on_beacon(beacon_message(seen, header))
        out = self.sensing.on_scan(scan_message(reading, header, "settled"))
        if isinstance(out, Situation):
            self.safety.on_situation(out)
            return out
        raise RuntimeError(f"sensing dropped the settled scan: {out}")

    def command(self, direction_deg: float, source: Source = "network") -> MotorCommand:
        """Safety's command gate: the action relative to the goal vector -> an absolute heading."""
        action = Action(header=self._header(self.trial, self.step_index), direction_deg=direction_deg,
                        source=source)
        out = self.safety.on_action(action)[0]
        if isinstance(out, MotorCommand):
            return out
        raise RuntimeError(f"safety refused the action: {out}")

    def step(self, direction_deg: float, source: Source = "network") -> StepResult:
        """One control step: gate, motion with the emergency routine on every sub-step, report, evaluation."""
        cmd = self.command(direction_deg, source)
        t, n = self.trial, self.step_index
        body = self.body
        body.begin(cmd.heading_deg, cmd.distance_m)
        emergency = False
        while not body.motion_done:
            scan = scan_message(body.substep(), self._header(t, n), "substep")
            verdict = self.safety.verdict(scan)
            assert verdict is not None  # safety answers every sub-step scan (None only for settled ones)
            self.safety.on_verdict(scan, verdict)
            if verdict.verdict == "stop_retract":
                emergency = True
                body.stop(verdict.retract_m)
        outcome = body.finish()
        report = report_message(outcome, self._header(t, n))
        self.safety.on_step_report(report)
        truth = truth_message(outcome.truth, self._header(t, n + 1), outcome.path_m, outcome.collision, outcome.hit)
        self.step_index = n + 1
        self.situation = self._settle(body.scan())
        outs = self.evaluator.on_step_report(report) + self.evaluator.on_situation(self.situation)
        reinforcement = next(o for o in outs if isinstance(o, Reinforcement))
        return StepResult(report, truth, self.situation, reinforcement, emergency)

    @staticmethod
    def belief_track(control: TrialControl, truth: GroundTruth) -> LocalTrack:
        """A :class:`LocalTrack` of the trial ``control`` started, from its reset's ground truth."""
        track = LocalTrack((control.goal.x, control.goal.y), control.goal_tolerance_m)
        pose = (truth.pose.x, truth.pose.y, truth.pose.theta_deg)
        track.add(pose, pose)  # odometry := truth at a reset
        return track

    def end_trial(self, reason: EndReason) -> TrialControl:
        goal = self.world.goal
        control = TrialControl(header=self._header(self.trial, self.step_index), event="end",
                               goal=Point2D(x=goal.x, y=goal.y), goal_tolerance_m=self.world.goal_tolerance,
                               max_steps=max(1, self.step_index), reason=reason)
        self.sensing.on_trial(control)
        self.evaluator.on_trial(control)
        self.safety.on_trial(control)
        return control

    def close(self) -> None:
        self.body.close()


def run_learning_trial(robot: LocalRobot, learner: Learner, trial: int, max_steps: int, seed: int,
                       on_step: Callable | None = None, on_observe: Callable | None = None,
                       number: int | None = None) -> dict:
    """One learning trial of the learner core on ``robot``, as ``teseo run`` drives it (the runner's per-trial
    seed, the step limit, the goal); what it did. ``on_step(decision, step)`` and ``on_observe(observation)``
    (before the learner sees it), if given, see every step (bench/late_trials.py). ``number``: the robot's
    trial number if not ``trial`` (a rerun of trial ``trial``'s seed: the robot refuses a trial number it
    has had)."""
    number = trial if number is None else number
    control, truth, situation = robot.start_trial(number, max_steps=max_steps, seed=trial_seed(seed, trial))
    track = robot.belief_track(control, truth)
    learner.start_trial("learn")
    feedback, n, path, collisions, reflex = None, 0, 0.0, 0, 0
    visible = 0  # collisions with an obstacle a ranger sees (the rest: what no ranger can see)
    while True:
        act = n < max_steps and not (feedback is not None and feedback.goal_reached)
        observation = Observation.from_situation(situation)
        if on_observe is not None:
            on_observe(observation)
        decision = learner.observe(observation, feedback, act).decision
        if decision is None:
            break
        reflex += decision.source == "reflex"
        step = robot.step(decision.direction_deg)
        if on_step is not None:
            on_step(decision, step)
        path += step.truth.path_m
        collisions += step.report.collision
        visible += step.report.collision and any(robot.world.seen_by_a_ranger(name) for name in step.truth.hit)
        track.add_step(step)
        situation, feedback, n = step.situation, Feedback.from_reinforcement(step.reinforcement), n + 1
    learner.end_trial()
    believed = bool(feedback is not None and feedback.goal_reached)
    ended: EndReason = "goal" if believed else "step_limit"
    robot.end_trial(ended)
    return {**track.judge(believed_reached=believed, ended=ended), "steps": n, "path_length_m": path,
            "collisions": collisions, "visible_collisions": visible, "reflex_steps": reflex}


#: run_controller's step limit when none is given: oracle.step_limit's floor (teseo suite scales it per world)
DEFAULT_MAX_STEPS = MIN_STEP_LIMIT


def run_controller(name: str, world: World | str = "office_corridor", trials: int = 1, seed: int = 0,
                   max_steps: int = DEFAULT_MAX_STEPS, *, controller: Controller | None = None,
                   noise_scale: float = 1.0, trajectory: bool = False) -> list[dict]:
    """``trials`` trials (numbered from 1) of controller ``name`` in ``world``; one dict per trial.

    Keys: ``controller, world, seed, trial``, the judgement of :func:`services.evaluator.outcome.judge_trial`
    (``reached`` on the true final position, ``believed_reached``, ``false_arrival``, ...),
    ``steps, path_length_m`` (ground truth, the sum of
    GroundTruth.path_m, retractions included), ``oracle_length_m, collisions, emergency_stops`` (steps
    whose StepReport says collision / stopped, as trials.jsonl counts them), ``cost`` (the evaluator's
    total cost of the trial, minus the sum of z), ``min_clearance_m`` (sensed), ``collision_xy`` (true position after each colliding step), ``wall_s`` and,
    with ``trajectory=True``, ``trajectory`` (true x, y, theta per step, start included). The body's
    noise is seeded with ``seed`` and each reset with
    :func:`services.simulator.core.trial_seed` ``(seed, trial)``, as the experiment runner does.
    ``controller`` overrides the default-configured one (the tuning script passes its candidates).
    """
    world = load_world(world) if isinstance(world, str) else world
    ctl = controller if controller is not None else make_controller(name)
    oracle = oracle_length_m(world)
    robot = LocalRobot(world, seed=seed, noise_scale=noise_scale)
    out = []
    try:
        for trial in range(1, trials + 1):
            wall = time.perf_counter()
            ctl.reset()
            control, truth, situation = robot.start_trial(trial, max_steps=max_steps,
                                                          seed=trial_seed(seed, trial))
            track = robot.belief_track(control, truth)
            poses = [_xyt(truth.pose)]
            reinforcement = None
            path = cost = 0.0
            collisions = stops = steps = 0
            believed = False  # the evaluator said the goal is reached (on dead reckoning): the trial ends
            collision_xy = []
            min_clearance = math.inf
            while steps < max_steps:
                result = robot.step(ctl.decide(situation, reinforcement), source="baseline")
                steps += 1
                path += result.truth.path_m
                cost -= result.reinforcement.z
                collisions += result.report.collision  # counted as trials.jsonl counts them
                stops += result.report.stopped
                min_clearance = min(min_clearance, result.report.clearance_m)
                poses.append(_xyt(result.truth.pose))
                track.add_step(result)
                if result.report.collision:
                    collision_xy.append(poses[-1][:2])
                situation, reinforcement = result.situation, result.reinforcement
                if reinforcement.goal_reached:
                    believed = True
                    break
            ended: EndReason = "goal" if believed else "step_limit"
            robot.end_trial(ended)
            row = {"controller": name, "world": world.name, "seed": seed, "trial": trial,
                   **track.judge(believed_reached=believed, ended=ended), "steps": steps, "path_length_m": path,
                   "oracle_length_m": oracle, "collisions": collisions, "emergency_stops": stops, "cost": cost,
                   "min_clearance_m": min_clearance, "collision_xy": collision_xy,
                   "wall_s": time.perf_counter() - wall}
            if trajectory:
                row["trajectory"] = poses
            out.append(row)
    finally:
        robot.close()
    return out


def _xyt(pose) -> tuple[float, float, float]:
    return (round(pose.x, 4), round(pose.y, 4), round(pose.theta_deg, 2))


def summarize(rows: list[dict]) -> dict:
    """Success rate, mean path (reached trials), path / oracle, collisions and stops per trial."""
    reached = [r for r in rows if r["reached"]]
    mean_path = float(np.mean([r["path_length_m"] for r in reached])) if reached else math.nan
    oracle = rows[0]["oracle_length_m"] if rows else math.nan
    return {"trials": len(rows), "success": len(reached) / len(rows) if rows else math.nan,
            "mean_path_m": mean_path, "ratio": mean_path / oracle, "oracle_m": oracle,
            "collisions": float(np.mean([r["collisions"] for r in rows])),
            "stops": float(np.mean([r["emergency_stops"] for r in rows])),
            "mean_steps": float(np.mean([r["steps"] for r in rows]))}
