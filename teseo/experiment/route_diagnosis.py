"""Why late trials miss, on ``office_corridor``: the zones of its map, the nearest module's exemplar, and
one seed's trials with every step's decision kept. Shared by ``bench/late_trials.py``,
``bench/strip_entries.py`` and ``bench/route_reliability.py``.
"""

from __future__ import annotations

import argparse
from collections import Counter

import numpy as np

from services.learner.config import LearnerConfig
from services.learner.core import Learner
from services.local_robot import LocalRobot, run_learning_trial
from services.simulator.oracle import oracle_length_m
from services.simulator.world import load_world
from teseo.experiment import seed_runs

WORLD = "office_corridor"  # the zones below are drawn on its map (docs/img/office_corridor.png)
POST_NEAR_M = 0.5  # a collision this near a door post's centre (the body's radius is 0.225 m) is with it


def zone(x: float, y: float) -> str:
    """Where a true position is: the office, below the doorway, the strip and alcove east of it, the corridor."""
    if y > 4.0:
        return "corridor"
    if x > 3.9 and y > 1.8:
        return "strip"  # east of the doorway's approach, toward the dead-end alcove
    if y > 3.3:
        return "doorway"
    return "office"


PARTS = {"infrared": slice(0, 16), "sonar": slice(16, 32), "goal": slice(32, 40)}


def nearest_module_exemplar(learner: Learner, x: np.ndarray) -> dict | None:
    """How far the situation is from the nearest exemplar a module owns, in that exemplar's field widths
    (1 or more: no module classifies it), and the part of that distance each group of inputs makes
    alone (the network's own metric, with the other inputs set equal)."""
    net = learner.net
    owned = np.flatnonzero(net.owner >= 0)
    if owned.size == 0:
        return None
    widths = net.widths()
    ratio = net.distances(x, owned) / widths[owned]
    k = int(owned[np.argmin(ratio)])
    out = {"widths": float(ratio.min())}
    for name, part in PARTS.items():
        only = net.V[k].copy()
        only[part] = x[part]
        out[name] = float(net.distances(only, np.array([k]))[0] / widths[k])
    return out


def run_seed(job: tuple[int, int, int, int, dict]) -> list[dict]:
    """One seed's trials; per trial its ratio, the reasons of the strip entry and of each collision, and zones."""
    seed, trials, max_steps, late, overrides = job
    world = load_world(WORLD)
    oracle = oracle_length_m(world)
    robot = LocalRobot(world, seed=seed)
    learner = Learner(LearnerConfig().with_overrides(overrides), rng=np.random.default_rng(seed))
    rows = []
    try:
        for trial in range(1, trials + 1):
            seen: dict = {"strip": None, "collisions": [], "zones": Counter(), "new_below_door": []}
            last: dict = {"zone": None, "near": None}  # where the step started, and its situation's nearest exemplar
            diagnose = trial > trials // 2  # the distances are reported for the second half only

            def on_observe(observation, last=last, diagnose=diagnose):
                # one pass over every exemplar: only for a step that starts below the doorway
                near = diagnose and last["zone"] == "doorway"
                last["near"] = nearest_module_exemplar(learner, observation.x) if near else None

            def on_step(decision, step, seen=seen, last=last):
                where = zone(step.truth.pose.x, step.truth.pose.y)
                seen["zones"][(where, decision.source)] += 1
                if seen["strip"] is None and where == "strip":
                    seen["strip"] = decision.reason
                if step.report.collision:
                    seen["collisions"].append((decision.reason, step.truth.pose.x, step.truth.pose.y))
                if decision.reason == "unexperienced" and last["near"] is not None:
                    seen["new_below_door"].append(last["near"])
                last["zone"] = where

            row = run_learning_trial(robot, learner, trial, max_steps, seed, on_step, on_observe)
            rows.append({"seed": seed, "trial": trial, "ratio": row["path_length_m"] / oracle,
                         "reached": row["reached"], "late": trial > trials - late, **seen})
    finally:
        robot.close()
    return rows


def add_seed_arguments(parser: argparse.ArgumentParser, seeds: str) -> None:
    """The options of a learning run on WORLD over seeds (shared with bench/route_reliability.py);
    ``seeds``: the default."""
    parser.add_argument("--seeds", type=seed_runs.seeds_arg, default=seed_runs.seeds_arg(seeds))
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--max-steps", type=int, default=400)
    parser.add_argument("--workers", type=int, default=2)
    seed_runs.add_set_argument(parser)


def add_diagnosis_arguments(parser: argparse.ArgumentParser, seeds: str) -> None:
    """The options of a late-trial diagnosis (shared with bench/strip_entries.py); ``seeds``: the default."""
    add_seed_arguments(parser, seeds)
    parser.add_argument("--late", type=int, default=3, help="how many of the last trials to diagnose")


def diagnosis_jobs(args: argparse.Namespace) -> list[tuple[int, int, int, int, dict]]:
    """One ``run_seed`` job per seed: ``(seed, trials, max_steps, late, overrides)``."""
    return [(s, args.trials, args.max_steps, args.late, dict(args.set)) for s in args.seeds]
