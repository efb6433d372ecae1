"""How a trial is judged: on where the body really ended, not on where the robot believes it is.

The evaluator's :class:`~schemas.Reinforcement` says ``goal_reached`` when the *believed* goal
distance (dead reckoning) is within the tolerance: that is what the robot perceives, what ends its
trial and what it learns from (section VI.D). Odometry drifts, so a believed arrival can end half a
metre from the real goal, and a robot can pass the real goal while it believes it far. Every
figure of the project is therefore judged here, on the ground truth, as Anderson et al. ("On
Evaluation of Embodied Navigation Agents", 2018) define success for SPL: the agent's final true
position within the goal's tolerance.

A body without ground truth (a hardware bridge) can only be judged on belief; the row then says
``judged_on: "belief"`` so that no table mixes the two silently.

:func:`judge_trial` is pure: poses in, the row's keys out. :class:`BeliefTrack` collects the poses
step by step for the loops that run trials (the Zenoh runner's book, ``LocalRobot``'s loops).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

#: Why a trial failed, in the order they are told apart: the robot stopped believing it had
#: arrived while it had not (``false_arrival``), it ran out of steps (``step_limit``), or the trial
#: could not go on (``aborted``: a service lost, a stall). "" for a reached trial.
FAILURES = ("", "false_arrival", "step_limit", "aborted")


def judge_trial(*, goal: tuple[float, float], tolerance_m: float, believed_reached: bool, ended: str,
                true_xy: tuple[float, float] | None, believed_xy: tuple[float, float] | None,
                max_belief_error_m: float | None = None,
                believed_goal_world: tuple[float, float] | None = None) -> dict:
    """The judgement of one trial, as the keys of its row.

    ``ended`` is what ended it ("goal": the robot believed it arrived; "step_limit"; "aborted").
    ``true_xy`` is the body's final true position (None without ground truth), ``believed_xy`` the
    final dead-reckoned one, both in the world frame (= the odometry frame at the reset).

    Keys: ``reached`` (final true distance <= tolerance; on belief when there is no truth),
    ``believed_reached``, ``false_arrival`` (believed, not true), ``failure`` (one of
    :data:`FAILURES`), ``judged_on`` ("truth" / "belief"), ``final_goal_distance_m`` (true; None
    without truth), ``final_belief_error_m`` (|odometry - truth| at the end),
    ``max_belief_error_m`` (over the trial, as given) and ``believed_goal_world`` (where, in the world,
    the robot's belief put the goal at the end: its believed goal vector laid from its true pose;
    ``teseo suite`` calls a failure whose believed goal no path can reach a ``phantom_goal``) and
    ``final_xy`` (the true final position).
    """
    def gap(xy: tuple[float, float] | None) -> float | None:
        return None if xy is None else math.hypot(xy[0] - goal[0], xy[1] - goal[1])

    true_gap = gap(true_xy)
    judged_on = "truth" if true_gap is not None else "belief"
    reached = true_gap <= tolerance_m if true_gap is not None else believed_reached
    false_arrival = believed_reached and not reached
    if reached:
        failure = ""
    elif false_arrival:
        failure = "false_arrival"
    else:
        failure = "aborted" if ended == "aborted" else "step_limit"
    belief_error = (math.hypot(true_xy[0] - believed_xy[0], true_xy[1] - believed_xy[1])
                    if true_xy is not None and believed_xy is not None else None)
    return {"reached": bool(reached), "believed_reached": bool(believed_reached),
            "false_arrival": bool(false_arrival), "failure": failure, "judged_on": judged_on,
            "final_goal_distance_m": true_gap, "final_belief_error_m": belief_error,
            "max_belief_error_m": max_belief_error_m,
            "believed_goal_world": None if believed_goal_world is None else [float(v) for v in believed_goal_world],
            "final_xy": None if true_xy is None else [float(v) for v in true_xy]}


Pose = tuple[float, float, float]  # x, y, heading (deg)


def believed_goal_in_world(true_pose: Pose, believed_pose: Pose,
                           believed_goal: tuple[float, float]) -> tuple[float, float]:
    """Where the robot's belief puts the goal, in the world: the believed goal vector (believed goal minus
    believed position, odometry frame) turned by the heading error and laid from the true position."""
    turn = math.radians(true_pose[2] - believed_pose[2])
    dx, dy = believed_goal[0] - believed_pose[0], believed_goal[1] - believed_pose[1]
    c, s = math.cos(turn), math.sin(turn)
    return true_pose[0] + c * dx - s * dy, true_pose[1] + s * dx + c * dy


@dataclass
class BeliefTrack:
    """The true and believed positions of one trial, step by step, and its judgement at the end."""

    goal: tuple[float, float]
    tolerance_m: float
    true_pose: Pose | None = None
    believed_pose: Pose | None = None
    believed_goal: tuple[float, float] | None = None  # the goal in the odometry frame, as sensing last saw it
    errors: list[float] = field(default_factory=list)

    def add(self, true_pose: Pose | None, believed_pose: Pose,
            believed_goal: tuple[float, float] | None = None) -> None:
        """The poses after a step (or at the reset); ``true_pose`` None where the truth is missing;
        ``believed_goal`` where the robot believes the goal is, odometry frame (None: where it last believed
        it; at first the trial's goal: the beacon may have moved it since, so the true goal is no stand-in)."""
        self.believed_pose = believed_pose
        if believed_goal is not None:
            self.believed_goal = believed_goal
        elif self.believed_goal is None:
            self.believed_goal = self.goal
        if true_pose is not None:
            self.true_pose = true_pose
            self.errors.append(math.hypot(true_pose[0] - believed_pose[0], true_pose[1] - believed_pose[1]))

    def judge(self, *, believed_reached: bool, ended: str) -> dict:
        truth, belief = self.true_pose, self.believed_pose
        phantom = None
        if truth is not None and belief is not None:
            assert self.believed_goal is not None  # add() sets it with the believed pose
            phantom = believed_goal_in_world(truth, belief, self.believed_goal)
        return judge_trial(goal=self.goal, tolerance_m=self.tolerance_m, believed_reached=believed_reached,
                           ended=ended, true_xy=truth[:2] if truth else None,
                           believed_xy=belief[:2] if belief else None,
                           max_belief_error_m=max(self.errors) if self.errors else None,
                           believed_goal_world=phantom)
